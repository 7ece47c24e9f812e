"""Sample -> network input, and network pixels -> original image pixels.

One place decides which square of the image the network sees (the *window*, a
:class:`~cmacf_viz.core.prediction.MapWindow`) and how the pixels are normalised, so the
Predictor, training and evaluation agree exactly on both directions of the mapping.

Window policies:

* ``resize``: the whole image is resampled to ``size`` x ``size`` (Jacquard, synthetic scenes;
  anisotropic for non-square images, grasps are mapped through their corners then).
* ``center-crop``: a square of ``crop`` px (default: ``crop_fraction`` of the image's shorter
  side, else all of it) around the image centre, then resampled (inference on raw Cornell
  frames, where no labels exist). ``crop_fraction`` carries a network's field of view across
  image sizes: a Cornell-trained net saw a 300-px square of a 480-px-high frame (0.625), so on a
  1024-px Jacquard frame it sees a centred 640-px square, objects at the scale it learned.
* ``label-crop``: a square of ``crop`` px (default ``size``) around the mean of the GT corners,
  kept inside the image (Cornell training, as in GR-ConvNet; needs labels).

Normalisation (GR-ConvNet): depth ``clip(d - nanmean(d), -1, 1)`` over the window; missing
depth (NaN) becomes 0 after centring (i.e. the window's mean depth) or, with
``depth_fill="inpaint"``, is inpainted (OpenCV Telea, radius 1) at network resolution.
RGB ``x / 255 - mean`` with the scalar mean over the window. Channel order: depth first, then
R, G, B. Windows are whole pixels; parts outside the image are padded (depth NaN, RGB 0).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields
from typing import Any

import cv2
import numpy as np
import numpy.typing as npt

from cmacf_viz.core.grasp import as_grasp_array, corners_to_grasps, grasps_to_corners, valid_mask
from cmacf_viz.core.prediction import MapWindow
from cmacf_viz.data.sample import Sample

POLICIES = ("resize", "center-crop", "label-crop")
MODALITY_CHANNELS = {"rgbd": 4, "depth": 1, "rgb": 3}
DEPTH_FILLS = ("zero", "inpaint")


@dataclass(frozen=True, slots=True)
class PreprocessConfig:
    """How a sample becomes a network input; stored in a checkpoint's card."""

    size: int = 224
    policy: str = "resize"
    crop: int | None = None
    crop_fraction: float | None = None
    modality: str = "rgbd"
    depth_fill: str = "zero"

    def __post_init__(self) -> None:
        if self.policy not in POLICIES:
            raise ValueError(f"unknown crop policy {self.policy!r}; choose one of {POLICIES}")
        if self.modality not in MODALITY_CHANNELS:
            raise ValueError(f"unknown modality {self.modality!r}; choose one of {tuple(MODALITY_CHANNELS)}")
        if self.depth_fill not in DEPTH_FILLS:
            raise ValueError(f"unknown depth fill {self.depth_fill!r}; choose one of {DEPTH_FILLS}")
        if self.size < 8:
            raise ValueError(f"input size must be at least 8 px, got {self.size}")
        if self.crop is not None and self.crop < 1:
            raise ValueError(f"crop side must be positive, got {self.crop}")
        if self.crop_fraction is not None and not 0.0 < self.crop_fraction <= 1.0:
            raise ValueError(f"crop fraction must be in (0, 1], got {self.crop_fraction}")

    @property
    def channels(self) -> int:
        return MODALITY_CHANNELS[self.modality]

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any] | None) -> PreprocessConfig:
        """Tolerant of extra keys (cards carry more than this)."""
        known = {f.name for f in fields(cls)}
        return cls(**{k: v for k, v in (d or {}).items() if k in known})

    def replace(self, **changes: Any) -> PreprocessConfig:
        return PreprocessConfig.from_dict({**self.to_dict(), **changes})


NORMALISATION = {
    "depth": "clip(d - nanmean(d over window), -1, 1); NaN -> 0 after centring (or inpaint)",
    "rgb": "x / 255 - mean(window)",
    "channel_order": "depth, R, G, B",
}


# -- windows ----------------------------------------------------------------------------------
def window_for(shape: tuple[int, int], cfg: PreprocessConfig,
               grasps: npt.ArrayLike | None = None) -> MapWindow:
    """The window the policy picks for an image of ``shape`` (rows, cols)."""
    h, w = int(shape[0]), int(shape[1])
    if cfg.policy == "resize":
        return MapWindow(0.0, 0.0, float(h), float(w), cfg.size)
    if cfg.policy == "center-crop":
        side = cfg.crop or (max(1, round(cfg.crop_fraction * min(h, w))) if cfg.crop_fraction else min(h, w))
        return MapWindow(float((h - side) // 2), float((w - side) // 2), float(side), float(side), cfg.size)
    side = cfg.crop or cfg.size
    g = as_grasp_array(grasps if grasps is not None else np.zeros((0, 5)))
    g = g[valid_mask(g)]
    if len(g):
        cx, cy = grasps_to_corners(g).reshape(-1, 2).mean(axis=0)
    else:  # no labels: fall back to the image centre (documented; evaluation needs labels anyway)
        cx, cy = (w - 1) / 2, (h - 1) / 2
    top = _clamp(round(cy - side / 2), h - side)
    left = _clamp(round(cx - side / 2), w - side)
    return MapWindow(float(top), float(left), float(side), float(side), cfg.size)


def _clamp(v: int, hi: int) -> int:
    """Keep a crop inside the image when it fits; centre it when it does not."""
    return int(min(max(v, 0), hi)) if hi >= 0 else hi // 2


# -- resampling -------------------------------------------------------------------------------
def crop_padded(img: npt.NDArray[Any], top: int, left: int, height: int, width: int,
                fill: float) -> npt.NDArray[Any]:
    """``img[top:top+height, left:left+width]`` with out-of-image parts set to ``fill``."""
    h, w = img.shape[:2]
    if top >= 0 and left >= 0 and top + height <= h and left + width <= w:
        return img[top:top + height, left:left + width]
    out = np.full((height, width, *img.shape[2:]), fill, dtype=img.dtype)
    r0, c0 = max(top, 0), max(left, 0)
    r1, c1 = min(top + height, h), min(left + width, w)
    if r1 > r0 and c1 > c0:
        out[r0 - top:r1 - top, c0 - left:c1 - left] = img[r0:r1, c0:c1]
    return out


def _resample(img: npt.NDArray[Any], size: int) -> npt.NDArray[Any]:
    """Anti-aliased resampling to ``size`` x ``size`` with OpenCV's pixel-centre convention.

    A large reduction first averages whole ``k`` x ``k`` blocks (OpenCV's fast integer-ratio
    INTER_AREA path, 3-4x quicker than a fractional ratio), then interpolates linearly; both
    steps keep pixel centres where :class:`MapWindow` puts them.
    """
    img = np.ascontiguousarray(img)
    h, w = img.shape[:2]
    if (h, w) == (size, size):
        return img
    if h <= size or w <= size:
        return cv2.resize(img, (size, size), interpolation=cv2.INTER_LINEAR)
    k = min(h // size, w // size)
    if k >= 2 and h % k == 0 and w % k == 0:
        img = cv2.resize(img, (w // k, h // k), interpolation=cv2.INTER_AREA)
        if img.shape[:2] == (size, size):
            return img
        return cv2.resize(img, (size, size), interpolation=cv2.INTER_LINEAR)
    return cv2.resize(img, (size, size), interpolation=cv2.INTER_AREA)


def _int_box(window: MapWindow) -> tuple[int, int, int, int]:
    return (int(round(window.top)), int(round(window.left)),
            max(int(round(window.height)), 1), max(int(round(window.width)), 1))


def normalise_depth(depth: npt.NDArray[np.float32], window: MapWindow,
                    fill: str = "zero") -> npt.NDArray[np.float32]:
    """Window of a metric depth image (NaN = missing) -> ``size`` x ``size`` centred depth."""
    top, left, hh, ww = _int_box(window)
    d = crop_padded(np.asarray(depth, dtype=np.float32), top, left, hh, ww, np.nan)
    bad = ~np.isfinite(d)
    n_bad = int(bad.sum())
    if n_bad == d.size:
        return np.zeros((window.map_size, window.map_size), dtype=np.float32)
    mean = float(d[~bad].mean()) if n_bad else float(d.mean())
    if n_bad:
        d = np.where(bad, np.float32(mean), d)
    out = _resample(d, window.map_size) - np.float32(mean)
    if n_bad and fill == "inpaint":
        mask = (_resample(bad.astype(np.uint8) * 255, window.map_size) > 0).astype(np.uint8)
        out = cv2.inpaint(out.astype(np.float32), mask, 1, cv2.INPAINT_TELEA)
    return np.clip(out, -1.0, 1.0).astype(np.float32, copy=False)


def normalise_rgb(rgb: npt.NDArray[np.uint8], window: MapWindow) -> npt.NDArray[np.float32]:
    """Window of an RGB image -> ``3 x size x size`` float, ``x/255`` minus its mean."""
    top, left, hh, ww = _int_box(window)
    c = crop_padded(np.asarray(rgb), top, left, hh, ww, 0)
    r = _resample(c, window.map_size).astype(np.float32) * np.float32(1 / 255)
    r -= r.mean()
    return np.ascontiguousarray(r.transpose(2, 0, 1))


def network_input(sample: Sample, cfg: PreprocessConfig,
                  window: MapWindow | None = None) -> tuple[npt.NDArray[np.float32], MapWindow]:
    """The ``C x S x S`` float32 input for ``sample`` and the window it covers."""
    if window is None:
        window = window_for(sample.shape, cfg, sample.grasps)
    parts: list[npt.NDArray[np.float32]] = []
    if cfg.modality in ("rgbd", "depth"):
        if sample.depth is None:
            raise ValueError(f"sample {sample.id}: the model needs depth ({cfg.modality}) but the sample has none")
        parts.append(normalise_depth(sample.depth, window, cfg.depth_fill)[None])
    if cfg.modality in ("rgbd", "rgb"):
        if sample.rgb is None:
            raise ValueError(f"sample {sample.id}: the model needs RGB ({cfg.modality}) but the sample has none")
        parts.append(normalise_rgb(sample.rgb, window))
    x = parts[0] if len(parts) == 1 else np.concatenate(parts, axis=0)
    return np.ascontiguousarray(x, dtype=np.float32), window


# -- grasps between image and map pixels ------------------------------------------------------
def grasps_to_map(grasps: npt.ArrayLike, window: MapWindow) -> npt.NDArray[np.float64]:
    """Original-image grasps -> network-map pixels (through the corners: exact for any window)."""
    g = as_grasp_array(grasps)
    if not len(g):
        return g.copy()
    corners = window.to_map(grasps_to_corners(g).reshape(-1, 2)).reshape(-1, 4, 2)
    return corners_to_grasps(corners)


def grasps_to_image(grasps: npt.ArrayLike, window: MapWindow) -> npt.NDArray[np.float64]:
    """Network-map grasps -> original-image pixels (inverse of :func:`grasps_to_map`)."""
    g = as_grasp_array(grasps)
    if not len(g):
        return g.copy()
    corners = window.to_image(grasps_to_corners(g).reshape(-1, 2)).reshape(-1, 4, 2)
    return corners_to_grasps(corners)


def map_px_scale(window: MapWindow) -> float:
    """Original pixels per map pixel (geometric mean of the two axes), for width maps."""
    return float(np.sqrt((window.width / window.map_size) * (window.height / window.map_size)))
