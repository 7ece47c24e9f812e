"""Per-grasp verdicts: the rectangle metric for *each* prediction and each GT rectangle.

:func:`cmacf_viz.core.metric.evaluate_image` judges an image (does any of the first ``top_n``
predictions match?). The viewer draws every one of the top-k predictions and has to say for each
whether it passes, which GT rectangle it matched and why it failed; and for a clicked GT
rectangle, which prediction matched it. :func:`match_grasps` computes the IoU and angle error of
every (prediction, GT) pair once and derives both sides from them, with the same rules, modes
and reason codes as the image metric, so that the image passes at ``top_n`` exactly when one of
its first ``top_n`` predictions passes here (tested).

The *match* of a prediction (``pred_match``) is the GT rectangle of highest IoU among the
angle-compatible ones when any of those overlaps it, else the one of highest IoU regardless of
angle, else none: the rule :class:`~cmacf_viz.core.metric.ImageVerdict` uses for its best pair,
applied row by row. At a threshold where the reason is ``angle``, :meth:`GraspMatches.pred` shows
instead the pair that overlaps by more than the threshold at the wrong angle, so the pair shown
always explains the reason. A GT rectangle's match is the prediction chosen the same way.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from cmacf_viz.core.iou import Mode, RectSet, Rule, pair_ious
from cmacf_viz.core.metric import ANGLE_THRESHOLD, DEFAULT_THRESHOLDS, _threshold_index, reason_text


@dataclass(frozen=True)
class Match:
    """One rectangle's verdict at one threshold: ``side`` is ``"pred"`` or ``"gt"``, ``index``
    its row, ``other`` the matched row on the other side (-1: nothing overlaps it)."""

    side: str
    index: int
    other: int
    iou: float
    angle_error: float  # radians in [0, pi/2]; NaN without a match
    passed: bool
    reason: str
    threshold: float

    @property
    def angle_error_deg(self) -> float:
        return float(np.rad2deg(self.angle_error))

    @property
    def reason_text(self) -> str:
        return reason_text(self.reason)

    @property
    def pair_text(self) -> str:
        """``IoU 0.31 · Δθ 12°`` for the matched pair (``no overlap`` without one)."""
        return pair_text(self.iou, self.angle_error) if self.other >= 0 else "no overlap"


def pair_text(iou: float, angle_error: float) -> str:
    """The label of a matched pair, the same everywhere it is shown."""
    return f"IoU {iou:.2f} · Δθ {np.rad2deg(angle_error):.0f}°"


@dataclass(frozen=True)
class GraspMatches:
    """Every pair's IoU and angle error for ``K`` predictions and ``M`` GT rectangles, and each
    side's match and verdict per threshold (rows as given, invalid rows included)."""

    thresholds: tuple[float, ...]
    angle_threshold: float
    iou: npt.NDArray[np.float64]  # (K, M), 0 where a row is invalid or the pair does not overlap
    angle_error: npt.NDArray[np.float64]  # (K, M) radians, NaN where a row is invalid
    pred_valid: npt.NDArray[np.bool_]  # (K,)
    gt_valid: npt.NDArray[np.bool_]  # (M,)
    pred_match: npt.NDArray[np.int64]  # (K,) matched GT row, -1 none
    gt_match: npt.NDArray[np.int64]  # (M,) matched prediction row, -1 none
    passes: npt.NDArray[np.bool_]  # (K, T)
    reasons: npt.NDArray[np.str_]  # (K, T)
    gt_passes: npt.NDArray[np.bool_]  # (M, T) some prediction matches this GT at the threshold
    gt_reasons: npt.NDArray[np.str_]  # (M, T)

    @property
    def n_pred(self) -> int:
        return int(self.iou.shape[0])

    @property
    def n_gt(self) -> int:
        return int(self.iou.shape[1])

    def column(self, threshold: float) -> int:
        return _threshold_index(self.thresholds, threshold)

    def pred(self, i: int, threshold: float) -> Match:
        """Prediction ``i``'s verdict at ``threshold``."""
        t = self.column(threshold)
        j = int(self.pred_match[i])
        if self.reasons[i, t] == "angle":  # show the pair that overlaps enough, at the wrong angle
            j = int(np.argmax(self.iou[i]))
        return Match("pred", i, j, float(self.iou[i, j]) if j >= 0 else 0.0,
                     float(self.angle_error[i, j]) if j >= 0 else float("nan"), bool(self.passes[i, t]),
                     str(self.reasons[i, t]), self.thresholds[t])

    def gt(self, j: int, threshold: float, top_n: int | None = None) -> Match:
        """GT rectangle ``j``'s verdict at ``threshold`` against the first ``top_n`` predictions
        (all of them by default): passes when one of those predictions passes on it."""
        if top_n is not None and top_n < self.n_pred:
            return _restrict(self, top_n).gt(j, threshold)
        t = self.column(threshold)
        i = int(self.gt_match[j])
        if self.gt_reasons[j, t] == "angle":
            i = int(np.argmax(self.iou[:, j]))
        return Match("gt", j, i, float(self.iou[i, j]) if i >= 0 else 0.0,
                     float(self.angle_error[i, j]) if i >= 0 else float("nan"), bool(self.gt_passes[j, t]),
                     str(self.gt_reasons[j, t]), self.thresholds[t])

    def image_success(self, threshold: float, top_n: int = 1) -> bool:
        """The image metric's verdict: one of the first ``top_n`` predictions passes."""
        return bool(self.passes[:top_n, self.column(threshold)].any())

    def matched_gt_rows(self, top_n: int | None = None) -> list[int]:
        """The GT rows matched by the first ``top_n`` predictions, each once, sorted."""
        rows = self.pred_match[: self.n_pred if top_n is None else top_n]
        return sorted({int(r) for r in rows if r >= 0})


def _best(iou: npt.NDArray[np.float64], ok: npt.NDArray[np.bool_], axis: int) -> npt.NDArray[np.int64]:
    """Along ``axis``: the angle-compatible index of highest IoU if it overlaps, else the index
    of highest IoU of any pair if that overlaps, else -1."""
    n = iou.shape[1 - axis]
    if iou.shape[axis] == 0:
        return np.full(n, -1, dtype=np.int64)
    compat = np.where(ok, iou, 0.0)
    first = np.argmax(compat, axis=axis)
    second = np.argmax(iou, axis=axis)
    has_first = np.take_along_axis(compat, np.expand_dims(first, axis), axis).squeeze(axis) > 0
    has_second = np.take_along_axis(iou, np.expand_dims(second, axis), axis).squeeze(axis) > 0
    return np.where(has_first, first, np.where(has_second, second, -1)).astype(np.int64)


def _verdicts(iou: npt.NDArray[np.float64], ok: npt.NDArray[np.bool_], own_valid: npt.NDArray[np.bool_],
              other_valid: npt.NDArray[np.bool_], ths: tuple[float, ...],
              no_own: str, no_other: str) -> tuple[npt.NDArray[np.bool_], npt.NDArray[np.str_]]:
    """Pass and reason per row of ``iou`` (rows: one side, columns: the other side)."""
    passes = np.stack([(ok & (iou > t)).any(axis=1) for t in ths], axis=1) if len(ths) else \
        np.zeros((iou.shape[0], 0), dtype=bool)
    blocked = np.stack([(iou > t).any(axis=1) for t in ths], axis=1) if len(ths) else passes
    reasons = np.where(passes, "ok", np.where(blocked, "angle", "iou")).astype("<U13")
    if no_own == "no_gt":  # seen from a GT row: an invalid row is "no_gt" whatever else holds
        if not other_valid.any():
            reasons[:] = no_other
        reasons[~own_valid] = no_own
    else:  # seen from a prediction: an image without GT is "no_gt", as in the image metric
        reasons[~own_valid] = no_own
        if not other_valid.any():
            reasons[:] = no_other
    passes = passes & own_valid[:, None]
    return passes, reasons


def match_grasps(pred: npt.ArrayLike, gt: npt.ArrayLike, *, thresholds: Sequence[float] = DEFAULT_THRESHOLDS,
                 mode: Mode = "raster", angle_threshold: float = ANGLE_THRESHOLD,
                 shape: tuple[int, int] | None = None, rule: Rule = "closed") -> GraspMatches:
    """Per-grasp verdicts of predictions ``(K, 5)`` (best first) against GT grasps ``(M, 5)``
    (NaN rows are kept in the indexing and never match), as :func:`~cmacf_viz.core.metric.
    evaluate_image` judges them: angle error ``<= angle_threshold`` and IoU ``> threshold``.

    A prediction's reason: ``ok``; ``angle`` (some GT overlaps it by more than the threshold,
    none of those within the angle); ``iou``; ``no_gt`` (the image has no valid GT);
    ``no_prediction`` (the row itself is invalid). A GT rectangle's reason is the same seen
    from its side (``no_prediction``: no valid prediction at all; ``no_gt``: the row is invalid).
    """
    ths = tuple(float(t) for t in thresholds)
    P = RectSet.of(np.asarray(pred, dtype=np.float64).reshape(-1, 5) if np.size(pred) else np.zeros((0, 5)))
    G = RectSet.of(np.asarray(gt, dtype=np.float64).reshape(-1, 5) if np.size(gt) else np.zeros((0, 5)))
    k, m = len(P), len(G)
    ii = np.repeat(np.arange(k), m)  # every (prediction, GT) pair, row-major
    jj = np.tile(np.arange(m), k)
    live = P.valid[ii] & G.valid[jj]
    flat_iou = np.zeros(k * m)
    flat_angle = np.full(k * m, np.nan)
    if live.any():
        d = P.angle[ii[live]] - G.angle[jj[live]]  # the metric's expression, for identical edges
        flat_angle[live] = np.abs((d + np.pi / 2) % np.pi - np.pi / 2)
        flat_iou[live] = pair_ious(P, G, ii[live], jj[live], mode, shape, rule)
    iou = flat_iou.reshape(k, m)
    angle = flat_angle.reshape(k, m)
    ok = np.nan_to_num(angle, nan=np.inf) <= angle_threshold
    passes, reasons = _verdicts(iou, ok, P.valid, G.valid, ths, "no_prediction", "no_gt")
    gt_passes, gt_reasons = _verdicts(iou.T, ok.T, G.valid, P.valid, ths, "no_gt", "no_prediction")
    return GraspMatches(ths, float(angle_threshold), iou, angle, P.valid.copy(), G.valid.copy(),
                        _best(iou, ok, axis=1), _best(iou, ok, axis=0), passes, reasons, gt_passes, gt_reasons)


def _restrict(m: GraspMatches, top_n: int) -> GraspMatches:
    """The matches of the first ``top_n`` predictions only (what a panel showing top-n draws)."""
    iou, angle = m.iou[:top_n], m.angle_error[:top_n]
    ok = np.nan_to_num(angle, nan=np.inf) <= m.angle_threshold
    pv = m.pred_valid[:top_n]
    gt_passes, gt_reasons = _verdicts(iou.T, ok.T, m.gt_valid, pv, m.thresholds, "no_gt", "no_prediction")
    return GraspMatches(m.thresholds, m.angle_threshold, iou, angle, pv, m.gt_valid, m.pred_match[:top_n],
                        _best(iou, ok, axis=0), m.passes[:top_n], m.reasons[:top_n], gt_passes, gt_reasons)
