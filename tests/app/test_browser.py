"""The viewer in a real Chromium against a real ``cmacf-viz serve`` (one server, one page).

Steps run in order inside one test (starting Chromium and the models once keeps the suite
short on a 2-core machine); screenshots go to a temporary folder
(``make docs-shots`` writes them to docs/img/ for docs/viewer.md).
"""

from __future__ import annotations

from pathlib import Path

import pytest
from browser_utils import (
    REPO,
    ServerProcess,
    browser_page,
    canvas_shot,
    changed_fraction,
    close_notifications,
    open_viewer,
    page_png,
    ready_text,
    save_small_png,
    wait_changed,
    wait_text,
)

pytestmark = [pytest.mark.browser, pytest.mark.timeout(240)]
IMG = REPO / "docs" / "img"
MODELS = ["cmacf", "grconvnet3"]  # the shipped checkpoints (model/*.safetensors)


@pytest.fixture(scope="module")
def served(tmp_path_factory):
    """``cmacf-viz serve`` on the bundled demo set (no --data) with two shipped, trained models;
    the label overlay goes to a temporary XDG data dir."""
    from cmacf_viz.data.open import open_dataset
    from cmacf_viz.data.synth import demo_path

    ids = open_dataset(demo_path()).ids
    args = ["--no-record"]
    for m in MODELS:
        args += ["--model", m]
    srv = ServerProcess(args, env={"XDG_DATA_HOME": str(tmp_path_factory.mktemp("xdg"))})
    yield srv, ids
    rc = srv.stop()
    assert rc == 0, srv.output


def test_viewer_in_chromium(served, shots_dir: Path) -> None:
    srv, stems = served
    with browser_page() as page:
        open_viewer(page, srv.url)
        # First sample with both models' overlays drawn.
        wait_text(page, ready_text(stems[0], len(MODELS)), timeout=90)
        body = page.inner_text("body")
        for m in MODELS:  # the GUI lists each model by its registry name
            assert m in body
        assert "untrained" not in body  # shipped checkpoints, not fresh weights
        close_notifications(page)
        page.wait_for_timeout(800)
        first = canvas_shot(page)
        save_small_png(page_png(page), shots_dir / "viewer-overview.png")

        # Next via the hotkey changes the sample and the scene.
        page.keyboard.press("n")
        wait_text(page, ready_text(stems[1], len(MODELS)), timeout=90)
        second = wait_changed(page, first)
        assert changed_fraction(first, second) > 0.002
        # ... and the prev button brings the first back.
        page.get_by_role("button", name="◀ prev (P)").click()
        wait_text(page, ready_text(stems[0], len(MODELS)), timeout=60)

        # Heatmap: cycling quality -> angle changes the rendered pixels.
        page.wait_for_timeout(800)
        before = canvas_shot(page)
        page.keyboard.press("h")
        after = wait_changed(page, before)
        assert changed_fraction(before, after) > 0.002, "heatmap toggle did not change the canvas"
        save_small_png(page_png(page), shots_dir / "viewer-angle-heatmap.png")

        # The 3D view shows the point cloud: hiding it changes the cloud panel's pixels.
        page.wait_for_timeout(500)
        with_cloud = canvas_shot(page)
        page.get_by_text("point cloud", exact=True).click()
        without = wait_changed(page, with_cloud)
        assert changed_fraction(with_cloud, without) > 0.002, "point cloud not visible"
        page.get_by_text("point cloud", exact=True).click()
        restored = wait_changed(page, without)

        # Click a GT rectangle in 2D: its gripper is highlighted in 3D and its pose listed.
        x, y = screen_of(page, "gt", (120.0, 120.0))
        page.mouse.click(x, y)
        wait_text(page, "3D centre (", timeout=30)
        highlighted = wait_changed(page, restored)
        assert changed_fraction(restored, highlighted) > 0.0005
        # The 3D mode (V) shows the cloud alone; a drag there orbits it.
        page.keyboard.press("v")
        page.wait_for_timeout(1500)
        cx, cy = page.viewport_size["width"] * 0.35, page.viewport_size["height"] * 0.5
        page.mouse.move(cx, cy)
        page.mouse.down()
        page.mouse.move(cx + 60, cy - 90, steps=8)
        page.mouse.up()
        page.wait_for_timeout(1500)
        save_small_png(page_png(page), shots_dir / "viewer-3d.png")


def screen_of(page, panel_key: str, uv: tuple[float, float]) -> tuple[float, float]:
    """Viewport pixel of image pixel ``uv`` on a panel, from the app's own top-down framing."""
    import math

    from cmacf_viz.app import layout
    from cmacf_viz.app.viewer import FOV, GUI_WIDTH_PX

    vw, vh = page.viewport_size["width"], page.viewport_size["height"]
    panels = layout.grid_layout(MODELS, (240, 240))
    pos, _ = layout.top_down_camera(panels, FOV, aspect=vw / vh, gui_fraction=GUI_WIDTH_PX / vw)
    panel = next(p for p in panels if p.key == panel_key)
    X, Y, _ = panel.plane.pixel_to_world(uv)
    half_h = -pos[2] * math.tan(FOV / 2)
    return vw / 2 + (X - pos[0]) / half_h * vh / 2, vh / 2 + (Y - pos[1]) / half_h * vh / 2


def test_screenshots_are_small() -> None:
    shots = sorted(Path(IMG).glob("viewer-*.png"))  # the committed docs screenshots
    if not shots:
        pytest.skip("no screenshots yet (run the browser test first)")
    for p in shots:
        assert p.stat().st_size < 600_000, p
