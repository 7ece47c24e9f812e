"""Grasp-detection accuracy of a model over a dataset (the rectangle metric at several Jaccard
thresholds), a per-sample table for failure triage, and k-fold aggregation.

:func:`evaluate_predictions` is pure: known predictions + GT -> result. :func:`evaluate` runs a
Predictor over a dataset (or some of its indices) and hands its predictions to it.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt

from cmacf_viz.core.grasp import as_grasp_array
from cmacf_viz.core.metric import evaluate_batch, reason_text
from cmacf_viz.core.prediction import Prediction
from cmacf_viz.data.sample import DataError

THRESHOLDS: tuple[float, ...] = (0.25, 0.30, 0.35, 0.40)
IOU_MODES = ("raster", "exact")
#: a dense sweep for the accuracy-vs-threshold curve
CURVE_THRESHOLDS: tuple[float, ...] = tuple(float(t) for t in np.round(np.arange(0.05, 0.951, 0.025), 3))


def threshold_key(t: float) -> str:
    """``0.3 -> "0.30"``: the keys of the ``accuracy`` objects in summaries and cards."""
    return f"{t:.2f}"


@dataclass(slots=True)
class SampleRow:
    """One image's verdict: the per-sample table's row."""

    id: str
    index: int
    success: dict[float, bool]
    #: best IoU among the top-n predictions paired with a GT within the angle tolerance: the
    #: image succeeds at threshold t exactly when this exceeds t (drives the dense curve)
    best_iou: float
    best_iou_any: float
    angle_error_deg: float
    width_error_px: float
    reason: str
    scores: list[float]
    latency_ms: float
    n_gt: int
    n_pred: int
    best_gt: int
    best_pred: int
    object_id: str | None = None
    #: the top ``max(top_n, 5)`` predicted grasps ``(k, 5)`` in image pixels, best first (what
    #: the results table stores; None for rows read back from a CSV)
    grasps: npt.NDArray[np.float64] | None = None

    @property
    def top_score(self) -> float:
        return self.scores[0] if self.scores else float("nan")


@dataclass(slots=True)
class EvalResult:
    """Rows plus the settings that produced them."""

    rows: list[SampleRow]
    iou_mode: str = "raster"
    top_n: int = 1
    thresholds: tuple[float, ...] = THRESHOLDS
    model: str = ""
    checkpoint: str | None = None
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def samples(self) -> int:
        return len(self.rows)

    @property
    def accuracy(self) -> dict[float, float]:
        n = max(len(self.rows), 1)
        return {t: sum(r.success[t] for r in self.rows) / n if self.rows else float("nan")
                for t in self.thresholds}

    def accuracy_dict(self) -> dict[str, float]:
        return {threshold_key(t): float(v) for t, v in self.accuracy.items()}

    def curve(self, thresholds: Sequence[float] = CURVE_THRESHOLDS) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
        """Accuracy at a dense set of thresholds (strict ``IoU > t``, as the metric)."""
        t = np.asarray(thresholds, dtype=np.float64)
        best = np.array([r.best_iou for r in self.rows], dtype=np.float64)
        if not len(best):
            return t, np.full_like(t, np.nan)
        return t, (best[None, :] > t[:, None]).mean(axis=1)

    def failures(self, threshold: float = 0.25) -> list[SampleRow]:
        return [r for r in self.rows if not r.success[threshold]]

    def reasons(self, threshold: float = 0.25) -> dict[str, int]:
        out: dict[str, int] = {}
        for r in self.failures(threshold):
            out[r.reason] = out.get(r.reason, 0) + 1
        return out

    def latency_ms(self) -> dict[str, float]:
        lat = np.array([r.latency_ms for r in self.rows if math.isfinite(r.latency_ms)])
        if not len(lat):
            return {}
        return {"mean": float(lat.mean()), "median": float(np.median(lat)), "p95": float(np.percentile(lat, 95))}

    def summary(self) -> dict[str, Any]:
        return {"model": self.model, "checkpoint": self.checkpoint, "samples": self.samples,
                "accuracy": self.accuracy_dict(), "iou_mode": self.iou_mode, "top_n": self.top_n,
                "failure_reasons": self.reasons(self.thresholds[0]),
                # the same words as the viewer and the triage (codes kept above for scripts)
                "failure_reasons_text": {reason_text(k): v for k, v in self.reasons(self.thresholds[0]).items()},
                "latency_ms": self.latency_ms(), **self.extra}


def evaluate_predictions(predictions: Sequence[Prediction | tuple[npt.ArrayLike, npt.ArrayLike]],
                         ground_truth: Sequence[npt.ArrayLike], *, ids: Sequence[str] | None = None,
                         indices: Sequence[int] | None = None, iou_mode: str = "raster",
                         top_n: int = 1, thresholds: Sequence[float] = THRESHOLDS,
                         model: str = "", checkpoint: str | None = None,
                         latencies_ms: Sequence[float] | None = None,
                         object_ids: Sequence[str | None] | None = None) -> EvalResult:
    """Judge known predictions (``Prediction`` or ``(grasps, scores)``, best first) against GT
    grasps ``(M, 5)`` per image, in the same (original image) pixels."""
    if iou_mode not in IOU_MODES:
        raise ValueError(f"unknown IoU mode {iou_mode!r}; choose one of {IOU_MODES}")
    if top_n < 1:
        raise ValueError(f"top_n must be at least 1, got {top_n}")
    if len(predictions) != len(ground_truth):
        raise ValueError(f"{len(predictions)} predictions for {len(ground_truth)} ground truths")
    thresholds = tuple(float(t) for t in thresholds)
    grasps_l, scores_l, sids, lats = [], [], [], []
    for k, pred in enumerate(predictions):
        if isinstance(pred, Prediction):
            grasps, scores, sid = pred.grasps, pred.scores, pred.sample_id
            lat = pred.timings_ms.get("total", float("nan"))
        else:
            grasps, scores = as_grasp_array(pred[0]), np.asarray(pred[1], dtype=np.float64).reshape(-1)
            sid, lat = "", float("nan")
        grasps_l.append(as_grasp_array(grasps))
        scores_l.append(np.asarray(scores, dtype=np.float64).reshape(-1))
        sids.append(ids[k] if ids is not None else (sid or str(k)))
        lats.append(float(latencies_ms[k]) if latencies_ms is not None else float(lat))
    m = evaluate_batch(grasps_l, [as_grasp_array(g) for g in ground_truth], thresholds=thresholds,
                       top_n=top_n, mode=iou_mode)  # type: ignore[arg-type]
    rows = []
    for k in range(len(grasps_l)):
        rows.append(SampleRow(
            id=sids[k], index=int(indices[k]) if indices is not None else k,
            success={t: bool(m.success[k, j]) for j, t in enumerate(thresholds)},
            best_iou=float(m.best_iou[k]), best_iou_any=float(m.best_iou_any[k]),
            angle_error_deg=float(np.rad2deg(m.angle_error[k])), width_error_px=float(m.width_error[k]),
            reason=str(m.reasons[k, 0]), scores=[float(s) for s in scores_l[k][:max(top_n, 5)]],
            latency_ms=lats[k], n_gt=int(m.n_gt[k]), n_pred=int(m.n_pred[k]),
            best_gt=int(m.best_gt[k]), best_pred=int(m.best_pred[k]),
            object_id=object_ids[k] if object_ids is not None else None,
            grasps=grasps_l[k][:max(top_n, 5)]))
    return EvalResult(rows, iou_mode, top_n, thresholds, model, checkpoint)


def evaluate(predictor: Any, dataset: Any, indices: Sequence[int] | None = None, *,
             iou_mode: str = "raster", top_n: int = 1, thresholds: Sequence[float] = THRESHOLDS,
             batch_size: int = 1, progress: bool = False, keep: bool = False) -> EvalResult:
    """Run ``predictor`` on ``dataset`` (all of it, or ``indices``) and judge each prediction.

    ``extra["timing_s"]`` splits the wall time into loading, forward and the rest (preprocess,
    decode, metric), so evaluation speed can be quoted without the forward. ``keep=True`` keeps
    the predictions in ``extra["predictions"]``.
    """
    idx = list(range(len(dataset))) if indices is None else [int(i) for i in indices]
    top_k = max(top_n, 5)
    preds: list[Prediction] = []
    gts: list[npt.NDArray[np.float64]] = []
    oids: list[str | None] = []
    t_load = t_fwd = t_other = 0.0
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=len(idx), desc="eval", leave=False, dynamic_ncols=True)
    skipped: list[dict[str, Any]] = []
    kept: list[int] = []
    for s in range(0, len(idx), batch_size):
        chunk = idx[s:s + batch_size]
        t0 = time.perf_counter()
        samples = []
        for i in chunk:
            try:
                samples.append(dataset.load(i))
                kept.append(i)
            except DataError as e:  # one bad file is reported, never fatal for the run
                skipped.append({"index": i, "error": str(e)})
        t1 = time.perf_counter()
        if not samples:
            continue
        try:
            out = predictor.predict_batch(samples, top_k)
        except ValueError:  # a sample that does not fit the model: judge the others
            out, fit = [], []
            for smp, i in zip(samples, kept[-len(samples):], strict=True):
                try:
                    out.extend(predictor.predict_batch([smp], top_k))
                    fit.append(smp)
                except ValueError as e:
                    skipped.append({"index": i, "error": f"{smp.id}: {e}"})
                    kept.remove(i)
            samples = fit
        t2 = time.perf_counter()
        fwd = sum(p.timings_ms.get("forward", 0.0) for p in out) / 1e3
        t_load += t1 - t0
        t_fwd += fwd
        t_other += (t2 - t1) - fwd
        preds.extend(out)
        gts.extend(smp.grasps for smp in samples)
        oids.extend(smp.object_id for smp in samples)
        if bar is not None:
            bar.update(len(chunk))
    if bar is not None:
        bar.close()
    t3 = time.perf_counter()
    res = evaluate_predictions(preds, gts, indices=kept, iou_mode=iou_mode, top_n=top_n,
                               thresholds=thresholds, model=getattr(predictor, "name", ""),
                               checkpoint=getattr(predictor, "checkpoint", None), object_ids=oids)
    t_other += time.perf_counter() - t3
    res.extra["timing_s"] = {"load": t_load, "forward": t_fwd, "preprocess_decode_metric": t_other}
    if skipped:
        res.extra["skipped"] = skipped
    if keep:
        res.extra["predictions"] = preds
    return res


def kfold_summary(results: Sequence[EvalResult]) -> dict[str, Any]:
    """Mean and (population) standard deviation of the accuracies over folds."""
    if not results:
        raise ValueError("no fold results to aggregate")
    keys = [threshold_key(t) for t in results[0].thresholds]
    acc = np.array([[r.accuracy_dict()[k] for k in keys] for r in results], dtype=np.float64)
    return {"folds": len(results),
            "accuracy_mean": dict(zip(keys, acc.mean(axis=0).tolist(), strict=True)),
            "accuracy_std": dict(zip(keys, acc.std(axis=0).tolist(), strict=True)),
            "per_fold": [dict(zip(keys, a.tolist(), strict=True)) | {"samples": r.samples}
                         for a, r in zip(acc, results, strict=True)]}


def merge(results: Sequence[EvalResult]) -> EvalResult:
    """All folds' rows as one result (every image once: folds partition the data)."""
    if not results:
        raise ValueError("nothing to merge")
    first = results[0]
    return EvalResult([r for res in results for r in res.rows], first.iou_mode, first.top_n,
                      first.thresholds, first.model, first.checkpoint)
