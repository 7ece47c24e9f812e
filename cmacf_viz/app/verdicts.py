"""What the viewer draws for verdicts, as plain data (no viser): pass/fail per drawn prediction,
the GT rectangles they matched and their labels, dashed outlines, and the texts a click shows.

Pass and fail differ in two ways, so neither colour vision nor a busy heatmap hides the verdict:
colour (blue vs. orange, the Okabe-Ito pair that stays apart under every common colour-
vision deficiency) and mark (a solid outline and ✓ for a pass, a dashed outline and ✗ for a
fail). The verdicts themselves come from :mod:`cmacf_viz.core.matches`; the reason words from
:data:`cmacf_viz.core.metric.REASON_TEXT`, shared with the metrics table, ``eval`` and the triage.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from cmacf_viz.core.grasp import grasps_to_corners
from cmacf_viz.core.matches import GraspMatches, Match, pair_text
from cmacf_viz.core.metric import DEFAULT_THRESHOLDS, REASON_HELP, reason_text

# Sent darker than they look: the browser's tone mapping lightens and desaturates line colours
# (legend.SHOWN lists the measured shades), so a light input comes out nearly white.
PASS_COLOR = (0, 90, 200)  # shows as sky blue
FAIL_COLOR = (200, 50, 0)  # shows as orange
MATCHED_GT_COLOR = (0, 160, 0)  # shows as a saturated green beside GT's pale one; thicker, labelled
PASS_MARK, FAIL_MARK = "✓", "✗"
THRESHOLD_OPTIONS: tuple[str, ...] = tuple(f"{t:.2f}" for t in DEFAULT_THRESHOLDS)


def mark(passed: bool) -> str:
    return PASS_MARK if passed else FAIL_MARK


def verdict_word(passed: bool) -> str:
    return f"{mark(passed)} pass" if passed else f"{mark(passed)} fail"


@dataclass(frozen=True)
class PanelVerdicts:
    """One model panel's verdicts at one threshold for its ``k`` drawn predictions."""

    threshold: float
    passed: npt.NDArray[np.bool_]  # (k,)
    valid: npt.NDArray[np.bool_]  # (k,)
    marks: tuple[str, ...]  # ✓ / ✗ per drawn rank ("" for an invalid row)
    matched_rows: tuple[int, ...]  # GT rows matched by the drawn predictions, sorted
    match_labels: tuple[tuple[int, str], ...]  # (GT row, "IoU 0.31 · Δθ 12°"), one per matched row

    def split(self, grasps: npt.ArrayLike) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
        """The drawn grasps ``(k, 5)`` as (passing, failing) rows."""
        g = np.asarray(grasps, dtype=np.float64).reshape(-1, 5)[: len(self.passed)]
        ok = self.valid & self.passed
        return g[ok], g[self.valid & ~self.passed]


def panel_verdicts(matches: GraspMatches, k: int, threshold: float) -> PanelVerdicts:
    """Verdicts for the first ``k`` predictions; a GT row matched by several of them gets one
    label listing each (``#1 IoU 0.41 · Δθ 3° | #2 …``), a single one the bare pair text."""
    k = min(k, matches.n_pred)
    per = [matches.pred(i, threshold) for i in range(k)]
    valid = matches.pred_valid[:k].copy()
    passed = np.array([m.passed for m in per], dtype=bool)
    marks = tuple(mark(m.passed) if valid[i] else "" for i, m in enumerate(per))
    by_row: dict[int, list[Match]] = {}
    for m in per:
        if m.other >= 0:
            by_row.setdefault(m.other, []).append(m)
    labels = []
    for row in sorted(by_row):
        ms = by_row[row]
        if len(ms) == 1 and k == 1:
            labels.append((row, ms[0].pair_text))
        else:
            labels.append((row, " | ".join(f"#{m.index + 1} {m.pair_text}" for m in ms)))
    return PanelVerdicts(float(threshold), passed, valid, marks, tuple(sorted(by_row)), tuple(labels))


def label_anchor(grasp: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """Where a matched GT's label goes: below the rectangle (its lowest corner in the image),
    away from the score label that sits at a prediction's first corner."""
    c = grasps_to_corners(np.asarray(grasp, dtype=np.float64).reshape(1, 5))[0]
    low = c[int(np.argmax(c[:, 1]))]
    return np.array([float(c[:, 0].mean()), float(low[1]) + 2.0])


def dashed(segments: npt.ArrayLike, dashes: int = 4, duty: float = 0.55) -> npt.NDArray[np.float32]:
    """Each segment ``(S, 2, 3)`` cut into ``dashes`` pieces, ``duty`` of each period drawn:
    the fail outline (a dash pattern survives grey-scale printing and colour blindness)."""
    s = np.asarray(segments, dtype=np.float64).reshape(-1, 2, 3)
    if len(s) == 0:
        return np.zeros((0, 2, 3), dtype=np.float32)
    a, d = s[:, 0], s[:, 1] - s[:, 0]
    starts = np.arange(dashes) / dashes
    t0 = starts[None, :, None]
    t1 = (starts + duty / dashes)[None, :, None]
    p0 = a[:, None] + t0 * d[:, None]
    p1 = a[:, None] + t1 * d[:, None]
    return np.stack([p0, p1], axis=2).reshape(-1, 2, 3).astype(np.float32)


def prediction_markdown(match: Match, gt_count: int) -> str:
    """What a click on prediction ``match.index`` shows under its pose (which names the model)."""
    head = (f"**{verdict_word(match.passed)}** at IoU > {match.threshold:.2f} · "
            f"reason: **{reason_text(match.reason)}**")
    lines = [head, f"_{REASON_HELP.get(match.reason, '')}_"]
    if match.other >= 0:
        lines.append(f"matched GT #{match.other + 1} of {gt_count} · {match.pair_text}")
    elif match.reason not in ("no_gt", "no_prediction"):
        lines.append("no GT rectangle overlaps it")
    return "\n\n".join(lines)


def gt_markdown(row: int, per_model: Mapping[str, Match | None], threshold: float) -> str:
    """What a click on GT rectangle ``row`` shows: each model's matching prediction among those
    drawn, its IoU, Δθ and verdict (None: that model has no result yet)."""
    lines = [f"**GT #{row + 1}** at IoU > {threshold:.2f}", "",
             "| model | match | IoU · Δθ | verdict |", "|---|---|---|---|"]
    for label, m in per_model.items():
        if m is None:
            lines.append(f"| {label} | … | … | computing |")
            continue
        who = f"#{m.other + 1}" if m.other >= 0 else "–"
        pair = m.pair_text if m.other >= 0 else "no overlap"
        lines.append(f"| {label} | {who} | {pair} | {mark(m.passed)} {reason_text(m.reason)} |")
    return "\n".join(lines)


__all__ = ["FAIL_COLOR", "FAIL_MARK", "MATCHED_GT_COLOR", "PASS_COLOR", "PASS_MARK", "THRESHOLD_OPTIONS",
           "PanelVerdicts", "dashed", "gt_markdown", "label_anchor", "mark", "pair_text", "panel_verdicts",
           "prediction_markdown", "verdict_word"]
