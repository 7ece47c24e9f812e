"""Scene nodes for verdicts on a model panel (viser calls over :mod:`cmacf_viz.app.verdicts`).

Per panel: ``<prefix>/pass`` (solid) and ``<prefix>/fail`` (dashed) line nodes for the drawn
predictions, ``<prefix>/matched`` for the GT rectangles they matched and ``<prefix>/match/<n>``
labels ``IoU 0.31 · Δθ 12°`` beside those; ``/highlight/match`` marks a clicked rectangle's match.
Labels are updated in place (a re-added label is a remount in the browser), as the score labels.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import numpy.typing as npt

from cmacf_viz.app.layout import HIGHLIGHT_COLOR, ImagePlane, rect_segments
from cmacf_viz.app.render import (
    RECT_THICKNESS_PX,
    Z_HIGHLIGHT,
    Z_RECTS,
    draw_rects,
    draw_segments,
    hide_unused,
    put_label,
)
from cmacf_viz.app.verdicts import (
    FAIL_COLOR,
    MATCHED_GT_COLOR,
    PASS_COLOR,
    PanelVerdicts,
    dashed,
    label_anchor,
)

VERDICT_THICKNESS_PX = 3.0
OUTLINE_PX = 6.0  # a dark rim under each verdict line keeps it readable over any heatmap colour
OUTLINE_COLOR = (15, 15, 15)
Z_OUTLINE = -0.0015  # between the heatmap and the verdict lines
MATCH_NAME = "/highlight/match"


def node_names(prefix: str, max_labels: int) -> list[str]:
    """Every node these functions may create under ``prefix`` (for the panel's bookkeeping)."""
    return [f"{prefix}/pass", f"{prefix}/fail", f"{prefix}/outline", f"{prefix}/matched",
            *(f"{prefix}/match/{i}" for i in range(max_labels))]


def draw_predictions(scene, prefix: str, grasps: npt.ArrayLike, pv: PanelVerdicts, plane: ImagePlane) -> None:
    """The drawn predictions: passes solid in the pass colour, fails dashed in the fail colour,
    both over a dark rim of the same pattern (the dashes stay dashes)."""
    good, bad = pv.split(grasps)
    z = plane.centre[2] + Z_RECTS
    solid, dash = rect_segments(good, plane, z), dashed(rect_segments(bad, plane, z))
    rim = np.concatenate([solid, dash]) if len(solid) + len(dash) else np.zeros((0, 2, 3), np.float32)
    rim = rim.copy()
    rim[..., 2] = plane.centre[2] + Z_OUTLINE
    draw_segments(scene, f"{prefix}/outline", rim, OUTLINE_COLOR, OUTLINE_PX)
    draw_segments(scene, f"{prefix}/pass", solid, PASS_COLOR, VERDICT_THICKNESS_PX)
    draw_segments(scene, f"{prefix}/fail", dash, FAIL_COLOR, VERDICT_THICKNESS_PX)


def draw_matched_gt(scene, prefix: str, gt: npt.ArrayLike, pv: PanelVerdicts | None, plane: ImagePlane,
                    handles: dict, max_labels: int, *, visible: bool = True) -> dict:
    """The GT rectangles the drawn predictions matched, and their ``IoU · Δθ`` labels; returns
    the label handles to pass next time (unused ones are hidden, not removed)."""
    g = np.asarray(gt, dtype=np.float64).reshape(-1, 5)
    rows = [] if pv is None else [r for r in pv.matched_rows if r < len(g)]
    draw_rects(scene, f"{prefix}/matched", g[rows], plane, MATCHED_GT_COLOR, visible=visible,
               thickness=RECT_THICKNESS_PX)
    used = set()
    labels = [] if pv is None else [(r, t) for r, t in pv.match_labels if r < len(g)][:max_labels]
    for n, (row, text) in enumerate(labels):
        name = f"{prefix}/match/{n}"
        pos = plane.pixel_to_world(label_anchor(g[row]), plane.centre[2] + Z_RECTS)
        put_label(scene, handles, name, text, pos, "top-center", visible)
        used.add(name)
    hide_unused(handles, used)
    return handles


def draw_match_highlight(scene, items: Sequence[tuple[ImagePlane, npt.ArrayLike]]) -> None:
    """A clicked rectangle's match(es), dashed in the highlight colour, on their own panels."""
    segs = [dashed(rect_segments(np.asarray(g, dtype=np.float64).reshape(1, 5), plane,
                                 plane.centre[2] + Z_HIGHLIGHT), dashes=6) for plane, g in items]
    segs = [s for s in segs if len(s)]
    draw_segments(scene, MATCH_NAME, np.concatenate(segs) if segs else np.zeros((0, 2, 3), np.float32),
                  HIGHLIGHT_COLOR, 4.0)
