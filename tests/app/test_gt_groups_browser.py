"""Dense GT in a real Chromium: the densest real Jacquard scene (186 GT lines = 45 jaw groups).

The viewer runs in-process (so the test can read the scene state the server sent) with a real
untrained GG-CNN and the real label editor. Checked: the default draws one jaw axis per group
with its count; the *GT display* dropdown in the page changes what is drawn (node contents and
pixels); dragging a group's centre handle moves every jaw line of that group in the overlay file
on disk, in one journal record, with every other line byte-identical; with *one jaw at a time*
(`X`) the same drag moves one line only. The screenshot goes to ``shots_dir`` (docs/img under
``make docs-shots``: docs/labels.md shows it)."""

from __future__ import annotations

import math
import os
import sys
from pathlib import Path

import numpy as np
import pytest
from browser_utils import (
    browser_page,
    canvas_shot,
    open_viewer,
    page_png,
    ready_text,
    save_small_png,
    wait_text,
)

sys.path.insert(0, str(Path(__file__).parent))
from test_gt_display import dense_jacquard  # noqa: E402

from cmacf_viz.app import gtdisplay  # noqa: E402
from cmacf_viz.core.jawgroups import jaw_groups  # noqa: E402
from cmacf_viz.data.labelfile import LabelFile  # noqa: E402

pytestmark = [pytest.mark.browser, pytest.mark.timeout(300)]


def screen_of(session, page, uv) -> tuple[float, float]:
    """Viewport pixel of image pixel ``uv`` on the GT panel, through the camera the browser
    reports (top-down, face-on, image y down: the viewer's framing, whatever fit it chose)."""
    cam = session.client.camera
    vw, vh = page.viewport_size["width"], page.viewport_size["height"]
    X, Y, Z = session.panel("gt").plane.pixel_to_world(np.asarray(uv, float))
    pos = np.asarray(cam.position, dtype=np.float64)
    half_h = (Z - pos[2]) * math.tan(float(cam.fov) / 2)
    return vw / 2 + (X - pos[0]) / half_h * vh / 2, vh / 2 + (Y - pos[1]) / half_h * vh / 2


def green_pixels(shot: np.ndarray, box) -> int:
    """GT-green pixels in ``box`` (lines come out lighter than GT_COLOR: antialiasing on grey)."""
    x0, y0, x1, y1 = (int(v) for v in box)
    r, g, b = (shot[max(0, y0):y1, max(0, x0):x1, k].astype(int) for k in range(3))
    return int(((g > 150) & (g - r > 40) & (g - b > 40)).sum())


def choose(page, current: str, option: str) -> None:
    page.locator(f"input[value='{current}']").first.click()
    page.get_by_role("option", name=option, exact=True).click()


def wait_for(cond, page, timeout: float = 30.0) -> None:
    import time

    t0 = time.monotonic()
    while not cond():
        assert time.monotonic() - t0 < timeout, "timed out"
        page.wait_for_timeout(100)


def drag_mouse(page, start: tuple[float, float], delta: tuple[float, float], steps: int = 10) -> None:
    page.mouse.move(*start)
    page.mouse.down()
    for k in range(1, steps + 1):
        page.mouse.move(start[0] + delta[0] * k / steps, start[1] + delta[1] * k / steps)
        page.wait_for_timeout(60)
    page.mouse.up()


def changed_lines(a: bytes, b: bytes) -> list[int]:
    la, lb = a.split(b"\n"), b.split(b"\n")
    assert len(la) == len(lb)
    return [k for k in range(len(la)) if la[k] != lb[k]]


@pytest.fixture
def served(tmp_path, jacquard_samples, small_predictors):
    import viser

    from cmacf_viz.app.editing import make_editor_factory
    from cmacf_viz.app.viewer import ViewerApp
    from cmacf_viz.data.open import open_dataset

    os.environ.setdefault("OMP_NUM_THREADS", "1")
    labels = dense_jacquard(jacquard_samples, tmp_path / "jacquard")
    ds = open_dataset(tmp_path / "jacquard")
    editing = make_editor_factory(ds, overlay=tmp_path / "overlay")
    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    app = ViewerApp(server, ds, small_predictors[:1], top_k=3, editor_factory=editing)
    yield app, editing, labels, f"http://127.0.0.1:{server.get_port()}"
    app.stop()
    editing.close()
    server.stop()


def test_dense_gt_modes_and_group_drag_in_chromium(served, shots_dir) -> None:
    app, editing, labels, url = served
    pristine = labels.read_bytes()
    g = LabelFile.read(labels).grasps()
    assert len(jaw_groups(g)) == 45
    with browser_page(1600, 1000) as page:
        page.set_default_timeout(120_000)
        open_viewer(page, url)
        wait_text(page, ready_text(LabelFile.read(labels).path.name.removesuffix("_grasps.txt"), 1), timeout=120)
        (s,) = app.sessions.values()
        for btn in page.locator(".mantine-Notification-closeButton").all():
            btn.click(force=True)
        page.wait_for_timeout(1500)
        scene = s.scene
        want = {m: len(gtdisplay.gt_layers(g, m).all_segments()) for m in ("jaw axes", "all")}
        rects = scene.get_handle_by_name("/panels/gt/rects")
        assert rects.points.shape[0] == want["jaw axes"]  # default on a dense scene: jaw axes + counts
        assert len(gtdisplay.gt_layers(g).segments) == 3 * 45
        p = s.panel("gt").plane
        box = (*screen_of(s, page, (-0.5, -0.5)), *screen_of(s, page, (p.image_width - 0.5, p.image_height - 0.5)))
        axes_shot = canvas_shot(page)
        full = page_png(page)
        x0, y0, x1, y1 = (int(round(v)) for v in box)
        save_small_png(full[max(0, y0 - 24):y1 + 2, max(0, x0 - 2):x1 + 2], shots_dir / "labels-dense-gt.png")

        # The GT display dropdown in the page: the matched lines, then every line. ("all" last:
        # the split dropdown shows "all" too, so that value cannot pick this one.)
        choose(page, "auto", "matched")
        wait_for(lambda: s.view.gt_mode == "matched", page)
        page.wait_for_timeout(500)
        v = app.verdict(s.sample, s.view.models[0])
        h = scene.get_handle_by_name("/panels/gt/rects")
        shown = 0 if h is None else h.points.shape[0]
        assert shown == len(gtdisplay.gt_layers(g, "matched", matched=[] if v is None else [v.best_gt]).all_segments())
        assert shown < want["jaw axes"]
        choose(page, "matched", "all")
        wait_for(lambda: scene.get_handle_by_name("/panels/gt/rects").points.shape[0] == want["all"] == 4 * 186, page)
        page.wait_for_timeout(1500)
        all_shot = canvas_shot(page)
        save_small_png(page_png(page)[max(0, y0 - 24):y1 + 2, max(0, x0 - 2):x1 + 2], shots_dir / "labels-dense-all.png")
        assert green_pixels(all_shot, box) > 1.5 * green_pixels(axes_shot, box) > 0
        s.gt_mode_dd.value = "jaw axes"  # back (from the server side: see above)
        wait_for(lambda: scene.get_handle_by_name("/panels/gt/rects").points.shape[0] == want["jaw axes"], page)

        # Select the second grasp (Space twice: rows 5-6, opening 183 px, 2 jaws) and drag its centre.
        page.evaluate("document.activeElement && document.activeElement.blur()")  # keys to the page, not the dropdown
        page.keyboard.press("Space")
        wait_text(page, "grasp 1 of 45 · 5 jaws")
        page.keyboard.press("Space")
        wait_text(page, "grasp 2 of 45 · 2 jaws")
        ed = s.editor
        assert ed.group_rows().tolist() == [5, 6]
        page.wait_for_timeout(1000)
        start = screen_of(s, page, ed.selection_grasp()[:2])
        drag_mouse(page, start, (25, 15))
        wait_text(page, "saved ✓ v1 · set_group")
        target = editing.store.target_path(s.sample.id)
        after = target.read_bytes()
        assert changed_lines(pristine, after) == [5, 6]  # both jaw lines moved, nothing else
        moved = LabelFile.read(target).grasps()
        d = moved[[5, 6], :2] - g[[5, 6], :2]
        assert np.allclose(d[0], d[1]) and np.hypot(*d[0]) > 10
        assert np.array_equal(moved[[5, 6], 2:], g[[5, 6], 2:])  # angle, opening, each jaw as they were
        assert len(editing.store.journal.records) == 1
        assert labels.read_bytes() == pristine  # overlay mode: the dataset itself is untouched
        page.wait_for_timeout(800)
        save_small_png(page_png(page)[max(0, y0 - 24):y1 + 2, max(0, x0 - 2):x1 + 2], shots_dir / "labels-group-drag.png")

        # One jaw at a time (X): the same drag moves only the selected line.
        page.keyboard.press("x")
        wait_text(page, "one jaw of 2")
        assert ed.group_rows() is None and ed.selected == 5
        page.wait_for_timeout(800)
        drag_mouse(page, screen_of(s, page, ed.selection_grasp()[:2]), (0, 20))
        wait_text(page, "saved ✓ v2 · set")
        assert changed_lines(after, target.read_bytes()) == [5]
