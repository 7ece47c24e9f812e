"""How the GT panel draws dense ground truth: display modes over jaw groups.

A real Jacquard scene carries 100-190 GT lines, which are 30-45 grasps each tried with up to
five jaw sizes (:mod:`cmacf_viz.core.jawgroups`). Drawn line by line that is a green mesh
nobody can read, so the GT panel has modes (:data:`GT_MODES`):

* ``all``: every line of the file as its own rectangle (what the file literally says);
* ``thin outlines``: one 1-px outline per jaw group (its smallest jaw), with the jaw count;
* ``jaw axes``: per group only the jaw axis and the two plates (smallest jaw): the lightest;
* ``matched``: only the lines the shown models' best predictions were matched with
  (``ImageVerdict.best_gt``), as rectangles, with the count of their group;
* ``auto`` (the default): ``all`` up to :data:`AUTO_MAX_LINES` valid lines, ``jaw axes``
  beyond. A Cornell frame (5-15 rectangles) keeps the rectangles people know; a 190-line
  Jacquard scene becomes 45 short strokes that do not cover each other (checked on the densest
  real sample, docs/labels.md).

:func:`gt_layers` is pure (what to draw); :func:`draw_gt` sends it to a viser scene with stable
node names (``<prefix>/rects`` one line-segment node, ``<prefix>/jaws/<k>`` count labels,
updated in place rather than re-added: a re-added label is a remount in the browser).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from cmacf_viz.app.layout import ImagePlane, segment_colors
from cmacf_viz.core.grasp import grasps_to_corners, valid_mask
from cmacf_viz.core.jawgroups import JawGroups, group_outlines, jaw_groups

GT_MODES = ("auto", "all", "thin outlines", "jaw axes", "matched")
DEFAULT_GT_MODE = "auto"
AUTO_MAX_LINES = 24  # the model panels switch to matched-only GT at the same count
THICKNESS = {"all": 2.0, "thin outlines": 1.0, "jaw axes": 1.5, "matched": 2.0}
Z_RECTS = -0.002
Z_LABELS = -0.0025


@dataclass(frozen=True, slots=True)
class GtLayers:
    """What the GT panel shows in one mode: segments (pixels, ``(S, 2, 2)``), their screen
    thickness, and one count label per drawn group of more than one jaw."""

    mode: str  # the resolved mode (never "auto")
    segments: npt.NDArray[np.float64]
    thickness: float
    label_uv: npt.NDArray[np.float64]  # (L, 2) pixels
    label_text: tuple[str, ...]
    groups: JawGroups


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
              groups: JawGroups | None = None) -> GtLayers:
    """What to draw for ``grasps`` (``(N, 5)``, the sample's GT rows) in ``mode``.

    ``matched``: GT row indices the shown models were matched with (``matched`` mode)."""
    g = np.asarray(grasps, dtype=np.float64).reshape(-1, 5)
    groups = jaw_groups(g) if groups is None else groups
    resolved = resolve_mode(mode, g)
    empty = np.zeros((0, 2))
    if resolved == "all":
        return GtLayers(resolved, rect_pixel_segments(g), THICKNESS[resolved], empty, (), groups)
    if resolved == "matched":
        rows = sorted({int(i) for i in np.asarray(matched, dtype=np.int64).reshape(-1) if 0 <= int(i) < len(g)})
        shown = g[rows] if rows else g[:0]
        ok = valid_mask(shown) if len(shown) else np.zeros(0, dtype=bool)
        sizes = [len(groups.of(r)) for r, good in zip(rows, ok, strict=True) if good]
        uv = shown[ok, :2] if len(shown) else empty
        keep = [k for k, s in enumerate(sizes) if s > 1]
        return GtLayers(resolved, rect_pixel_segments(shown), THICKNESS[resolved], uv[keep],
                        tuple(f"×{sizes[k]}" for k in keep), groups)
    outlines = group_outlines(g, groups, jaw="min")
    ok = valid_mask(outlines) if len(outlines) else np.zeros(0, dtype=bool)
    sizes = groups.sizes
    multi = ok & (sizes > 1)
    segs = rect_pixel_segments(outlines) if resolved == "thin outlines" else axis_segments(outlines)
    # The count sits at the first jaw end (outside the plate), where it covers least.
    o = outlines[multi]
    ax = np.stack([np.cos(o[:, 2]), -np.sin(o[:, 2])], axis=1) * (o[:, 3] / 2 + 4)[:, None]
    return GtLayers(resolved, segs, THICKNESS[resolved], o[:, :2] + ax,
                    tuple(f"×{int(s)}" for s in sizes[multi]), groups)


def draw_gt(scene, prefix: str, grasps: npt.ArrayLike, plane: ImagePlane, color: tuple[int, int, int], *,
            mode: str = DEFAULT_GT_MODE, matched: npt.ArrayLike = (), visible: bool = True,
            labels: dict | None = None) -> tuple[GtLayers, dict]:
    """Draw the GT of one panel: ``<prefix>/rects`` and the count labels ``<prefix>/jaws/<k>``.

    ``labels`` (name -> handle, from the previous call) are updated in place and hidden when
    not needed. Returns what was drawn and the label handles for the next call."""
    labels = {} if labels is None else labels
    layers = gt_layers(grasps, mode, matched)
    name = f"{prefix}/rects"
    if len(layers.segments) == 0:
        scene.remove_by_name(name)
    else:
        segs = plane.pixel_to_world(layers.segments, plane.centre[2] + Z_RECTS).astype(np.float32)
        scene.add_line_segments(name, segs, segment_colors(len(segs), color), thickness=layers.thickness,
                                thickness_units="screen", visible=visible)
    used = set()
    for k, (uv, text) in enumerate(zip(layers.label_uv, layers.label_text, strict=True)):
        lname = f"{prefix}/jaws/{k}"
        p = plane.pixel_to_world(uv, plane.centre[2] + Z_LABELS)
        h = labels.get(lname)
        if h is None:
            labels[lname] = scene.add_label(lname, text, position=p, anchor="center-center",
                                            font_screen_scale=0.55, visible=visible)
        else:
            h.text, h.position, h.visible = text, p, visible
        used.add(lname)
    for lname, h in labels.items():
        if lname not in used and h.visible:
            h.visible = False
    return layers, labels


def burn_rows(grasps: npt.ArrayLike, mode: str = DEFAULT_GT_MODE) -> npt.NDArray[np.float64]:
    """Rectangles to burn into a read-only panel (depth): every line in ``all`` mode, else one
    outline per group (smallest jaw)."""
    g = np.asarray(grasps, dtype=np.float64).reshape(-1, 5)
    if resolve_mode(mode, g) == "all":
        return g
    return group_outlines(g, jaw_groups(g), jaw="min")


__all__ = ["AUTO_MAX_LINES", "DEFAULT_GT_MODE", "GT_MODES", "GtLayers", "axis_segments", "burn_rows", "draw_gt",
           "gt_layers", "rect_pixel_segments", "resolve_mode"]
