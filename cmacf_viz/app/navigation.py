"""Navigation: a 2D image-viewer mode for the panels and a 3D orbit mode for the cloud.

viser has one 3D viewport and one orbit camera per tab, and its default mouse mapping (left
drag orbits) tilts the flat panels away from face-on as soon as someone looks at the cloud.
So each tab is in one of two modes:

* **2D** (default): the camera looks straight down on the panel desk and cannot rotate; a left
  (or right) drag pans, the wheel zooms at the cursor (the image point under the cursor stays
  under it), *fit* frames the panel at the centre of the view, *reset view* frames them all.
* **3D**: only the point cloud and its grippers are shown (the 2D panels are hidden) and the
  camera orbits around the cloud as in any viser scene.

viser 1.1's Python API sets the camera pose but not its controls' mouse mapping, so the mode is
applied in the browser by a short script sent with viser's own ``RunJavascriptMessage`` (the
mechanism viser uses to load plotly). It finds the tab's camera-controls instance (the
``camera-controls`` library under drei's ``<CameraControls>``) through the React tree of the
canvas and sets its public options: ``azimuthRotateSpeed``/``polarRotateSpeed`` (0 = no
rotation), ``mouseButtons``, ``touches`` and ``dollyToCursor``. The server also snaps a 2D
camera back to face-on if anything (the arrow keys, an old client) rotated it, so the panels
stay face-on even where the script could not run. This relies on viser 1.1's client layout
(pinned ``viser>=1.1.1,<1.2``); ``tests/app/test_navigation_browser.py`` checks it in Chromium.

The geometry here is pure (no viser): tests call it directly.
"""

from __future__ import annotations

import json
import math

import numpy as np
import numpy.typing as npt

from cmacf_viz.app.layout import Panel, top_down_camera

MODES = ("2D panels", "3D cloud")
#: Edit handles are drawn this many screen pixels across at any zoom (at least 10, issue 15).
HANDLE_SCREEN_PX = 14.0
#: A 2D camera whose view direction is further than this from straight down is snapped back.
FACE_ON_TOLERANCE_RAD = math.radians(2.0)
#: The 3D mode looks at the cloud from this far off the optical axis.
ORBIT_TILT_RAD = math.radians(40.0)

_CONTROLS_JS = """(() => {
  const mode = %s;
  const find = () => {
    for (const el of document.querySelectorAll("canvas")) {
      const key = Object.keys(el).find((k) => k.startsWith("__reactFiber$"));
      for (let f = key ? el[key] : null; f; f = f.return) {
        const v = f.memoizedProps && f.memoizedProps.value;
        const m = v && v.mutable && v.mutable.current;
        if (m && m.cameraControl) return m.cameraControl;
      }
    }
    return null;
  };
  const apply = (tries) => {
    const cc = find();
    if (!cc) { if (tries > 0) setTimeout(() => apply(tries - 1), 100); return; }
    const A = cc.constructor.ACTION || {ROTATE: 1, TRUCK: 2, DOLLY: 16, TOUCH_ROTATE: 64,
                                        TOUCH_TRUCK: 128, TOUCH_DOLLY_TRUCK: 4096};
    const flat = mode === "2d";
    cc.azimuthRotateSpeed = flat ? 0 : 1;
    cc.polarRotateSpeed = flat ? 0 : 1;
    cc.dollyToCursor = flat;
    cc.mouseButtons.left = flat ? A.TRUCK : A.ROTATE;
    cc.mouseButtons.right = A.TRUCK;
    cc.mouseButtons.middle = A.DOLLY;
    cc.mouseButtons.wheel = A.DOLLY;
    cc.touches.one = flat ? A.TOUCH_TRUCK : A.TOUCH_ROTATE;
    cc.touches.two = A.TOUCH_DOLLY_TRUCK;
    window.__cmacfNavMode = mode;
  };
  apply(100);
})();"""


def controls_script(mode: str) -> str:
    """The browser script that puts a tab's camera controls in ``mode`` (``2d`` or ``3d``)."""
    if mode not in ("2d", "3d"):
        raise ValueError(f"mode must be 2d or 3d, got {mode!r}")
    return _CONTROLS_JS % json.dumps(mode)


def world_per_pixel(distance: float, fov_rad: float, viewport_height_px: int) -> float:
    """World units per screen pixel on a plane ``distance`` in front of a perspective camera
    with vertical field of view ``fov_rad`` drawn ``viewport_height_px`` tall."""
    return 2.0 * distance * math.tan(fov_rad / 2) / max(1, viewport_height_px)


def handle_scale(world_per_px: float, radius: float, screen_px: float = HANDLE_SCREEN_PX) -> float:
    """Scale for a handle mesh of ``radius`` world units so it is ``screen_px`` pixels across."""
    return screen_px * world_per_px / (2.0 * radius)


#: Below this camera distance (world units) the view has no usable direction.
MIN_DISTANCE = 1e-9


def face_on_error(position: npt.ArrayLike, look_at: npt.ArrayLike) -> float:
    """Angle (radians) between the camera's view direction and straight down the desk (+z)."""
    d = np.asarray(look_at, dtype=np.float64) - np.asarray(position, dtype=np.float64)
    n = float(np.linalg.norm(d))
    if n == 0:
        return 0.0
    return float(math.acos(max(-1.0, min(1.0, d[2] / n))))


def face_on(position: npt.ArrayLike, look_at: npt.ArrayLike) -> tuple[tuple[float, float, float],
                                                                       tuple[float, float, float]]:
    """The face-on camera that keeps the look-at point and the distance: (position, look_at)."""
    p = np.asarray(position, dtype=np.float64)
    t = np.asarray(look_at, dtype=np.float64)
    dist = math.dist(p.tolist(), t.tolist())
    if dist < MIN_DISTANCE:  # on (or all but on) its look-at point: no direction to keep
        dist = 1.0
    t = np.array([t[0], t[1], 0.0])  # the panels lie in z = 0
    return (float(t[0]), float(t[1]), -dist), (float(t[0]), float(t[1]), 0.0)


def panel_at(panels: list[Panel], xy: npt.ArrayLike) -> Panel | None:
    """The panel containing world point ``xy`` (else the one whose centre is nearest)."""
    if not panels:
        return None
    x, y = float(np.asarray(xy)[0]), float(np.asarray(xy)[1])
    for p in panels:
        cx, cy, _ = p.plane.centre
        if abs(x - cx) <= p.plane.width / 2 and abs(y - cy) <= p.plane.height / 2:
            return p
    return min(panels, key=lambda p: math.hypot(p.plane.centre[0] - x, p.plane.centre[1] - y))


def fit_camera(panels: list[Panel], fov_rad: float, aspect: float, gui_fraction: float,
               ) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
    """Face-on camera framing ``panels`` (all of them: *reset view*; one: *fit*)."""
    return top_down_camera(panels, fov_rad, aspect=aspect, gui_fraction=gui_fraction)


def orbit_camera(panel: Panel, fov_rad: float, tilt_rad: float = ORBIT_TILT_RAD,
                 ) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
    """The 3D mode's starting camera: looking at the cloud panel's centre from ``tilt_rad`` off
    straight down, towards the bottom of the image, far enough to frame the panel."""
    cx, cy, cz = panel.plane.centre
    half = max(panel.plane.width, panel.plane.height) / 2 * 1.25
    dist = half / math.tan(fov_rad / 2)
    pos = (cx, cy + dist * math.sin(tilt_rad), cz - dist * math.cos(tilt_rad))
    return (float(pos[0]), float(pos[1]), float(pos[2])), (float(cx), float(cy), float(cz))
