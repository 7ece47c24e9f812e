"""Where things sit in the viewer's scene, as pure geometry (no viser).

The scene is one flat "desk" of panels in the world plane ``z = 0``: the world frame is chosen
like an image (x right, y down, looking along +z), so a camera at ``z < 0`` looking down +z sees
every panel the right way up (the app sets viser's up direction to ``-y``). Each panel is an
image plane one world unit wide; the grid holds the GT/RGB panel, the depth panel, one panel per
model and the 3D point-cloud panel, all showing the same sample.

Clicks, drags and the label editor go through :class:`ImagePlane` to turn world points into
image pixels and back, so every consumer uses the same mapping.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from cmacf_viz.core.grasp import grasps_to_corners, valid_mask
from cmacf_viz.core.prediction import MapWindow

PANEL_WIDTH = 1.0
PANEL_GAP = 0.12
TITLE_OFFSET = 0.03

GT_COLOR = (40, 220, 60)
NEG_COLOR = (230, 40, 40)
HIGHLIGHT_COLOR = (255, 255, 255)
# Distinct from GT green and cneg red; assigned to models in order of selection.
MODEL_PALETTE: tuple[tuple[int, int, int], ...] = (
    (255, 150, 20),  # orange
    (40, 140, 255),  # blue
    (235, 60, 220),  # magenta
    (0, 215, 215),  # cyan
    (250, 235, 40),  # yellow
    (150, 90, 255),  # violet
    (255, 110, 140),  # pink
    (150, 200, 80),  # olive
)


def model_color(index: int) -> tuple[int, int, int]:
    """The colour of the ``index``-th model (cycles through the palette)."""
    return MODEL_PALETTE[index % len(MODEL_PALETTE)]


@dataclass(frozen=True, slots=True)
class ImagePlane:
    """An image of ``image_width`` x ``image_height`` pixels drawn as a plane in the world.

    ``centre`` is the world position of the image centre, ``width`` its world width (height
    follows the aspect ratio). Pixel ``(u, v)`` = (column, row) with pixel centres at integers;
    the world axes run with the image axes (x right, y down)."""

    centre: tuple[float, float, float]
    width: float
    image_width: int
    image_height: int

    @property
    def height(self) -> float:
        return self.width * self.image_height / self.image_width

    @property
    def scale(self) -> float:
        """World units per image pixel."""
        return self.width / self.image_width

    def pixel_to_world(self, uv: npt.ArrayLike, z: float | None = None) -> npt.NDArray[np.float64]:
        """Pixels ``(..., 2)`` to world points ``(..., 3)`` on the plane (or at height ``z``)."""
        p = np.asarray(uv, dtype=np.float64)
        cx, cy, cz = self.centre
        x = cx + (p[..., 0] + 0.5 - self.image_width / 2) * self.scale
        y = cy + (p[..., 1] + 0.5 - self.image_height / 2) * self.scale
        zz = np.full_like(x, cz if z is None else z)
        return np.stack([x, y, zz], axis=-1)

    def world_to_pixel(self, p_world: npt.ArrayLike) -> npt.NDArray[np.float64]:
        """World points ``(..., 3)`` (or ``(..., 2)``) to pixels ``(..., 2)``; z is ignored."""
        p = np.asarray(p_world, dtype=np.float64)
        cx, cy, _ = self.centre
        u = (p[..., 0] - cx) / self.scale + self.image_width / 2 - 0.5
        v = (p[..., 1] - cy) / self.scale + self.image_height / 2 - 0.5
        return np.stack([u, v], axis=-1)

    def ray_to_pixel(self, origin: npt.ArrayLike, direction: npt.ArrayLike) -> npt.NDArray[np.float64] | None:
        """Where a click ray meets the plane, in pixels; None if it runs parallel or away."""
        o = np.asarray(origin, dtype=np.float64)
        d = np.asarray(direction, dtype=np.float64)
        if abs(d[2]) < 1e-12:
            return None
        t = (self.centre[2] - o[2]) / d[2]
        if t < 0:
            return None
        return self.world_to_pixel(o + t * d)

    def contains_pixel(self, uv: npt.ArrayLike) -> bool:
        u, v = np.asarray(uv, dtype=np.float64)
        return bool(-0.5 <= u < self.image_width - 0.5 and -0.5 <= v < self.image_height - 0.5)

    def window_rect(self, window: MapWindow) -> tuple[tuple[float, float, float], float, float]:
        """World centre, width and height of a network map that covers ``window`` of the image."""
        top_left = self.pixel_to_world((window.left - 0.5, window.top - 0.5))
        w = window.width * self.scale
        h = window.height * self.scale
        return (float(top_left[0] + w / 2), float(top_left[1] + h / 2), self.centre[2]), w, h


@dataclass(frozen=True, slots=True)
class Panel:
    """One cell of the grid: ``kind`` is ``rgb`` (GT), ``depth``, ``model`` or ``cloud``."""

    key: str
    title: str
    kind: str
    col: int
    row: int
    plane: ImagePlane
    model: str | None = None

    @property
    def title_position(self) -> tuple[float, float, float]:
        cx, cy, cz = self.plane.centre
        return (cx - self.plane.width / 2, cy - self.plane.height / 2 - TITLE_OFFSET, cz)


def grid_shape(n: int, max_columns: int = 4) -> tuple[int, int]:
    """Columns and rows for ``n`` panels: close to square, at most ``max_columns`` wide."""
    cols = max(1, min(max_columns, math.ceil(math.sqrt(n))))
    return cols, math.ceil(n / cols)


def grid_layout(models: list[str], image_size: tuple[int, int], *, with_depth: bool = True,
                with_cloud: bool = True, max_columns: int = 4,
                titles: dict[str, str] | None = None) -> list[Panel]:
    """Panels for one sample of ``image_size = (height, width)``: GT/RGB, depth, one per model
    (keyed by label, titled ``titles[label]`` when given), then the 3D cloud, row by row."""
    h, w = image_size
    specs: list[tuple[str, str, str, str | None]] = [("gt", "GT / RGB", "rgb", None)]
    if with_depth:
        specs.append(("depth", "depth", "depth", None))
    specs += [(f"model/{m}", (titles or {}).get(m, m), "model", m) for m in models]
    if with_cloud:
        specs.append(("cloud", "3D point cloud", "cloud", None))
    cols, _ = grid_shape(len(specs), max_columns)
    height = PANEL_WIDTH * h / w
    panels = []
    for i, (key, title, kind, model) in enumerate(specs):
        col, row = i % cols, i // cols
        centre = (col * (PANEL_WIDTH + PANEL_GAP), row * (height + PANEL_GAP), 0.0)
        panels.append(Panel(key, title, kind, col, row, ImagePlane(centre, PANEL_WIDTH, w, h), model))
    return panels


def layout_bounds(panels: list[Panel]) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """World ``(min_xy, max_xy)`` of all panels (for framing the top-down camera)."""
    lo = np.array([p.plane.centre[:2] for p in panels]) - np.array(
        [[p.plane.width / 2, p.plane.height / 2] for p in panels])
    hi = np.array([p.plane.centre[:2] for p in panels]) + np.array(
        [[p.plane.width / 2, p.plane.height / 2] for p in panels])
    return lo.min(axis=0), hi.max(axis=0)


def top_down_camera(panels: list[Panel], fov_rad: float = 1.0, aspect: float = 16 / 9,
                    margin: float = 1.06, gui_fraction: float = 0.0,
                    ) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
    """Camera ``(position, look_at)`` that frames all panels from straight above (``-z``).

    ``fov_rad`` is the vertical field of view, ``aspect`` the viewport's width / height and
    ``gui_fraction`` the share of the viewport's width the GUI panel covers on the right: the
    panels are framed in the part of the viewport left of it."""
    lo, hi = layout_bounds(panels)
    centre = (lo + hi) / 2
    free = max(0.2, 1.0 - gui_fraction)
    half_w, half_h = (hi - lo) / 2 * margin
    half_h = max(half_h, half_w / (aspect * free))
    dist = half_h / math.tan(fov_rad / 2)
    visible_w = 2 * half_h * aspect
    x = float(centre[0] + gui_fraction / 2 * visible_w)
    return (x, float(centre[1]), -dist), (x, float(centre[1]), 0.0)


def rect_segments(grasps: npt.ArrayLike, plane: ImagePlane, z: float | None = None) -> npt.NDArray[np.float32]:
    """Rectangles ``(N, 5)`` to line segments ``(4 M, 2, 3)`` on the plane (invalid rows skipped).

    The plate edges ``p0-p1`` and ``p2-p3`` come first in each group of four, so a caller can
    colour them apart from the jaw-travel edges if it wants to."""
    g = np.asarray(grasps, dtype=np.float64).reshape(-1, 5)
    g = g[valid_mask(g)] if len(g) else g
    if len(g) == 0:
        return np.zeros((0, 2, 3), dtype=np.float32)
    c = plane.pixel_to_world(grasps_to_corners(g), z)  # (M, 4, 3)
    order = [(0, 1), (2, 3), (1, 2), (3, 0)]
    segs = np.stack([np.stack([c[:, a], c[:, b]], axis=1) for a, b in order], axis=1)
    return segs.reshape(-1, 2, 3).astype(np.float32)


def segment_colors(n_segments: int, color: tuple[int, int, int]) -> npt.NDArray[np.uint8]:
    """Per-point colours ``(n, 2, 3)`` for ``n`` segments of one colour."""
    return np.broadcast_to(np.asarray(color, dtype=np.uint8), (n_segments, 2, 3)).copy()


def point_in_rects(grasps: npt.ArrayLike, uv: npt.ArrayLike) -> npt.NDArray[np.bool_]:
    """Which rectangles contain pixel ``uv`` (in each rectangle's own frame)."""
    g = np.asarray(grasps, dtype=np.float64).reshape(-1, 5)
    u, v = np.asarray(uv, dtype=np.float64)
    dx, dy = u - g[:, 0], v - g[:, 1]
    cos, sin = np.cos(g[:, 2]), np.sin(g[:, 2])
    along = dx * cos - dy * sin  # jaw axis is (cos a, -sin a) in image coordinates
    across = dx * sin + dy * cos
    inside = (np.abs(along) <= g[:, 3] / 2) & (np.abs(across) <= g[:, 4] / 2)
    return inside & valid_mask(g)


def nearest_rect(grasps: npt.ArrayLike, uv: npt.ArrayLike, max_distance: float = 25.0) -> int | None:
    """Index of the rectangle a click at ``uv`` picks: among those containing it the one whose
    centre is closest; else the closest centre within ``max_distance`` pixels; else None."""
    g = np.asarray(grasps, dtype=np.float64).reshape(-1, 5)
    if len(g) == 0:
        return None
    d = np.hypot(g[:, 0] - uv[0], g[:, 1] - uv[1])
    d = np.where(valid_mask(g), d, np.inf)
    inside = point_in_rects(g, uv)
    if inside.any():
        return int(np.argmin(np.where(inside, d, np.inf)))
    i = int(np.argmin(d))
    return i if d[i] <= max_distance else None
