"""Two checkpoints of one network side by side in a real Chromium, on the real Jacquard samples:
``serve --model grconvnet3 --model grconvnet3=<official GR-ConvNet pickle> --trust-pickle``.
Two panels, each titled with its label, checkpoint file and kind, and different grasps."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from browser_utils import (
    ServerProcess,
    browser_page,
    open_viewer,
    ready_text,
    save_small_png,
    wait_text,
)

pytestmark = [pytest.mark.browser, pytest.mark.timeout(300)]
OFFICIAL = "checkpoints/grconvnet3-cornell-rgbd-ch16/epoch_17_iou_0.96"
SECOND = "grconvnet3·epoch_17_iou_0.96"  # the derived label of the second instance
TITLES = {"grconvnet3": "grconvnet3 · grconvnet3.safetensors · shipped",
          SECOND: f"{SECOND} · official"}  # the label already names the file


def metrics_row(page, label: str) -> list[str]:
    """The cells of the GUI metrics table's row for ``label``."""
    for row in page.locator("tr").all():
        cells = [c.strip() for c in row.locator("td").all_inner_texts()]
        if cells and cells[0] == label:
            return cells
    raise AssertionError(f"no metrics row for {label!r}")


def test_two_grconvnet3_checkpoints_side_by_side(shared_data, jacquard_samples, shots_dir: Path, tmp_path) -> None:
    from cmacf_viz.data.open import open_dataset

    first = open_dataset(jacquard_samples).load(0)
    srv = ServerProcess(["--data", str(jacquard_samples), "--no-record", "--trust-pickle",
                         "--model", "grconvnet3", "--model", f"grconvnet3={shared_data / OFFICIAL}"],
                        env={"XDG_DATA_HOME": str(tmp_path / "xdg")})
    try:
        assert f"models: grconvnet3, {SECOND}" in srv.output
        with browser_page() as page:
            open_viewer(page, srv.url)
            wait_text(page, ready_text(first.id, 2), timeout=150)
            page.wait_for_timeout(1000)
            body = " ".join(page.inner_text("body").split())
            # Both instances by their full titles in the model list (the panel titles are drawn
            # in the canvas from the same strings; test_viewer reads them from the scene messages).
            for title in TITLES.values():
                assert title in body, title
            # Different grasps: the table judges each instance's own top grasp on this sample.
            a, b = metrics_row(page, "grconvnet3"), metrics_row(page, SECOND)
            assert re.fullmatch(r"\d\.\d\d", a[-3]) and re.fullmatch(r"\d\.\d\d", b[-3]), (a, b)
            assert (a[-3], a[-2]) != (b[-3], b[-2]), (a, b)
            buttons = page.locator(".mantine-Notification-closeButton")  # the software-WebGL notice
            for i in range(buttons.count()):
                buttons.nth(i).click()
            # Scene labels are glyph-atlas text rasterised a few glyphs per frame: let frames run
            # (mouse moves over the canvas) so the panel titles are in the screenshot.
            for k in range(12):
                page.mouse.move(640 + 8 * (k % 2), 650)
                page.wait_for_timeout(250)
            save_small_png(page_screenshot(page), shots_dir / "viewer-two-checkpoints.png")
    finally:
        rc = srv.stop()
    assert rc == 0, srv.output


def page_screenshot(page):
    import cv2
    import numpy as np

    img = cv2.imdecode(np.frombuffer(page.screenshot(), np.uint8), cv2.IMREAD_COLOR)
    return img[..., ::-1]
