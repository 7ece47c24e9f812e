"""Navigation and layout in a real Chromium against a real ``cmacf-viz serve`` (issue 15).

A Cornell-like frames dataset (640 x 480, no intrinsics, an object nearer than a far table, a
red disc as a landmark) is built in tmp_path. One page checks, in order:

* the point cloud stays in its own panel: every pixel that changes when the cloud is hidden is
  background in the frame without it (a cloud that spilled would change a panel's pixels);
* the wheel zooms at the cursor: the landmark under the cursor stays under it, and grows;
* a left drag pans face-on (the landmark moves with the mouse and stays round: no orbit);
* *reset view* (R) brings back the first framing; V switches to the 3D cloud alone and back.

Screenshots go to tmp_path.
"""

from __future__ import annotations

import math
from pathlib import Path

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

pytestmark = [pytest.mark.browser, pytest.mark.timeout(600)]
MODELS = ["ggcnn", "grconvnet3"]
H, W = 480, 640
DISC = (420.0, 300.0)  # landmark centre, image pixels (u, v)


def write_cornell_like(root: Path, n: int = 2) -> list[str]:
    from cmacf_viz.data.frames import write_frame

    yy, xx = np.mgrid[0:H, 0:W]
    stems = []
    for i in range(n):
        rgb = np.stack([60 + xx * 120 // W, 90 + yy * 100 // H, np.full_like(xx, 150 + 20 * i)], -1).astype(np.uint8)
        disc = (xx - DISC[0]) ** 2 + (yy - DISC[1]) ** 2 <= 14 ** 2
        rgb[disc] = (230, 20, 20)
        depth = np.full((H, W), 1.6, np.float32)  # a far table behind ...
        depth[60:420, 80:560] = 0.7  # ... an object covering most of the frame (the median depth)
        grasps = np.array([[320.0, 240.0, 0.3, 60.0, 20.0], [200.0, 150.0, -0.8, 40.0, 15.0]])
        write_frame(root, f"cornellish{i}", rgb=rgb, depth=depth, grasps=grasps, depth_format="tiff")
        stems.append(f"cornellish{i}")
    return stems


def page_rgb(page) -> np.ndarray:
    import cv2

    img = cv2.imdecode(np.frombuffer(page.screenshot(), np.uint8), cv2.IMREAD_COLOR)
    return img[..., ::-1].copy()


def expected_screen(page, uv: tuple[float, float], key: str = "gt") -> tuple[float, float]:
    """Viewport pixel of pixel ``uv`` of panel ``key`` under the app's reset view."""
    from cmacf_viz.app import layout
    from cmacf_viz.app.navigator import GUI_WIDTH_PX
    from cmacf_viz.app.viewer import FOV

    vw, vh = page.viewport_size["width"], page.viewport_size["height"]
    panels = layout.grid_layout(MODELS, (H, W))
    pos, _ = layout.top_down_camera(panels, FOV, aspect=vw / vh, gui_fraction=GUI_WIDTH_PX / vw)
    X, Y, _ = next(p for p in panels if p.key == key).plane.pixel_to_world(uv)
    half_h = -pos[2] * math.tan(FOV / 2)
    return vw / 2 + (X - pos[0]) / half_h * vh / 2, vh / 2 + (Y - pos[1]) / half_h * vh / 2


def panel_screen_rects(page) -> dict[str, tuple[int, int, int, int]]:
    """Each panel's image on screen (x0, y0, x1, y1) under the reset view."""
    from cmacf_viz.app import layout

    out = {}
    for p in layout.grid_layout(MODELS, (H, W)):
        x0, y0 = expected_screen(page, (-0.5, -0.5), p.key)
        x1, y1 = expected_screen(page, (W - 0.5, H - 0.5), p.key)
        out[p.key] = (int(x0), int(y0), int(math.ceil(x1)), int(math.ceil(y1)))
    return out


def red_blob(img: np.ndarray, near: tuple[float, float], radius: int) -> tuple[float, float, int, float]:
    """Centroid, area and bbox aspect of the landmark's red pixels within ``radius`` of ``near``."""
    x0, y0 = int(near[0]) - radius, int(near[1]) - radius
    win = img[max(0, y0): y0 + 2 * radius, max(0, x0): x0 + 2 * radius].astype(int)
    red = (win[..., 0] > 170) & (win[..., 1] < 90) & (win[..., 2] < 90)
    ys, xs = np.nonzero(red)
    assert len(xs) > 3, f"no landmark near {near}"
    aspect = (np.ptp(xs) + 1) / (np.ptp(ys) + 1)
    return float(xs.mean() + max(0, x0)), float(ys.mean() + max(0, y0)), int(len(xs)), float(aspect)


def without_text(mask: np.ndarray, max_text_height: int = 18) -> np.ndarray:
    """``mask`` less its connected parts no taller than a line of label text. viser re-lays its
    labels out whenever the scene changes, so titles and score labels differ between any two
    shots; a cloud reaching into another panel would join the cloud's own, taller, region."""
    import cv2

    n, lab, stats, _ = cv2.connectedComponentsWithStats(mask.astype(np.uint8), connectivity=8)
    keep = np.zeros(n, bool)
    keep[1:] = stats[1:, cv2.CC_STAT_HEIGHT] > max_text_height
    return keep[lab]


def settle(page, ms: int = 1500) -> np.ndarray:
    page.wait_for_timeout(ms)
    return page_rgb(page)


def test_navigation_and_layout_in_chromium(tmp_path: Path) -> None:
    data = tmp_path / "frames"
    stems = write_cornell_like(data)
    args = ["--data", str(data), "--format", "frames", "--no-record", "--threads", "1"]
    for m in MODELS:
        args += ["--model", m]
    srv = ServerProcess(args, env={"XDG_DATA_HOME": str(tmp_path / "xdg")})
    try:
        with browser_page() as page:
            open_viewer(page, srv.url)
            wait_text(page, ready_text(stems[0], len(MODELS)), timeout=300)
            for _ in range(page.locator(".mantine-Notification-closeButton").count()):
                page.locator(".mantine-Notification-closeButton").nth(0).click()
            first = settle(page, 2500)
            save_small_png(first, tmp_path / "nav-1-reset.png")

            # 1. The cloud stays inside its own panel.
            page.get_by_text("point cloud", exact=True).click()
            no_cloud = settle(page)
            page.get_by_text("point cloud", exact=True).click()
            changed = np.abs(first.astype(int) - no_cloud.astype(int)).max(axis=-1) > 40
            changed[:, page.viewport_size["width"] - 420:] = False  # the GUI panel
            changed = without_text(changed)  # labels re-lay themselves out when the scene changes
            assert changed.sum() > 500, "the cloud is not visible"
            rects = panel_screen_rects(page)
            on_panel = np.zeros_like(changed)
            for key, (x0, y0, x1, y1) in rects.items():
                if key != "cloud":  # pixels the cloud changed inside another panel's image
                    on_panel[y0:y1, x0:x1] = changed[y0:y1, x0:x1]
            overlay = no_cloud.copy()
            overlay[changed] = (0, 0, 255)
            overlay[on_panel] = (255, 0, 255)
            save_small_png(overlay, tmp_path / "nav-0-cloud-pixels.png", width=1280)
            ex, ey = expected_screen(page, DISC)  # the reset view is the framing the rectangles assume
            bx, by, area0, _ = red_blob(first, (ex, ey), 40)
            assert math.hypot(bx - ex, by - ey) < 4.0, ((ex, ey), (bx, by))
            cx0, cy0, cx1, cy1 = rects["cloud"]
            inside = changed[cy0 - 2:cy1 + 2, cx0 - 2:cx1 + 2].sum()
            assert inside >= 0.995 * changed.sum(), "cloud pixels outside the cloud panel"
            assert on_panel.sum() == 0, f"{on_panel.sum()} cloud pixels over other panels"

            # 2. Zoom at the cursor: the landmark under the cursor stays there and grows.
            page.mouse.move(bx, by)
            for _ in range(4):
                page.mouse.wheel(0, -240)
                page.wait_for_timeout(250)
            zoomed = settle(page)
            save_small_png(zoomed, tmp_path / "nav-2-zoomed.png")
            zx, zy, area1, aspect1 = red_blob(zoomed, (bx, by), 120)
            assert area1 > 2.0 * area0, (area0, area1)
            assert math.hypot(zx - bx, zy - by) < 6.0, ((bx, by), (zx, zy))
            assert 0.8 < aspect1 < 1.25  # still face-on: a disc, not an ellipse

            # 3. A left drag pans (the landmark follows the mouse), it does not orbit.
            page.mouse.move(zx, zy)
            page.mouse.down()
            page.mouse.move(zx + 90, zy + 50, steps=10)
            page.mouse.up()
            panned = settle(page)
            save_small_png(panned, tmp_path / "nav-3-panned.png")
            px, py, area2, aspect2 = red_blob(panned, (zx + 90, zy + 50), 120)
            assert math.hypot(px - zx - 90, py - zy - 50) < 8.0, ((zx, zy), (px, py))
            assert 0.8 < aspect2 < 1.25 and area2 == pytest.approx(area1, rel=0.25)

            # 4. Reset view (R) restores the first framing.
            page.keyboard.press("r")
            reset = settle(page, 2000)
            rx, ry, area3, _ = red_blob(reset, (bx, by), 40)
            assert math.hypot(rx - bx, ry - by) < 3.0 and area3 == pytest.approx(area0, rel=0.3)

            # 5. V: the 3D cloud alone (the 2D panels, and the landmark, are hidden); R: back.
            page.keyboard.press("v")
            cloud_only = settle(page, 2000)
            save_small_png(cloud_only, tmp_path / "nav-4-3d.png")
            win = cloud_only[int(by) - 30:int(by) + 30, int(bx) - 30:int(bx) + 30].astype(int)
            assert not ((win[..., 0] > 170) & (win[..., 1] < 90) & (win[..., 2] < 90)).any()
            page.keyboard.press("r")
            back = settle(page, 2000)
            rx, ry, _, _ = red_blob(back, (bx, by), 40)
            assert math.hypot(rx - bx, ry - by) < 3.0
    finally:
        rc = srv.stop()
    assert rc == 0, srv.output
