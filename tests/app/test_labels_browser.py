"""GT editing in a real Chromium against a real ``cmacf-viz serve``: drag a handle and check the
label file on disk, undo restores it byte for byte, two pages editing the same sample both keep
their edits. Screenshots go to a temporary
folder (``make docs-shots`` writes them to docs/img/ for docs/labels.md)."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest
from browser_utils import (
    ServerProcess,
    browser_page,
    canvas_shot,
    open_viewer,
    page_png,
    ready_text,
    save_small_png,
    wait_text,
)
from labels_frames import write_scene_frames

from cmacf_viz.data.labelfile import LabelFile

pytestmark = [pytest.mark.browser, pytest.mark.timeout(300)]


@pytest.fixture(scope="module")
def served(tmp_path_factory):
    data = tmp_path_factory.mktemp("frames")
    xdg = tmp_path_factory.mktemp("xdg")
    stems = write_scene_frames(data, n=3)
    pristine = (data / f"{stems[0]}_grasps.txt").read_bytes()
    # An empty model dir: ggcnn runs untrained, so no heatmap or predicted rectangle shares a
    # colour with the handles this test finds on screen (the shipped ggcnn's overlays do).
    no_models = tmp_path_factory.mktemp("no-models")
    srv = ServerProcess(["--data", str(data), "--format", "frames", "--no-record", "--model", "ggcnn"],
                        env={"XDG_DATA_HOME": str(xdg), "CMACF_VIZ_MODEL_DIR": str(no_models)})
    yield srv, stems, data, xdg, pristine
    rc = srv.stop()
    assert rc == 0, srv.output
    shutil.rmtree(data, ignore_errors=True)


def overlay_file(xdg: Path, stem: str) -> Path:
    (hit,) = (xdg / "cmacf-viz" / "labels").glob(f"*/{stem}_grasps.txt")
    return hit


def blob(shot: np.ndarray, kind: str) -> tuple[float, float]:
    """Centre of the handle of one colour in a canvas screenshot (lighting varies the shade)."""
    r, g, b = (shot[..., k].astype(int) for k in range(3))
    if kind == "rotate":  # magenta
        mask = (r > 150) & (g < 130) & (b > 150) & (np.abs(r - b) < 90)
    else:  # "end": orange
        mask = (r > 170) & (g > 90) & (g < 170) & (b < 60)
    import cv2

    mask[:, shot.shape[1] // 2:] = False  # the GT panel is the left column
    n, _, stats, centres = cv2.connectedComponentsWithStats(mask.astype(np.uint8))
    assert n > 1, f"no {kind} handle visible"
    k = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))  # one handle (two ends share a colour)
    return float(centres[k][0]), float(centres[k][1])


def dismiss_notifications(page) -> None:
    """Close viser's "Software WebGL" notice (it covers the GT panel in screenshots)."""
    try:
        wait_text(page, "Software WebGL", timeout=10)
    except Exception:
        return
    for btn in page.locator(".mantine-Notification-closeButton").all():
        try:
            btn.click(timeout=10_000, force=True)
        except Exception:  # it may close itself meanwhile; only the screenshots care
            pass
    page.wait_for_timeout(500)


def show_editor_panel(page) -> None:
    page.get_by_text("Edit GT").first.scroll_into_view_if_needed()


def drag_mouse(page, start: tuple[float, float], delta: tuple[float, float], steps: int = 10) -> None:
    box = page.locator("canvas").first.bounding_box()
    x0, y0 = box["x"] + start[0], box["y"] + start[1]
    page.mouse.move(x0, y0)
    page.mouse.down()
    for k in range(1, steps + 1):
        page.mouse.move(x0 + delta[0] * k / steps, y0 + delta[1] * k / steps)
        page.wait_for_timeout(60)
    page.mouse.up()


def test_drag_undo_and_two_pages(served, shots_dir) -> None:
    srv, stems, data, xdg, pristine = served
    with browser_page() as page:
        page.set_default_timeout(120_000)  # software GL on a shared 2-core machine is slow
        open_viewer(page, srv.url)
        wait_text(page, ready_text(stems[0], 1), timeout=120)
        dismiss_notifications(page)
        # Click the GT rectangles' common centre on the GT panel: selects rectangle 0.
        shot = canvas_shot(page)
        r, g, b = (shot[..., k].astype(int) for k in range(3))
        green = (g > 150) & (g - r > 40) & (g - b > 40)  # GT green, lightened by antialiasing
        green[shot.shape[0] // 2:, :] = False
        green[:, shot.shape[1] // 3:] = False  # the GT panel: top-left cell of the grid
        ys, xs = np.nonzero(green)
        assert len(xs) > 20, "GT rectangles not visible"
        box = page.locator("canvas").first.bounding_box()
        cx, cy = (xs.min() + xs.max()) / 2, (ys.min() + ys.max()) / 2  # both rectangles' centre
        page.mouse.click(box["x"] + float(cx), box["y"] + float(cy))
        wait_text(page, "rectangle 0 of 2")
        page.wait_for_timeout(800)
        show_editor_panel(page)
        save_small_png(page_png(page), shots_dir / "labels-select.png")

        # Drag the rotate handle (magenta) up: the file on disk changes angle only.
        drag_mouse(page, blob(canvas_shot(page), "rotate"), (-10, -50))
        wait_text(page, "saved ✓ v1")
        g = LabelFile.read(overlay_file(xdg, stems[0])).grasps()
        assert abs(g[0, 2]) > np.radians(10) and g[0, 3] == 40 and g[0, 4] == 12
        assert (data / f"{stems[0]}_grasps.txt").read_bytes() == pristine  # overlay mode
        page.wait_for_timeout(500)
        save_small_png(page_png(page), shots_dir / "labels-drag.png")

        # Drag a jaw end: opening changes, the other end stays.
        before = LabelFile.read(overlay_file(xdg, stems[0])).grasps()[0]
        drag_mouse(page, blob(canvas_shot(page), "end"), (25, 0))
        wait_text(page, "saved ✓ v2")
        after = LabelFile.read(overlay_file(xdg, stems[0])).grasps()[0]
        assert abs(after[3] - before[3]) > 3

        # Undo twice restores the original bytes.
        page.keyboard.press("Control+z")
        wait_text(page, "saved ✓ v3 · undo")
        page.keyboard.press("Control+z")
        wait_text(page, "saved ✓ v4 · undo")
        assert overlay_file(xdg, stems[0]).read_bytes() == pristine

        # Training-target preview (middle third of each rectangle).
        page.keyboard.press("t")
        page.wait_for_timeout(1500)
        save_small_png(page_png(page), shots_dir / "labels-target.png")
        page.keyboard.press("t")

        # A second page on the same sample: each page edits a different rectangle.
        page2 = page.context.browser.new_page(viewport={"width": 1280, "height": 720})
        page2.set_default_timeout(120_000)
        page2.console_log = []  # type: ignore[attr-defined]
        page2.on("console", lambda msg: page2.console_log.append(msg.text))  # type: ignore[attr-defined]
        open_viewer(page2, srv.url)
        wait_text(page2, ready_text(stems[0], 1), timeout=120)
        page.bring_to_front()
        page.keyboard.press("l")  # page 1: rectangle 0 one pixel right
        wait_text(page, "saved ✓ v5")
        page2.bring_to_front()
        page2.keyboard.press("Space")
        page2.keyboard.press("Space")
        wait_text(page2, "rectangle 1 of 2 · v5")  # page 2 was redrawn with page 1's edit
        page2.keyboard.press("k")  # page 2: rectangle 1 one pixel down
        wait_text(page2, "saved ✓ v6")
        g = LabelFile.read(overlay_file(xdg, stems[0])).grasps()
        orig = LabelFile.parse(pristine.decode(), "x", "frames").grasps()
        assert g[0, 0] == orig[0, 0] + 1 and g[1, 1] == orig[1, 1] + 1  # neither edit lost
        wait_text(page, "rectangle 0 of 2 · v6")  # and page 1 shows page 2's edit
