"""What the browser is sent for a sample's panels, computed once per sample and size.

A 1024 x 1024 Jacquard frame shown in a panel a few hundred screen pixels wide does not need
its full resolution on the wire, nor colouring and downscaling again for each of the 6-8 panels
that show it and on every step back to it. :class:`DisplayCache` holds, per sample and display
size, the downscaled RGB, the colourised depth, and the per-sample numbers the 3D panel needs
(the fill depth for grasps over missing depth, the subsampled cloud), shared by every tab.

Entries are keyed by the sample id and the identity of its image arrays, so a label edit (a new
:class:`Sample` with the same images) keeps its textures and a re-read frame does not.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np
import numpy.typing as npt

from cmacf_viz.app import colormaps
from cmacf_viz.app.layout import GT_COLOR, ImagePlane
from cmacf_viz.app.lru import LruCache
from cmacf_viz.core.camera import Intrinsics
from cmacf_viz.data.sample import Sample

#: Texture sides the viewer sends (longest side, pixels): a small fixed set, so a slightly
#: different window size reuses the cached texture instead of making another.
SIDE_BUCKETS = (256, 384, 512, 768, 1024, 1536, 2048)


def display_side(panel_screen_px: float, *, device_pixel_ratio: float = 1.0,
                 buckets: tuple[int, ...] = SIDE_BUCKETS) -> int:
    """The texture side for a panel ``panel_screen_px`` CSS pixels wide: the smallest bucket at
    least that many device pixels (the largest bucket beyond it)."""
    need = max(1.0, panel_screen_px * device_pixel_ratio)
    for b in buckets:
        if b >= need:
            return b
    return buckets[-1]


def downscale(image: npt.NDArray[np.uint8], max_side: int) -> npt.NDArray[np.uint8]:
    """Area-filtered copy whose longest side is at most ``max_side`` (the image itself if it is
    no larger); the panel keeps the full-resolution geometry."""
    h, w = image.shape[:2]
    s = max_side / max(h, w)
    if s >= 1:
        return image
    return cv2.resize(image, (max(1, round(w * s)), max(1, round(h * s))), interpolation=cv2.INTER_AREA)


def fill_depth(depth: npt.NDArray[np.float32]) -> float:
    """The depth used under grasps whose centre has none: the median valid depth (1 m if the
    map holds none). One full-image median per sample, not per drawn gripper set."""
    d = np.asarray(depth)
    ok = d[np.isfinite(d) & (d > 0)]
    return float(np.median(ok)) if ok.size else 1.0


def depth_display(depth: npt.NDArray[np.float32], side: int, name: str = "turbo") -> npt.NDArray[np.uint8]:
    """Depth coloured as :func:`colormaps.depth_to_rgb` does (turbo over the 2nd-98th
    percentile of the valid depth, missing pixels black), at display size.

    Downscaled before colouring (7x fewer pixels to colour at 384 px from 1024², 95 -> 15 ms
    on this CPU): each display pixel is the mean of the valid depths under it, and missing
    where fewer than half of them are valid, so holes are not averaged into false depths. The
    percentiles come from every 4th row and column (a 16th of the pixels)."""
    d = np.asarray(depth, dtype=np.float32)
    ok = np.isfinite(d) & (d > 0)
    h, w = d.shape
    s = side / max(h, w)
    if s >= 1 or not ok.any():
        return colormaps.depth_to_rgb(d, name)
    sample = d[::4, ::4][ok[::4, ::4]]
    if sample.size == 0:
        sample = d[ok]
    lo, hi = np.percentile(sample, [2, 98])
    size = (max(1, round(w * s)), max(1, round(h * s)))
    okf = ok.astype(np.float32)
    total = cv2.resize(np.where(ok, d, 0).astype(np.float32), size, interpolation=cv2.INTER_AREA)
    frac = cv2.resize(okf, size, interpolation=cv2.INTER_AREA)
    small = np.where(frac >= 0.5, total / np.maximum(frac, 1e-6), np.nan)
    return np.ascontiguousarray(colormaps.colorize(small, name, float(lo), float(max(hi, lo + 1e-6))))


def _array_key(a: Any) -> int:
    return 0 if a is None else id(a)


class DisplayCache(LruCache):
    """Thread-safe LRU of per-sample display data (see the module docstring).

    ``capacity`` counts entries (one per sample, size and kind); at the default display size a
    1024² sample's entries take about 0.5 MB, so the default holds the neighbourhood a user
    steps through without growing with the dataset."""

    def __init__(self, capacity: int = 256) -> None:
        super().__init__(capacity)

    @staticmethod
    def _key(sample: Sample, kind: str, *extra: Any) -> tuple:
        return (sample.id, _array_key(sample.rgb), _array_key(sample.depth), kind, *extra)

    def rgb(self, sample: Sample, side: int) -> npt.NDArray[np.uint8]:
        """The panel RGB at ``side`` (the depth colourised for depth-only sources)."""
        def make() -> npt.NDArray[np.uint8]:
            if sample.rgb is not None:
                return np.ascontiguousarray(downscale(sample.rgb, side))
            return self.depth_rgb(sample, side)
        return self.get_or_make(self._key(sample, "rgb", side), make)

    def depth_rgb(self, sample: Sample, side: int) -> npt.NDArray[np.uint8]:
        """The depth panel's image at ``side``: see :func:`depth_display`."""
        assert sample.depth is not None
        return self.get_or_make(self._key(sample, "depth", side), lambda: depth_display(sample.depth, side))

    def depth_fill(self, sample: Sample) -> float:
        assert sample.depth is not None
        return self.get_or_make(self._key(sample, "fill"), lambda: fill_depth(sample.depth))

    def get(self, sample: Sample, kind: str, make: Callable[[], Any], *extra: Any) -> Any:
        """Any other per-sample value (the cloud, ...), made once by ``make``."""
        return self.get_or_make(self._key(sample, kind, *extra), make)

    def replace(self, sample: Sample, kind: str, value: Any, *extra: Any) -> None:
        """Replace an entry (one made from data that has since changed)."""
        self.put(self._key(sample, kind, *extra), value)


@dataclass(frozen=True, slots=True)
class PanelData:
    """What a tab's panels show for one sample at one texture side (all cached)."""

    rgb: npt.NDArray[np.uint8]
    rgb_jpeg: bytes
    depth: npt.NDArray[np.uint8] | None  # with the GT burnt in when shown
    depth_jpeg: bytes | None
    cloud: Any = None  # space3d.Cloud
    placement: Any = None  # space3d.CloudPlacement
    fill: float | None = None


def panel_data(cache: DisplayCache, sample: Sample, side: int, *, burn: npt.ArrayLike | None = None,
               cloud_plane: ImagePlane | None = None, K: Intrinsics | None = None) -> PanelData:
    """Everything the sample's panels need at ``side``, from ``cache`` (made on a miss);
    ``burn``: the GT rows drawn into the depth panel's image (None: none).

    Called by the tab that shows the sample and, ahead of it, by the draw thread when a
    prefetched sample's predictions arrive, so a warm step finds every texture ready."""
    from cmacf_viz.app import render, space3d  # render imports this module's users, not this module

    rgb = cache.rgb(sample, side)
    rgb_jpeg = cache.get(sample, "rgb-jpeg", lambda: render.encode_jpeg(rgb), side)
    depth = depth_jpeg = None
    if sample.depth is not None:
        plain = cache.depth_rgb(sample, side)
        rows = None if burn is None else np.ascontiguousarray(burn, dtype=np.float64).reshape(-1, 5)
        gt_key = None if rows is None else hash(rows.tobytes())

        def shown() -> tuple[npt.NDArray[np.uint8], bytes]:
            img = plain if rows is None else render.burn_rects(plain, rows, GT_COLOR, sample.shape[1])
            return img, render.encode_jpeg(img)

        depth, depth_jpeg = cache.get(sample, "depth-shown", shown, side, gt_key)
    cloud = placement = fill = None
    if sample.depth is not None and cloud_plane is not None and K is not None:
        kk = (K.fx, K.fy, K.cx, K.cy, K.width, K.height)
        cloud = cache.get(sample, "cloud", lambda: space3d.make_cloud(sample.depth, K), kk)
        placement = cache.get(sample, "placement", lambda: space3d.fit_cloud(cloud_plane, K, cloud), kk, cloud_plane)
        fill = cache.depth_fill(sample)
    return PanelData(rgb, rgb_jpeg, depth, depth_jpeg, cloud, placement, fill)


def heatmap_texture(cache: DisplayCache, sample: Sample, model: str, prediction: Any, kind: str,
                    opacity: float, ranges: dict[str, Any]) -> tuple[npt.NDArray[np.uint8], bytes]:
    """One model's heatmap of ``sample`` as RGBA and PNG bytes, made once per prediction and
    look (kind, opacity, the shared colour ranges): stepping back to a sample or switching a
    panel on again costs no colourising or encoding."""
    from cmacf_viz.app import render  # render imports this module's users, not this module

    look = (kind, round(float(opacity), 4), tuple(sorted((k, _hashable(v)) for k, v in ranges.items())))

    def make() -> tuple[Any, npt.NDArray[np.uint8], bytes]:
        rgba = colormaps.heatmap_rgba(prediction.maps, kind, opacity=opacity, **ranges)
        return prediction, rgba, render.encode_png(rgba)

    made, rgba, png = cache.get(sample, "heat", make, model, look)
    if made is not prediction:  # a new prediction for the same sample (another checkpoint, a rerun)
        made, rgba, png = make()
        cache.replace(sample, "heat", (made, rgba, png), model, look)
    return rgba, png


def _hashable(v: Any) -> Any:
    if isinstance(v, list | tuple):
        return tuple(_hashable(x) for x in v)
    if isinstance(v, float):
        return round(v, 6)
    return v
