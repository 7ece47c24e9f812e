"""The rectangle metric of the grasp-detection literature, per image and over many images.

A predicted grasp is *correct* when some GT rectangle has

* angle difference ``|((a_p - a_g + pi/2) mod pi) - pi/2| <= angle_threshold`` (30 degrees;
  **non-strict**, the same expression and comparison as GR-ConvNet's ``GraspRectangle.iou``), and
* IoU ``> threshold`` (**strict**: an IoU exactly at the threshold fails).

An image is a success when any of its first ``top_n`` predictions (they are given best first) is
correct; accuracy = successes / images, images without GT counting as failures as in
GR-ConvNet (:attr:`MetricResult.evaluable` says which images had GT).

Each image also gets diagnostics: the best IoU among angle-compatible pairs (what decides) and
among all pairs, the pair achieving it, that pair's angle and opening errors, and per threshold
a *reason*:

``"ok"``            success;
``"no_gt"``         the image has no valid GT rectangle;
``"no_prediction"`` no valid prediction among the first ``top_n``;
``"angle"``         some prediction overlaps a GT by more than the threshold, but every such
                    pair fails the angle rule (right place, wrong rotation);
``"iou"``           otherwise (no angle-compatible GT overlaps enough).

Both IoU modes of :mod:`cmacf_viz.core.iou` are available; ``raster`` (the default) is what
published numbers were computed with.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np
import numpy.typing as npt

from cmacf_viz.core.iou import Mode, RectSet, Rule, pair_ious

Reason = Literal["ok", "no_gt", "no_prediction", "angle", "iou"]

#: The one vocabulary of verdicts: what the app (metrics table, panels, clicks, triage), ``eval``
#: and the recordings call each reason code. ``background`` is the triage's refinement of
#: ``iou`` (:mod:`cmacf_viz.labels.triage`); the texts of the failure reasons are also the names
#: of the triage's built-in views, so a view and the rows it lists use the same words.
REASON_TEXT: dict[str, str] = {
    "ok": "pass",
    "iou": "IoU too low",
    "angle": "angle off",
    "no_prediction": "no prediction",
    "no_gt": "no GT",
    "background": "background false positive",
}
#: One sentence per reason, for the legend and ``--help``-style explanations.
REASON_HELP: dict[str, str] = {
    "ok": "some GT rectangle has IoU above the threshold and an angle within 30°",
    "iou": "no GT rectangle within 30° in angle overlaps by more than the threshold",
    "angle": "a GT rectangle overlaps by more than the threshold, but its angle differs by more than 30°",
    "no_prediction": "the model gave no valid grasp",
    "no_gt": "the image has no valid GT rectangle",
    "background": "IoU too low, and the top prediction lies off every object",
}


def reason_text(code: str) -> str:
    """The human text of a reason code (an unknown code is shown as it is)."""
    return REASON_TEXT.get(str(code), str(code))
DEFAULT_THRESHOLDS: tuple[float, ...] = (0.25, 0.30, 0.35, 0.40)
ANGLE_THRESHOLD = np.pi / 6


@dataclass(frozen=True)
class ImageVerdict:
    """The metric's verdict on one image (see the module docstring for the fields' meaning).

    ``best_gt`` / ``best_pred`` index the rows as given (GT NaN rows included), -1 if no pair
    overlaps. The best pair is the angle-compatible pair of highest IoU if it overlaps at all,
    else the overlapping pair of highest IoU regardless of angle. ``angle_error`` (radians,
    modulo pi, in [0, pi/2]) and ``width_error`` (predicted minus GT opening, px) describe it.
    """

    thresholds: tuple[float, ...]
    success: tuple[bool, ...]
    reasons: tuple[Reason, ...]
    best_iou: float
    best_iou_any: float
    best_gt: int
    best_pred: int
    angle_error: float
    width_error: float

    @property
    def reason(self) -> Reason:
        """The reason at the first (primary) threshold."""
        return self.reasons[0]

    def success_at(self, threshold: float) -> bool:
        return self.success[_threshold_index(self.thresholds, threshold)]


@dataclass(frozen=True)
class MetricResult:
    """Verdicts for a batch of images as arrays: rows are images, columns thresholds."""

    thresholds: tuple[float, ...]
    top_n: int
    mode: Mode
    success: npt.NDArray[np.bool_]  # (I, T)
    reasons: npt.NDArray[np.str_]  # (I, T)
    best_iou: npt.NDArray[np.float64]  # (I,) among angle-compatible pairs
    best_iou_any: npt.NDArray[np.float64]  # (I,) among all pairs (NaN: not computed, see evaluate_batch)
    best_gt: npt.NDArray[np.int64]  # (I,) -1 where none
    best_pred: npt.NDArray[np.int64]
    angle_error: npt.NDArray[np.float64]  # (I,) rad, NaN where no pair
    width_error: npt.NDArray[np.float64]  # (I,) px, NaN where no pair
    n_gt: npt.NDArray[np.int64]  # (I,) valid GT rectangles
    n_pred: npt.NDArray[np.int64]  # (I,) valid predictions among the first top_n

    def __len__(self) -> int:
        return len(self.best_iou)

    @property
    def evaluable(self) -> npt.NDArray[np.bool_]:
        return self.n_gt > 0

    @property
    def accuracy(self) -> npt.NDArray[np.float64]:
        """Successes / images per threshold (images without GT count as failures)."""
        if len(self) == 0:
            return np.full(len(self.thresholds), np.nan)
        return self.success.mean(axis=0)

    def accuracy_at(self, threshold: float) -> float:
        return float(self.accuracy[_threshold_index(self.thresholds, threshold)])

    def verdict(self, i: int) -> ImageVerdict:
        return ImageVerdict(
            self.thresholds,
            tuple(bool(v) for v in self.success[i]),
            tuple(str(r) for r in self.reasons[i]),  # type: ignore[misc]
            float(self.best_iou[i]), float(self.best_iou_any[i]), int(self.best_gt[i]),
            int(self.best_pred[i]), float(self.angle_error[i]), float(self.width_error[i]),
        )

    def summary(self) -> dict[str, object]:
        """Plain-data summary (JSON-friendly): accuracy and reason counts per threshold."""
        out: dict[str, object] = {"images": len(self), "evaluable": int(self.evaluable.sum()),
                                  "top_n": self.top_n, "mode": self.mode}
        for j, t in enumerate(self.thresholds):
            names, counts = np.unique(self.reasons[:, j], return_counts=True)
            out[f"{t:.2f}"] = {"accuracy": float(self.accuracy[j]),
                               "reasons": {str(k): int(v) for k, v in zip(names, counts, strict=True)}}
        return out


def _threshold_index(thresholds: tuple[float, ...], threshold: float) -> int:
    for j, t in enumerate(thresholds):
        if np.isclose(t, threshold, rtol=0, atol=1e-12):
            return j
    raise KeyError(f"threshold {threshold} not evaluated (have {thresholds})")


def _concat(items: Sequence[npt.ArrayLike], top_n: int | None) -> tuple[RectSet, npt.NDArray[np.int64]]:
    """One RectSet for all images' rectangles (the first ``top_n`` rows of each), plus counts."""
    parts = []
    for it in items:
        a = np.asarray(it, dtype=np.float64)
        if a.size == 0:
            a = np.zeros((0, 4, 2))
        elif a.ndim == 1:
            a = a[None]
        if a.shape == (4, 2) or (a.ndim == 2 and a.shape[1] == 8):
            a = a.reshape(-1, 4, 2)  # corners
        elif a.ndim == 2:
            a = a[:, :5]  # grasps (extra columns, e.g. scores, ignored)
        if top_n is not None:
            a = a[:top_n]
        parts.append(a)
    counts = np.array([len(p) for p in parts], dtype=np.int64)
    kinds = {p.ndim for p in parts if len(p)}
    if len(kinds) > 1:  # mixed grasps and corners across images: bring all to corners
        sets = [RectSet.of(p) for p in parts]
        return _merge(sets), counts
    nonempty = [p for p in parts if len(p)]
    if not nonempty:
        return RectSet.of(np.zeros((0, 5))), counts
    return RectSet.of(np.concatenate(nonempty, axis=0)), counts


def _merge(sets: list[RectSet]) -> RectSet:
    return RectSet(*(np.concatenate([getattr(s, f) for s in sets], axis=0)
                     for f in ("quads", "valid", "angle", "opening", "area", "bmin", "bmax")))


def evaluate_batch(preds: Sequence[npt.ArrayLike], gts: Sequence[npt.ArrayLike], *,
                   thresholds: Sequence[float] = DEFAULT_THRESHOLDS, top_n: int = 1,
                   mode: Mode = "raster", angle_threshold: float = ANGLE_THRESHOLD,
                   shape: tuple[int, int] | None = None, rule: Rule = "closed",
                   diagnose: Literal["failures", "all"] = "failures") -> MetricResult:
    """The rectangle metric over many images at once (all pairs of all images vectorised).

    ``preds[i]``: image ``i``'s predictions, best first, ``(N, 5)`` grasps or ``(N, 4, 2)``
    corners; ``gts[i]`` likewise (NaN rows are kept in the indexing and never match).
    ``shape`` / ``rule`` apply to ``raster`` mode (:mod:`cmacf_viz.core.iou`).

    Like GR-ConvNet, IoU is only computed for angle-compatible pairs, plus - to explain
    failures - for all pairs of images that fail at some threshold. ``best_iou_any`` is
    therefore NaN for images that succeed at every threshold unless ``diagnose="all"``.
    """
    if len(preds) != len(gts):
        raise ValueError(f"{len(preds)} prediction sets but {len(gts)} GT sets")
    if top_n < 1:
        raise ValueError(f"top_n must be >= 1, got {top_n}")
    ths = tuple(float(t) for t in thresholds)
    n_img = len(preds)
    P, np_ = _concat(preds, top_n)
    G, ng = _concat(gts, None)
    p_off = np.concatenate([[0], np.cumsum(np_)])[:-1]
    g_off = np.concatenate([[0], np.cumsum(ng)])[:-1]
    # Every (pred, gt) pair of every image, image by image.
    per = np_ * ng
    total = int(per.sum())
    img = np.repeat(np.arange(n_img), per)
    local = np.arange(total) - np.repeat(np.concatenate([[0], np.cumsum(per)])[:-1], per)
    ngi = ng[img]
    pi = p_off[img] + local // np.maximum(ngi, 1)
    gi = g_off[img] + local % np.maximum(ngi, 1)
    live = P.valid[pi] & G.valid[gi]
    img, pi, gi = img[live], pi[live], gi[live]

    d = P.angle[pi] - G.angle[gi]  # GR-ConvNet's expression, for identical verdicts at the edge
    angle_err = np.abs((d + np.pi / 2) % np.pi - np.pi / 2)
    angle_ok = angle_err <= angle_threshold
    iou = np.zeros(len(pi))
    iou[angle_ok] = pair_ious(P, G, pi[angle_ok], gi[angle_ok], mode, shape, rule)

    n_gt = np.bincount(np.repeat(np.arange(n_img), ng), weights=G.valid.astype(float), minlength=n_img).astype(np.int64)
    n_pred = np.bincount(np.repeat(np.arange(n_img), np_), weights=P.valid.astype(float), minlength=n_img).astype(np.int64)

    best_iou = np.zeros(n_img)
    np.maximum.at(best_iou, img[angle_ok], iou[angle_ok])
    success = np.zeros((n_img, len(ths)), dtype=bool)
    for j, t in enumerate(ths):
        success[img[angle_ok & (iou > t)], j] = True

    # IoU regardless of angle: what explains a failure ("angle" vs "iou"), so by default only
    # computed in images that fail at some threshold (the metric itself never needs it).
    if diagnose == "all":
        explain = np.ones(n_img, dtype=bool)
    elif diagnose == "failures":
        explain = ~success.all(axis=1)
    else:
        raise ValueError(f"diagnose must be 'failures' or 'all', got {diagnose!r}")
    extra = ~angle_ok & explain[img]
    iou[extra] = pair_ious(P, G, pi[extra], gi[extra], mode, shape, rule)
    best_any = np.where(explain, 0.0, np.nan)
    seen = angle_ok | extra
    np.maximum.at(best_any, img[seen & explain[img]], iou[seen & explain[img]])
    blocked = np.zeros((n_img, len(ths)), dtype=bool)  # some pair beats t in IoU only
    for j, t in enumerate(ths):
        blocked[img[iou > t], j] = True

    # Best pair: angle-compatible first, then by IoU; only overlapping pairs qualify.
    overlap = iou > 0
    key_img, key_ok, key_iou = img[overlap], angle_ok[overlap], iou[overlap]
    order = np.lexsort((-key_iou, ~key_ok, key_img))
    first = np.unique(key_img[order], return_index=True)[1]
    pick = np.flatnonzero(overlap)[order[first]]
    best_gt = np.full(n_img, -1, dtype=np.int64)
    best_pred = np.full(n_img, -1, dtype=np.int64)
    angle_error = np.full(n_img, np.nan)
    width_error = np.full(n_img, np.nan)
    who = img[pick]
    best_gt[who] = gi[pick] - g_off[who]
    best_pred[who] = pi[pick] - p_off[who]
    angle_error[who] = angle_err[pick]
    width_error[who] = P.opening[pi[pick]] - G.opening[gi[pick]]

    reasons = np.where(success, "ok", np.where(blocked, "angle", "iou")).astype("<U13")
    reasons[n_pred == 0] = "no_prediction"
    reasons[n_gt == 0] = "no_gt"
    return MetricResult(ths, top_n, mode, success, reasons, best_iou, best_any, best_gt, best_pred,
                        angle_error, width_error, n_gt, n_pred)


def evaluate_image(pred: npt.ArrayLike, gt: npt.ArrayLike, *,
                   thresholds: Sequence[float] = DEFAULT_THRESHOLDS, top_n: int = 1,
                   mode: Mode = "raster", angle_threshold: float = ANGLE_THRESHOLD,
                   shape: tuple[int, int] | None = None, rule: Rule = "closed",
                   diagnose: Literal["failures", "all"] = "all") -> ImageVerdict:
    """The rectangle metric on one image (see :func:`evaluate_batch`; all diagnostics by
    default, which costs little for one image)."""
    return evaluate_batch([pred], [gt], thresholds=thresholds, top_n=top_n, mode=mode,
                          angle_threshold=angle_threshold, shape=shape, rule=rule,
                          diagnose=diagnose).verdict(0)
