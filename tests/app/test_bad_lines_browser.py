"""An unparsable label line in real Chromium against a real ``cmacf-viz serve``: the page names
it (file:line, what is wrong) and offers its raw text; correcting the text and pressing
*replace line* writes the fixed line (overlay file on disk), acknowledged as saved."""

from __future__ import annotations

import shutil

import cv2
import numpy as np
import pytest
from browser_utils import (
    ServerProcess,
    browser_page,
    open_viewer,
    ready_text,
    save_small_png,
    wait_text,
)
from labels_frames import write_scene_frames

from cmacf_viz.data.labelfile import LabelFile

pytestmark = [pytest.mark.browser, pytest.mark.timeout(300)]
BAD = "60 48 0 forty 12"
FIXED = "60 48 0 40 12"


def test_bad_line_shown_and_fixed_in_the_browser(tmp_path_factory, shots_dir) -> None:
    data = tmp_path_factory.mktemp("frames")
    xdg = tmp_path_factory.mktemp("xdg")
    (stem,) = write_scene_frames(data, n=1)
    labels = data / f"{stem}_grasps.txt"
    lines = labels.read_bytes().splitlines(keepends=True)
    lines.insert(2, BAD.encode() + b"\n")
    labels.write_bytes(b"".join(lines))
    original = labels.read_bytes()
    srv = ServerProcess(["--data", str(data), "--format", "frames", "--no-record", "--model", "ggcnn"],
                        env={"XDG_DATA_HOME": str(xdg), "CMACF_VIZ_MODEL_DIR": str(tmp_path_factory.mktemp("m"))})
    try:
        with browser_page() as page:
            page.set_default_timeout(120_000)
            open_viewer(page, srv.url)
            wait_text(page, ready_text(stem, 1), timeout=120)
            wait_text(page, f"{labels.name}:3: not a number: 'forty'")  # the status line
            wait_text(page, "1 label line that does not parse")  # the editor's list
            box = page.locator("textarea")  # viser's multiline text inputs
            raw = next(t for t in box.all() if t.input_value() == BAD)
            for close in page.locator(".mantine-Notification-closeButton").all():  # the WebGL notice
                close.click(force=True)
            raw.scroll_into_view_if_needed()
            page.wait_for_timeout(500)
            shot = cv2.imdecode(np.frombuffer(page.screenshot(), np.uint8), cv2.IMREAD_COLOR)[..., ::-1]
            save_small_png(shot, shots_dir / "labels-bad-line.png")
            raw.fill(FIXED)
            page.wait_for_timeout(500)  # the value reaches the server before the click
            page.get_by_role("button", name="replace line").click()
            wait_text(page, "saved ✓ v1 · replace")
            page.wait_for_function("(t) => !document.body.textContent.includes(t)",
                                   arg="label line that does not parse", timeout=60_000)
        (out,) = (xdg / "cmacf-viz" / "labels").glob(f"*/{labels.name}")
        assert out.read_bytes().splitlines(keepends=True)[2] == FIXED.encode() + b"\n"
        assert LabelFile.read(out).findings == [] and labels.read_bytes() == original
    finally:
        rc = srv.stop()
        shutil.rmtree(data, ignore_errors=True)
    assert rc == 0, srv.output
