"""How the GT panel draws dense ground truth: display modes over jaw groups.

A real Jacquard scene carries 100-190 GT lines, which are 30-45 grasps each tried with up to
five jaw sizes (:mod:`cmacf_viz.core.jawgroups`). Drawn line by line that is a green mesh
nobody can read, so the GT panel has modes (:data:`GT_MODES`):

* ``all``: every line of the file as its own rectangle (what the file literally says);
* ``thin outlines``: one 1-px outline per jaw group (its smallest jaw), with its jaw count;
* ``jaw axes``: per group only the jaw axis and the two plates (smallest jaw): the lightest;
* ``matched``: only the lines the shown models' best predictions were matched with
  (``ImageVerdict.best_gt``), as rectangles, with the count of their group;
* ``auto`` (the default): ``all`` up to :data:`AUTO_MAX_LINES` valid lines, ``jaw axes``
  beyond. A Cornell frame (5-15 rectangles) keeps the rectangles people know; a 190-line
  Jacquard scene becomes 45 short strokes that do not cover each other (checked on the densest
  real sample, docs/labels.md).

:func:`gt_layers` is pure (what to draw); :func:`draw_gt` sends it to a viser scene as one
line-segment node, the jaw counts written in seven-segment strokes inside it (so they zoom with
the image and cost no DOM element per group).
"""

from __future__ import annotations

import hashlib
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from cmacf_viz.app.layout import ImagePlane, segment_colors
from cmacf_viz.app.lru import LruCache
from cmacf_viz.core.grasp import grasps_to_corners, valid_mask
from cmacf_viz.core.jawgroups import JawGroups, group_outlines, jaw_groups

GT_MODES = ("auto", "all", "thin outlines", "jaw axes", "matched")
DEFAULT_GT_MODE = "auto"
AUTO_MAX_LINES = 24  # the model panels switch to matched-only GT at the same count
THICKNESS = {"all": 2.0, "thin outlines": 1.0, "jaw axes": 2.0, "matched": 2.0}
Z_RECTS = -0.002


@dataclass(frozen=True, slots=True)
class GtLayers:
    """What the GT panel shows in one mode, in image pixels: the grasps' segments
    ``(S, 2, 2)``, the jaw counts' digit strokes ``(C, 2, 2)`` and the screen thickness."""

    mode: str  # the resolved mode (never "auto")
    segments: npt.NDArray[np.float64]
    count_segments: npt.NDArray[np.float64]
    thickness: float
    counts: tuple[int, ...]  # the count drawn for each group that has one (2+ jaws)
    groups: JawGroups

    def all_segments(self) -> npt.NDArray[np.float64]:
        return np.concatenate([self.segments, self.count_segments]) if len(self.count_segments) else self.segments


# Seven-segment strokes in a unit cell (x right, y down; width 0.55 of the height): digits
# drawn as lines go into the same line node as the grasps (no label per group: 45 viser labels
# are 45 DOM boxes that cover the scene, and they do not scale with the zoom as the image does).
_W = 0.55
_STROKES = {"a": ((0, 0), (_W, 0)), "b": ((_W, 0), (_W, 0.5)), "c": ((_W, 0.5), (_W, 1)), "d": ((0, 1), (_W, 1)),
            "e": ((0, 0.5), (0, 1)), "f": ((0, 0), (0, 0.5)), "g": ((0, 0.5), (_W, 0.5))}
_DIGITS = {"0": "abcdef", "1": "bc", "2": "abged", "3": "abgcd", "4": "fgbc", "5": "afgcd", "6": "afgedc",
           "7": "abc", "8": "abcdefg", "9": "abcdfg"}


def digit_segments(numbers: npt.ArrayLike, centres: npt.ArrayLike, height: float) -> npt.NDArray[np.float64]:
    """Seven-segment strokes ``(S, 2, 2)`` writing each number upright, centred on its pixel."""
    out = []
    for n, (cx, cy) in zip(np.asarray(numbers).reshape(-1), np.asarray(centres, dtype=np.float64).reshape(-1, 2),
                           strict=True):
        text = str(int(n))
        width = height * (_W * len(text) + 0.3 * (len(text) - 1))
        x0, y0 = cx - width / 2, cy - height / 2
        for k, ch in enumerate(text):
            ox = x0 + k * height * (_W + 0.3)
            out += [[(ox + a[0] * height, y0 + a[1] * height), (ox + b[0] * height, y0 + b[1] * height)]
                    for a, b in (_STROKES[c] for c in _DIGITS[ch])]
    return np.asarray(out, dtype=np.float64).reshape(-1, 2, 2)


def count_height(grasps: npt.ArrayLike) -> float:
    """Digit height in image pixels: about 1.1 % of the image's extent (11 px at 1024 px)."""
    g = np.asarray(grasps, dtype=np.float64).reshape(-1, 5)
    ok = valid_mask(g) if len(g) else np.zeros(0, dtype=bool)
    extent = float(np.max(np.abs(g[ok, :2]))) if ok.any() else 640.0
    return float(np.clip(0.011 * max(extent, 640.0), 7.0, 16.0))


#: Digit height as a share of the image's longer side. A panel fits its image, so this is a
#: screen size: ~11 px on a 450-px panel, whatever the image's resolution (1.1 % gave 5 px on a
#: 1024² Jacquard frame, too small to read).
COUNT_SHARE = 0.024


def count_height_for_image(width: int, height: int) -> float:
    """Digit height in image pixels for a ``width`` x ``height`` image (see COUNT_SHARE)."""
    return float(np.clip(COUNT_SHARE * max(width, height), 6.0, 48.0))


#: Per-GT-array results: the GT panel, the model panels, the depth burn-in and the editor each
#: ask for them on a step.
_MEMO = LruCache(64)


def _memo(g: npt.NDArray[np.float64], kind: str, make: Callable[[], Any]) -> Any:
    key = (hashlib.blake2b(g.tobytes(), digest_size=16).digest(), g.shape, kind)
    return _MEMO.get_or_make(key, make)


def groups_of(g: npt.NDArray[np.float64]) -> JawGroups:
    """:func:`jaw_groups` of a GT array, remembered for the last few arrays drawn."""
    return _memo(g, "groups", lambda: jaw_groups(g))


def outlines_of(g: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
    """One outline (smallest jaw) per jaw group of ``g``, remembered like :func:`groups_of`."""
    def make() -> npt.NDArray[np.float64]:
        out = group_outlines(g, groups_of(g), jaw="min")
        out.flags.writeable = False  # shared by every caller: nobody may change it in place
        return out
    return _memo(g, "outlines", make)


def resolve_mode(mode: str, grasps: npt.ArrayLike) -> str:
    if mode not in GT_MODES:
        raise ValueError(f"unknown GT display mode {mode!r}; expected one of {GT_MODES}")
    if mode != "auto":
        return mode
    g = np.asarray(grasps, dtype=np.float64).reshape(-1, 5)
    n = int(valid_mask(g).sum()) if len(g) else 0
    return "all" if n <= AUTO_MAX_LINES else "jaw axes"


def rect_pixel_segments(grasps: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """The 4 edges of each valid rectangle as pixel segments ``(4 M, 2, 2)`` (the order of
    :func:`cmacf_viz.app.layout.rect_segments`: plate edges first)."""
    g = np.asarray(grasps, dtype=np.float64).reshape(-1, 5)
    g = g[valid_mask(g)] if len(g) else g
    if len(g) == 0:
        return np.zeros((0, 2, 2))
    c = grasps_to_corners(g)
    order = [(0, 1), (2, 3), (1, 2), (3, 0)]
    return np.stack([np.stack([c[:, a], c[:, b]], axis=1) for a, b in order], axis=1).reshape(-1, 2, 2)


def axis_segments(grasps: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """Per valid grasp: the jaw axis (end to end) and the two plates across it, ``(3 M, 2, 2)``."""
    g = np.asarray(grasps, dtype=np.float64).reshape(-1, 5)
    g = g[valid_mask(g)] if len(g) else g
    if len(g) == 0:
        return np.zeros((0, 2, 2))
    c = g[:, 0:2]
    ax = np.stack([np.cos(g[:, 2]), -np.sin(g[:, 2])], axis=1) * (g[:, 3] / 2)[:, None]
    nm = np.stack([np.sin(g[:, 2]), np.cos(g[:, 2])], axis=1) * (g[:, 4] / 2)[:, None]
    e0, e1 = c - ax, c + ax
    segs = np.stack([np.stack([e0, e1], 1), np.stack([e0 - nm, e0 + nm], 1), np.stack([e1 - nm, e1 + nm], 1)], 1)
    return segs.reshape(-1, 2, 2)


def gt_layers(grasps: npt.ArrayLike, mode: str = DEFAULT_GT_MODE, matched: npt.ArrayLike = (),
              groups: JawGroups | None = None, digit_height: float | None = None) -> GtLayers:
    """What to draw for ``grasps`` (``(N, 5)``, the sample's GT rows) in ``mode``.

    ``matched``: GT row indices the shown models were matched with (``matched`` mode). Each
    drawn group of 2+ jaws gets its count just beyond its second jaw end."""
    g = np.asarray(grasps, dtype=np.float64).reshape(-1, 5)
    own = groups is None
    groups = groups_of(g) if groups is None else groups
    resolved = resolve_mode(mode, g)
    h = count_height(g) if digit_height is None else float(digit_height)
    none = np.zeros((0, 2, 2))
    if resolved == "all":
        return GtLayers(resolved, rect_pixel_segments(g), none, THICKNESS[resolved], (), groups)
    if resolved == "matched":
        rows = sorted({int(i) for i in np.asarray(matched, dtype=np.int64).reshape(-1) if 0 <= int(i) < len(g)})
        shown = g[rows] if rows else g[:0]
        sizes = np.array([len(groups.of(r)) for r in rows], dtype=np.int64)
        segs = rect_pixel_segments(shown)
    else:
        shown = outlines_of(g) if own else group_outlines(g, groups, jaw="min")
        sizes = groups.sizes
        segs = rect_pixel_segments(shown) if resolved == "thin outlines" else axis_segments(shown)
    ok = valid_mask(shown) if len(shown) else np.zeros(0, dtype=bool)
    multi = ok & (sizes > 1)
    o = shown[multi]
    # Beyond the end1 jaw end, along the axis, clear of the plate.
    ax = np.stack([np.cos(o[:, 2]), -np.sin(o[:, 2])], axis=1) * (o[:, 3] / 2 + 0.9 * h)[:, None]
    counts = tuple(int(n) for n in sizes[multi])
    return GtLayers(resolved, segs, digit_segments(counts, o[:, :2] + ax, h), THICKNESS[resolved], counts, groups)


def draw_gt(scene, name: str, grasps: npt.ArrayLike, plane: ImagePlane, color: tuple[int, int, int], *,
            mode: str = DEFAULT_GT_MODE, matched: npt.ArrayLike = (), visible: bool = True) -> GtLayers:
    """Draw the GT of one panel as ONE line-segment node ``name`` (grasps and jaw counts);
    removed when there is nothing to draw. Returns what was drawn."""
    layers = gt_layers(grasps, mode, matched,
                       digit_height=count_height_for_image(plane.image_width, plane.image_height))
    segs = layers.all_segments()
    if len(segs) == 0:
        scene.remove_by_name(name)
        return layers
    world = plane.pixel_to_world(segs, plane.centre[2] + Z_RECTS).astype(np.float32)
    scene.add_line_segments(name, world, segment_colors(len(world), color), thickness=layers.thickness,
                            thickness_units="screen", visible=visible)
    return layers


def burn_rows(grasps: npt.ArrayLike, mode: str = DEFAULT_GT_MODE) -> npt.NDArray[np.float64]:
    """Rectangles to burn into a read-only panel (depth): every line in ``all`` mode, else one
    outline per group (smallest jaw)."""
    g = np.asarray(grasps, dtype=np.float64).reshape(-1, 5)
    if resolve_mode(mode, g) == "all":
        return g
    return outlines_of(g)


__all__ = ["AUTO_MAX_LINES", "DEFAULT_GT_MODE", "GT_MODES", "GtLayers", "axis_segments", "burn_rows", "count_height_for_image", "digit_segments",
           "draw_gt", "gt_layers", "rect_pixel_segments", "resolve_mode"]
