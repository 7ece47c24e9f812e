"""Colourising maps with lookup tables, in plain numpy (no matplotlib at run time).

Grasp angles live on a circle of period pi (a parallel-jaw grasp is symmetric under a half
turn), so the angle map uses a *cyclic* table whose two ends meet: -pi/2 and +pi/2 get the same
colour. Angle and width heatmaps fade where the quality is low (alpha = quality x opacity), so
only the places the network believes in carry colour.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

_ANCHORS: dict[str, list[tuple[int, int, int]]] = {
    # Evenly spaced samples of the matplotlib tables (perceptually uniform, colour-blind safe).
    "viridis": [(68, 1, 84), (71, 44, 122), (59, 81, 139), (44, 113, 142), (33, 144, 141),
                (39, 173, 129), (92, 200, 99), (170, 220, 50), (253, 231, 37)],
    "magma": [(0, 0, 4), (28, 16, 68), (79, 18, 123), (129, 37, 129), (181, 54, 122),
              (229, 80, 100), (251, 135, 97), (254, 194, 135), (252, 253, 191)],
    "inferno": [(0, 0, 4), (31, 12, 72), (85, 15, 109), (136, 34, 106), (186, 54, 85),
                (227, 89, 51), (249, 140, 10), (249, 201, 50), (252, 255, 164)],
    "turbo": [(48, 18, 59), (70, 107, 227), (41, 187, 236), (49, 242, 153), (163, 253, 61),
              (237, 208, 58), (251, 128, 34), (208, 47, 5), (122, 4, 3)],
    "gray": [(0, 0, 0), (255, 255, 255)],
    # Cyclic, twilight-like: light at +-pi/2 (vertical jaw axis), dark at 0 (horizontal),
    # blue for negative angles, red for positive ones.
    "twilight": [(226, 217, 226), (150, 164, 202), (96, 111, 184), (88, 58, 142), (47, 20, 55),
                 (120, 36, 78), (174, 72, 61), (206, 150, 140), (226, 217, 226)],
}
SEQUENTIAL = ("viridis", "magma", "inferno", "turbo", "gray")
CYCLIC = ("twilight",)
LUT_SIZE = 256


def lut(name: str, n: int = LUT_SIZE) -> npt.NDArray[np.uint8]:
    """A ``(n, 3)`` uint8 table interpolated linearly between the named map's anchors."""
    try:
        anchors = np.asarray(_ANCHORS[name], dtype=np.float64)
    except KeyError:
        raise ValueError(f"unknown colormap {name!r}; known: {sorted(_ANCHORS)}") from None
    x = np.linspace(0, 1, len(anchors))
    t = np.linspace(0, 1, n)
    return np.stack([np.interp(t, x, anchors[:, c]) for c in range(3)], axis=1).round().astype(np.uint8)


_LUT_CACHE: dict[str, npt.NDArray[np.uint8]] = {}


def _cached(name: str) -> npt.NDArray[np.uint8]:
    if name not in _LUT_CACHE:
        _LUT_CACHE[name] = lut(name)
    return _LUT_CACHE[name]


def colorize(values: npt.ArrayLike, name: str = "viridis", vmin: float = 0.0, vmax: float = 1.0,
             nan_color: tuple[int, int, int] = (0, 0, 0)) -> npt.NDArray[np.uint8]:
    """Values ``(...)`` to colours ``(..., 3)`` over ``[vmin, vmax]``; NaN gets ``nan_color``."""
    v = np.asarray(values, dtype=np.float64)
    table = _cached(name)
    span = vmax - vmin if vmax > vmin else 1.0
    t = np.clip((v - vmin) / span, 0.0, 1.0)
    idx = np.nan_to_num(t * (len(table) - 1), nan=0.0).round().astype(np.intp)
    out = table[idx]
    bad = ~np.isfinite(v)
    if bad.any():
        out[bad] = nan_color
    return out


def colorize_angle(angle: npt.ArrayLike, name: str = "twilight") -> npt.NDArray[np.uint8]:
    """Angles in radians to colours on a cyclic table of period pi."""
    a = np.asarray(angle, dtype=np.float64)
    t = np.mod(a + np.pi / 2, np.pi) / np.pi  # [0, 1): -pi/2 and +pi/2 land on the same end
    table = _cached(name)
    idx = np.nan_to_num(t * len(table), nan=0.0).astype(np.intp) % len(table)
    return table[idx]


def depth_to_rgb(depth: npt.ArrayLike, name: str = "turbo") -> npt.NDArray[np.uint8]:
    """Depth in metres to colours over its 2nd-98th percentile; missing pixels black."""
    d = np.asarray(depth, dtype=np.float64)
    ok = np.isfinite(d) & (d > 0)
    if not ok.any():
        return np.zeros((*d.shape, 3), dtype=np.uint8)
    lo, hi = np.percentile(d[ok], [2, 98])
    out = colorize(np.where(ok, d, np.nan), name, float(lo), float(max(hi, lo + 1e-6)))
    return out


def width_range(maps: dict[str, np.ndarray]) -> float:
    """Upper end of the width colour scale: the map's 99th percentile (at least 1 px)."""
    w = maps.get("width")
    if w is None or not np.isfinite(w).any():
        return 1.0
    return float(max(1.0, np.nanpercentile(w, 99)))


def quality_range(maps_list) -> tuple[float, float]:
    """The quality scale over some predictions' maps: [0, 1], stretched to the real minimum and
    maximum where the values leave it (the heads are linear, so scores above 1 happen and are
    drawn as what they are, not clipped to the top colour)."""
    lo, hi = 0.0, 1.0
    for maps in maps_list:
        q = maps.get("quality")
        if q is None or not np.isfinite(q).any():
            continue
        lo, hi = min(lo, float(np.nanmin(q))), max(hi, float(np.nanmax(q)))
    return lo, hi


def heatmap_rgba(maps: dict[str, np.ndarray], kind: str, *, cmap: str = "viridis",
                 opacity: float = 0.6, width_max: float | None = None,
                 quality_span: tuple[float, float] | None = None) -> npt.NDArray[np.uint8]:
    """One of a prediction's maps as an RGBA overlay ``(H, W, 4)``.

    * ``quality``: ``cmap`` over ``quality_span`` (default :func:`quality_range` of this map:
      [0, 1] or wider), alpha = opacity.
    * ``angle``: the cyclic table over pi, alpha = quality x opacity.
    * ``width``: ``cmap`` over [0, ``width_max``] pixels, alpha = quality x opacity.
    """
    raw = np.nan_to_num(np.asarray(maps["quality"], dtype=np.float64))
    q = np.clip(raw, 0.0, 1.0)
    opacity = float(np.clip(opacity, 0.0, 1.0))
    if kind == "quality":
        lo, hi = quality_span if quality_span is not None else quality_range([maps])
        rgb = colorize(raw, cmap, lo, hi)
        alpha = np.full(q.shape, opacity)
    elif kind == "angle":
        rgb = colorize_angle(maps["angle"], cmap if cmap in CYCLIC else "twilight")
        alpha = q * opacity
    elif kind == "width":
        vmax = width_max if width_max is not None else width_range(maps)
        rgb = colorize(maps["width"], cmap, 0.0, vmax)
        alpha = q * opacity
    else:
        raise ValueError(f"unknown heatmap {kind!r}; use quality, angle or width")
    a = (alpha * 255).round().astype(np.uint8)
    return np.concatenate([rgb, a[..., None]], axis=-1)


def sample_map_at_pixels(values: npt.ArrayLike, flat_pixels: npt.ArrayLike, image_width: int,
                         window) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.bool_]]:
    """Look up a network map at image pixels (flat indices into an image ``image_width`` wide).

    ``window`` is the prediction's :class:`~cmacf_viz.core.prediction.MapWindow`. Returns the
    values and a mask of pixels that fall inside the map (nearest-neighbour lookup)."""
    m = np.asarray(values, dtype=np.float64)
    flat = np.asarray(flat_pixels, dtype=np.intp)
    uv = np.stack([flat % image_width, flat // image_width], axis=1).astype(np.float64)
    mp = np.rint(window.to_map(uv)).astype(np.intp)
    inside = (mp[:, 0] >= 0) & (mp[:, 1] >= 0) & (mp[:, 0] < m.shape[1]) & (mp[:, 1] < m.shape[0])
    out = np.full(len(flat), np.nan)
    out[inside] = m[mp[inside, 1], mp[inside, 0]]
    return out, inside
