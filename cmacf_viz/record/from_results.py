"""The batch comparison recording from stored results (``record --results DIR``), no inference.

Each results folder (``eval --out DIR``: ``per_sample.parquet`` + ``summary.json``) gives, per
model instance and sample, the stored top-k grasps and the verdict; the dataset gives the
images and GT. Everything is logged exactly as :func:`~cmacf_viz.record.batch.record_batch`
logs a live run (same entity paths, same per-sample scalars and reasons, same accuracy table),
except the heatmaps, which the results do not hold. Rows are matched to the dataset by sample
id; a result made on other data (ids hash) or other labels (label source) is reported.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from cmacf_viz.core.prediction import Prediction
from cmacf_viz.data.sample import DataError
from cmacf_viz.record.loop import load_or_skip, record_bar
from cmacf_viz.results import PASS_COLUMNS, PASS_THRESHOLDS, Results, read_results
from cmacf_viz.results.schema import ids_hash


@dataclass(frozen=True, slots=True)
class StoredVerdict:
    """A results row as the recorder reads a verdict (same fields as the evaluator's row)."""

    best_iou: float
    angle_error_deg: float
    success: Mapping[float, bool]
    reason: str


@dataclass
class FromResults:
    path: Path
    models: list[str]
    indices: list[int]
    accuracy: dict[str, dict[float, float]]
    warnings: list[str] = field(default_factory=list)
    skipped: list[dict[str, Any]] = field(default_factory=list)
    timing_s: dict[str, float] = field(default_factory=dict)


def _instances(results: Sequence[Results]) -> list[tuple[str, Results]]:
    out: list[tuple[str, Results]] = []
    seen: dict[str, Path] = {}
    for res in results:
        for label in res.labels:
            if label in seen:
                raise ValueError(f"model label {label!r} is in both {seen[label]} and {res.path}; "
                                 "labels must be unique in one recording")
            seen[label] = res.path
            out.append((label, res))
    return out


def stale_warnings(dataset: Any, results: Sequence[Results], label_source: str | None) -> list[str]:
    """What does not match between the results and the dataset as opened."""
    warn = []
    h = ids_hash(dataset.ids)
    for res in results:
        if res.summary.get("ids_hash") and res.summary["ids_hash"] != h:
            warn.append(f"{res.path}: made on other data (ids hash {res.summary['ids_hash']} != {h}); "
                        "rows are matched by sample id")
        src = res.summary.get("label_source")
        if label_source is not None and src and src != label_source:
            warn.append(f"{res.path}: judged against labels {src!r}, the dataset is open with {label_source!r}")
    return warn


def record_from_results(dataset: Any, results: Sequence[Results], out: str | Path, *,
                        indices: Sequence[int] | None = None, label_source: str | None = None,
                        progress: bool = False) -> FromResults:
    """Write ``out`` (.rrd) from ``results`` over ``indices`` (default: every sample that has a row)."""
    from cmacf_viz.record.session import SessionRecorder

    inst = _instances(results)
    labels = [lab for lab, _ in inst]
    # (label -> sample id -> row number)
    lookup: dict[str, dict[str, int]] = {}
    for lab, res in inst:
        rows = res.rows_of(lab)
        lookup[lab] = dict(zip(res.columns["sample_id"][rows].tolist(), rows.tolist(), strict=True))
    ids = dataset.ids
    idx = list(range(len(dataset))) if indices is None else [int(i) for i in indices]
    idx = [i for i in idx if any(ids[i] in lookup[lab] for lab in labels)]
    warnings = stale_warnings(dataset, results, label_source)
    checkpoints = {lab: res.summary.get("models", {}).get(lab, {}).get("checkpoint") for lab, res in inst}
    rec = SessionRecorder(out, labels, thresholds=PASS_THRESHOLDS, checkpoints=checkpoints)
    for w in warnings:
        rec.log_text(w)
    skipped: list[dict[str, Any]] = []
    bar = record_bar(len(idx), progress)
    t0 = time.perf_counter()
    try:
        for i in idx:
            sample = load_or_skip(dataset, i, rec, skipped)
            if sample is None:
                continue
            preds: dict[str, Prediction] = {}
            verdicts: dict[str, StoredVerdict] = {}
            for lab, res in inst:
                r = lookup[lab].get(sample.id)
                if r is None:
                    continue
                g = res.grasps(r).astype(np.float64)
                preds[lab] = Prediction(model=lab, sample_id=sample.id, grasps=g[:, :5], scores=g[:, 5],
                                        checkpoint=checkpoints[lab])
                c = res.columns
                verdicts[lab] = StoredVerdict(
                    float(c["best_iou"][r]), float(c["delta_theta_deg"][r]),
                    {t: bool(c[col][r]) for t, col in zip(PASS_THRESHOLDS, PASS_COLUMNS, strict=True)},
                    str(c["reason"][r]))
            rec.log_sample(i, sample, preds, verdicts)
            if bar is not None:
                bar.update(1)
    finally:
        if bar is not None:
            bar.close()
        rec.close()
    acc = {lab: dict(zip(PASS_THRESHOLDS, rec.accuracy(lab), strict=True)) for lab in labels}
    return FromResults(rec.path, labels, idx, acc, warnings, skipped, {"total": time.perf_counter() - t0})


def load_results(dirs: Sequence[str | Path]) -> list[Results]:
    return [read_results(d) for d in dirs]


def say(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def record_command(out: Path, data: Path, results: Sequence[Path], *, models: Sequence[str] | None,
                   split: str, limit: int | None, fmt: str | None, labels: str | None,
                   progress: bool) -> int:
    """``record --results``: the CLI's work, its messages and exit code (0 when written)."""
    import typer

    from cmacf_viz.labels.source import open_labeled
    from cmacf_viz.record.batch import split_indices
    from cmacf_viz.results.writer import ResultsError

    if models:
        raise typer.BadParameter("--results records stored results; it runs no --model", param_hint="--model")
    try:
        dataset, source = open_labeled(data, fmt, labels)
        say(source.message(data))
        res = load_results(results)
        indices = split_indices(dataset, split, limit)
        out.parent.mkdir(parents=True, exist_ok=True)
        done = record_from_results(dataset, res, out, indices=indices, label_source=source.describe(),
                                   progress=progress)
    except (ResultsError, DataError, ValueError) as e:
        raise typer.BadParameter(str(e)) from None
    for w in done.warnings:
        say(f"warning: {w}")
    if not done.indices:
        say(f"error: no sample of {data} has a row in {', '.join(map(str, results))}")
        return 1
    for lab in done.models:
        acc = "  ".join(f"@{t:.2f}: {v * 100:.1f}%" for t, v in done.accuracy[lab].items())
        typer.echo(f"{lab}: {acc}")
    typer.echo(f"{len(done.indices) - len(done.skipped)} samples from stored results, {len(done.skipped)} skipped, "
               f"{done.timing_s['total']:.1f}s; no inference")
    typer.echo(f"-> {done.path}  (open with: cmacf-viz replay {done.path})")
    return 0
