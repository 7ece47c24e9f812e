"""Batch recording: every model over a split, judged per sample, in one ``.rrd``.

The per-sample verdicts come from the evaluator (:func:`~cmacf_viz.pipeline.evaluate.
evaluate_predictions`), so the recording's scalars are the evaluator's table and its running
accuracy ends at the evaluator's accuracy. Time is split into loading, inference, evaluation
and logging, so the cost of recording can be quoted against the cost of running the models.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from cmacf_viz.core.prediction import Prediction
from cmacf_viz.pipeline.evaluate import THRESHOLDS, EvalResult, SampleRow, evaluate_predictions
from cmacf_viz.record.loop import load_or_skip, record_bar
from cmacf_viz.record.session import SessionRecorder

SPLITS = ("all", "train", "test")


def label_of(predictor: Any) -> str:
    """The instance label a predictor is recorded under (its network name when unlabelled)."""
    return str(getattr(predictor, "label", None) or predictor.name)


def split_indices(dataset: Any, split: str = "all", limit: int | None = None) -> list[int]:
    """Dataset indices of ``split`` (the viewer's train/test split: object-wise where objects
    are known), at most ``limit`` of them, in dataset order."""
    if split not in SPLITS:
        raise ValueError(f"unknown split {split!r}; one of {SPLITS}")
    if split == "all":
        idx = list(range(len(dataset)))
    else:
        from cmacf_viz.data.splits import viewer_splits

        idx = sorted(viewer_splits(dataset)[split])
    return idx[:limit] if limit is not None else idx


@dataclass
class BatchResult:
    """What a batch run wrote and how long each part took (seconds)."""

    path: Path
    models: list[str]
    indices: list[int]
    results: dict[str, EvalResult]
    skipped: list[dict[str, Any]] = field(default_factory=list)
    timing_s: dict[str, float] = field(default_factory=dict)

    def accuracy(self, model: str) -> dict[float, float]:
        return self.results[model].accuracy

    @property
    def inference_share(self) -> float:
        """Share of the recording loop spent running models (vs evaluating and logging)."""
        t = self.timing_s
        busy = t.get("inference", 0.0) + t.get("evaluate", 0.0) + t.get("logging", 0.0)
        return t.get("inference", 0.0) / busy if busy > 0 else float("nan")


def record_batch(dataset: Any, predictors: Sequence[Any], out: str | Path, *,
                 indices: Sequence[int] | None = None, top_k: int = 5,
                 thresholds: Sequence[float] = THRESHOLDS, iou_mode: str = "raster",
                 progress: bool = True, recorder: SessionRecorder | None = None) -> BatchResult:
    """Run every predictor (``.label`` or else ``.name``, ``.predict(sample, top_k)``) on every
    sample of ``indices`` and log samples, predictions, per-sample metrics and running accuracy,
    one ``/models/<label>/`` subtree per instance (two checkpoints of one network are two).

    A sample that fails to load, or a model that fails on a sample, is noted in ``/warnings``
    and skipped; the run goes on.
    """
    names = [label_of(p) for p in predictors]
    if len(set(names)) != len(names):
        raise ValueError(f"each model label may appear once (one /models/<label>/ subtree each): {names}")
    idx = list(range(len(dataset))) if indices is None else [int(i) for i in indices]
    ths = tuple(float(t) for t in thresholds)
    rec = recorder or SessionRecorder(out, names, thresholds=ths,
                                      checkpoints={n: getattr(p, "checkpoint", None)
                                                   for n, p in zip(names, predictors, strict=True)})
    rows: dict[str, list[SampleRow]] = {n: [] for n in names}
    skipped: list[dict[str, Any]] = []
    t_load = t_inf = t_eval = t_log = 0.0
    bar = record_bar(len(idx), progress)
    t_start = time.perf_counter()
    try:
        for i in idx:
            t0 = time.perf_counter()
            sample = load_or_skip(dataset, i, rec, skipped)
            if sample is None:
                t_load += time.perf_counter() - t0
                if bar is not None:
                    bar.update(1)
                continue
            t1 = time.perf_counter()
            t_load += t1 - t0
            preds: dict[str, Prediction] = {}
            for name, p in zip(names, predictors, strict=True):
                ts = time.perf_counter()
                try:
                    preds[name] = p.predict(sample, top_k)
                except (RuntimeError, ValueError) as e:  # one model failing must not end the run
                    rec.log_text(f"{name} failed on sample {i} ({sample.id}): {e}")
                t_inf += time.perf_counter() - ts
            ts = time.perf_counter()
            verdicts = {}
            for name, pred in preds.items():
                row = evaluate_predictions([pred], [sample.grasps], indices=[i], iou_mode=iou_mode,
                                           thresholds=ths, model=name,
                                           object_ids=[sample.object_id]).rows[0]
                rows[name].append(row)
                verdicts[name] = row
            t_eval += time.perf_counter() - ts
            ts = time.perf_counter()
            rec.log_sample(i, sample, preds, verdicts)
            t_log += time.perf_counter() - ts
            if bar is not None:
                bar.update(1)
                bar.set_postfix_str(sample.id[:24])
    finally:
        if bar is not None:
            bar.close()
        ts = time.perf_counter()
        rec.close()
        t_close = time.perf_counter() - ts
    results = {n: EvalResult(rows[n], iou_mode, 1, ths, n, getattr(p, "checkpoint", None))
               for n, p in zip(names, predictors, strict=True)}
    timing = {"load": t_load, "inference": t_inf, "evaluate": t_eval, "logging": t_log + t_close,
              "total": time.perf_counter() - t_start}
    return BatchResult(rec.path, names, idx, results, skipped, timing)
