"""Pass/fail marks in a real Chromium against a real viser server, on a known pass and known fails.

The viewer runs in-process (a fixed-output predictor object cannot be passed to ``cmacf-viz
serve``): panel ``fixed`` is tests/app/verdict_fixture.py's predictor (rank 1 passes up to 0.35,
rank 2 is on the background, rank 3 is 45° off), panel ``ggcnn`` a real, untrained torch GG-CNN.
Checked: the scene state the server sent (node names, colours, label texts), the rendered
pixels, the legend and colour bar in the page, a click on a failing prediction, and the
threshold selector. Screenshots go to ``tmp_path``; ``viewer-verdicts.png`` to ``shots_dir``
(docs/img only under ``CMACF_DOCS_SHOTS=1``).
"""

from __future__ import annotations

import math
import os

import numpy as np
import pytest
from browser_utils import (
    browser_page,
    canvas_shot,
    close_notifications,
    open_viewer,
    page_png,
    ready_text,
    save_small_png,
    wait_text,
)
from verdict_fixture import PRED, FixedPredictor, VerdictDataset

from cmacf_viz.app import legend
from cmacf_viz.app.verdicts import FAIL_COLOR, MATCHED_GT_COLOR, PASS_COLOR

pytestmark = [pytest.mark.browser, pytest.mark.timeout(300)]


def frame_panels(session, page, keys) -> None:
    """Point the tab's camera straight down at the panels ``keys`` (left of the GUI) and wait
    until the browser reports that pose back, so screen positions follow from it."""
    from cmacf_viz.app import layout
    from cmacf_viz.app.viewer import FOV, GUI_WIDTH_PX

    vw, vh = page.viewport_size["width"], page.viewport_size["height"]
    panels = [session.panel(k) for k in keys]
    pos, look = layout.top_down_camera(panels, FOV, aspect=vw / vh, gui_fraction=GUI_WIDTH_PX / vw)
    cam = session.client.camera
    cam.fov, cam.up_direction = FOV, (0.0, -1.0, 0.0)
    cam.position, cam.look_at = pos, look
    for _ in range(50):
        page.wait_for_timeout(100)
        if np.allclose(cam.position, pos, atol=1e-3):
            break
    page.wait_for_timeout(800)


def screen_of(session, page, panel_key: str, uv) -> tuple[float, float]:
    """Viewport pixel of image pixel ``uv`` on a panel, from the tab's (top-down) camera."""
    cam = session.client.camera
    vw, vh = page.viewport_size["width"], page.viewport_size["height"]
    px, py, pz = (float(v) for v in cam.position)
    X, Y, _ = session.panel(panel_key).plane.pixel_to_world(np.asarray(uv, float))
    half_h = abs(pz) * math.tan(float(cam.fov) / 2)
    return vw / 2 + (X - px) / half_h * vh / 2, vh / 2 + (Y - py) / half_h * vh / 2


def hue_pixels(shot: np.ndarray, kind: str, box) -> int:
    """Pixels in ``box`` of the pass hue (sky blue) or the fail hue (orange), as the browser
    renders them (viser's line shading lightens the colours, so hues, not exact values)."""
    x0, y0, x1, y1 = (int(v) for v in box)
    r, g, b = (shot[max(0, y0):y1, max(0, x0):x1, k].astype(int) for k in range(3))
    if kind == "pass":
        mask = (b > r + 50) & (b >= g - 10) & (b > 150)
    else:
        mask = (r > b + 80) & (g > b + 40) & (r > 180)
    return int(mask.sum())


def hue_colour(shot: np.ndarray, kind: str, box) -> np.ndarray:
    """The most saturated quarter of a hue's pixels in ``box``: the lines' centres, not their
    anti-aliased edges or the dark rim."""
    x0, y0, x1, y1 = (int(v) for v in box)
    crop = shot[max(0, y0):y1, max(0, x0):x1].reshape(-1, 3).astype(int)
    r, g, b = crop.T
    mask = ((b > r + 50) & (b >= g - 10) & (b > 150)) if kind == "pass" else \
        ((r > b + 80) & (g > b + 40) & (r > 180))
    px = crop[mask]
    sat = px.max(1) - px.min(1)
    return np.median(px[sat >= np.percentile(sat, 75)], axis=0)


def panel_box(session, page, key: str):
    p = session.panel(key)
    a = screen_of(session, page, key, (-0.5, -0.5))
    b = screen_of(session, page, key, (p.plane.image_width - 0.5, p.plane.image_height - 0.5))
    return (*a, *b)


@pytest.fixture
def served(small_predictors):
    import viser

    from cmacf_viz.app.viewer import ViewerApp

    os.environ.setdefault("OMP_NUM_THREADS", "1")
    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    app = ViewerApp(server, VerdictDataset(n=2), [FixedPredictor("fixed"), small_predictors[0]], top_k=3)
    yield app, f"http://127.0.0.1:{server.get_port()}"
    app.stop()
    server.stop()


def test_pass_and_fail_marks_in_chromium(served, tmp_path, shots_dir) -> None:
    app, url = served
    with browser_page() as page:
        open_viewer(page, url)
        wait_text(page, ready_text("v000", 2), timeout=90)
        (s,) = app.sessions.values()
        scene = s.scene
        # Scene state: the known pass solid in the pass colour, the two known fails dashed.
        good = scene.get_handle_by_name("/panels/model/fixed/pass")
        bad = scene.get_handle_by_name("/panels/model/fixed/fail")
        assert good.points.shape == (4, 2, 3) and tuple(good.colors[0, 0]) == PASS_COLOR
        assert bad.points.shape == (2 * 16, 2, 3) and tuple(bad.colors[0, 0]) == FAIL_COLOR
        matched = scene.get_handle_by_name("/panels/model/fixed/matched")
        assert tuple(matched.colors[0, 0]) == MATCHED_GT_COLOR
        labels = s._score_labels["fixed"]
        assert [labels[f"/panels/model/fixed/scores/{i}"].text for i in range(3)] == \
            ["✓ 1: 0.90", "✗ 2: 0.60", "✗ 3: 0.40"]
        assert scene.get_handle_by_name("/panels/model/fixed/match/0").text == \
            "#1 IoU 0.37 · Δθ 0° | #3 IoU 0.67 · Δθ 45°"
        # The real model's drawn predictions each carry a mark too (an untrained net may find
        # no peak at all: then its row says so in the same words).
        from cmacf_viz.core.grasp import valid_mask

        pred = app.prediction("v000", "ggcnn")
        n_real = int(valid_mask(pred.grasps[:3]).sum()) if len(pred.grasps) else 0
        real = [h.text for h in s._score_labels["ggcnn"].values() if h.visible]
        assert len(real) == n_real and all(t[0] in "✓✗" for t in real)
        if n_real == 0:
            assert "| ggcnn |" in s.metrics_md.content and "no prediction" in s.metrics_md.content
        # Legend and colour bar in the page, with the honest quality range.
        body = " ".join(page.inner_text("body").split())
        for text in ("pass if IoU >", "✓ pass", "✗ fail", "matched GT", "quality · viridis", "linear"):
            assert text in body, text
        close_notifications(page)
        frame_panels(s, page, ["gt", "model/fixed", "model/ggcnn"])
        save_small_png(page_png(page), tmp_path / "verdicts.png", width=1280)
        # The outlines on screen, over the plain image (a heatmap has blues and oranges of its own).
        box = panel_box(s, page, "model/fixed")
        s.heat_dd.value = "none"
        page.wait_for_timeout(1200)
        plain = canvas_shot(page)
        passed, failed = hue_pixels(plain, "pass", box), hue_pixels(plain, "fail", box)
        assert passed > 40, "no pass outline on screen"
        assert failed > 40, "no fail outline on screen"
        # The legend's swatches are the shades the canvas shows (legend.SHOWN).
        for kind, sent in (("pass", PASS_COLOR), ("fail", FAIL_COLOR)):
            seen = hue_colour(plain, kind, box)
            assert np.abs(seen - np.asarray(legend.shown(sent))).max() <= 45, (kind, seen)

        # Click the background prediction: its verdict and reason, in the table's words.
        x, y = screen_of(s, page, "model/fixed", PRED[1, :2])
        page.mouse.click(x, y)
        wait_text(page, "reason: IoU too low", timeout=30)
        assert s.view.selected == ("fixed", 1)
        page.wait_for_timeout(1200)
        # The selection outline covers part of that failing outline: compare the threshold
        # change below with the page in this same state.
        failed = hue_pixels(canvas_shot(page), "fail", box)

        # The threshold selector in the page: at 0.40 rank 1 fails too.
        page.locator("input[value='0.25']").first.click()
        page.get_by_role("option", name="0.40").click()
        wait_text(page, "IoU > 0.40", timeout=30)
        assert s.view.threshold == pytest.approx(0.40)
        assert scene.get_handle_by_name("/panels/model/fixed/pass") is None
        assert scene.get_handle_by_name("/panels/model/fixed/fail").points.shape == (3 * 16, 2, 3)
        page.wait_for_timeout(1200)
        after = canvas_shot(page)
        assert hue_pixels(after, "pass", box) < passed / 4, "the pass outline did not turn"
        assert hue_pixels(after, "fail", box) > failed
        save_small_png(page_png(page), tmp_path / "verdicts-0.40.png", width=1280)
        # The colour bar names the table and reaches the quality map's real maximum (1.3 > 1).
        s.heat_dd.value = "quality"
        wait_text(page, "quality · viridis", timeout=30)
        body = " ".join(page.inner_text("body").split())
        assert "1.30" in body and "heads are linear" in body
        page.get_by_text("Verdicts & legend").scroll_into_view_if_needed()
        page.wait_for_timeout(800)
        save_small_png(page_png(page), tmp_path / "legend.png", width=1280)
        # For the docs: back at 0.25 (one pass, two fails) with the legend and colour bar in view.
        s.verdict_ui.threshold_dd.value = "0.25"
        wait_text(page, "IoU > 0.25", timeout=30)
        page.wait_for_timeout(1200)
        save_small_png(page_png(page), shots_dir / "viewer-verdicts.png")  # docs/img only for docs-shots
        print("screenshots:", tmp_path)
