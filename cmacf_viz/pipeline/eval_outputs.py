"""What ``eval`` leaves in ``OUT``, written by rank 0 from the merged parts.

- ``per_sample.parquet``: one row per (sample, model instance), :data:`cmacf_viz.results.SCHEMA`.
- ``summary.json``: today's summary of the (first) instance plus ``ids_hash``, ``label_source``
  and ``models`` ``{label: {model, checkpoint, checkpoint_hash, samples, accuracy, ...}}``.
- One instance: ``per_sample.csv``, ``accuracy_vs_threshold.png`` (and ``fold_<i>/``) in ``OUT``
  as before. Several: the same files per instance under ``OUT/models/<label>/``, and one plot
  with every instance's curve in ``OUT``.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from cmacf_viz.pipeline.evaluate import EvalResult, kfold_summary, merge
from cmacf_viz.pipeline.runs import _speed
from cmacf_viz.results.schema import PASS_COLUMNS, PASS_THRESHOLDS


def result_columns(res: EvalResult, *, label: str, model_name: str, checkpoint: str | None,
                   checkpoint_hash: str, split: str | None) -> tuple[dict[str, Any], np.ndarray, np.ndarray]:
    """An instance's rows in the results schema, as whole columns: ``(columns, top_k
    offsets, top_k (total, 6))`` for :func:`cmacf_viz.results.writer.columns_table`."""
    rows = res.rows
    n = len(rows)
    grasps = []
    for r in rows:
        g = r.grasps if r.grasps is not None else np.zeros((0, 5))
        s = np.asarray(r.scores[:len(g)], dtype=np.float64)
        g = np.asarray(g, dtype=np.float64)[:len(s)]
        grasps.append(np.concatenate([g, s[:, None]], axis=1))
    counts = np.array([len(g) for g in grasps], dtype=np.int64)
    offsets = np.concatenate([[0], np.cumsum(counts)])
    top_k = np.concatenate(grasps, axis=0) if n else np.zeros((0, 6))
    cols: dict[str, Any] = {
        "sample_id": [r.id for r in rows], "index": np.array([r.index for r in rows], dtype=np.int32),
        "object_id": [r.object_id for r in rows], "split": [split] * n, "model_label": [label] * n,
        "model_name": [model_name] * n, "checkpoint": [checkpoint] * n,
        "checkpoint_hash": [checkpoint_hash] * n,
        "best_iou": np.array([r.best_iou for r in rows], dtype=np.float32),
        "delta_theta_deg": np.array([r.angle_error_deg for r in rows], dtype=np.float32),
        **{c: np.array([bool(r.success[t]) for r in rows], dtype=bool)
           for c, t in zip(PASS_COLUMNS, PASS_THRESHOLDS, strict=True)},
        "reason": [r.reason for r in rows], "n_gt": np.array([r.n_gt for r in rows], dtype=np.int32),
        "top_score": np.array([r.top_score for r in rows], dtype=np.float32)}
    return cols, offsets, top_k


def results_table(parts: Sequence[tuple[dict[str, Any], np.ndarray, np.ndarray]]) -> Any:
    """Several instances' columns as one table (not yet sorted)."""
    from cmacf_viz.results.writer import columns_table, concat_tables

    return concat_tables([columns_table(c, o, t) for c, o, t in parts])


def _write_one(res: EvalResult, out: Path, extra: dict[str, Any], label: str) -> dict[str, Any]:
    from cmacf_viz.pipeline.plots import plot_accuracy_vs_threshold
    from cmacf_viz.pipeline.report import write_per_sample_csv, write_summary

    write_per_sample_csv(res, out / "per_sample.csv")
    plot_accuracy_vs_threshold({label: res}, out / "accuracy_vs_threshold.png")
    return json.loads(write_summary(res, out, extra).read_text())


def write_outputs(job: Any, dataset: Any, source: Any, merged: Sequence[tuple[Any, EvalResult]],
                  ids_hash: str) -> dict[str, Any]:
    """Every file of the run; returns the top-level summary."""
    from cmacf_viz.pipeline.plots import plot_accuracy_vs_threshold
    from cmacf_viz.pipeline.splitting import data_manifest
    from cmacf_viz.results.writer import sort_table, write_summary, write_table

    out = Path(job.out)
    labels = list(dict.fromkeys(u.instance.label for u, _ in merged))
    several = len(labels) > 1
    stale_keys = {"ids_hash": ids_hash, "label_source": source.describe()}
    columns: list[tuple[dict[str, Any], np.ndarray, np.ndarray]] = []
    models: dict[str, dict[str, Any]] = {}
    summaries: dict[str, dict[str, Any]] = {}
    pooled_by_label: dict[str, EvalResult] = {}
    manifest = data_manifest(dataset, job.data)
    from cmacf_viz.pipeline.eval_parts import safe_name

    for label in labels:
        units = [(u, r) for u, r in merged if u.instance.label == label]
        for u, r in units:
            columns.append(result_columns(r, label=label, model_name=u.meta["model"], checkpoint=u.meta["checkpoint"],
                                checkpoint_hash=u.meta["checkpoint_hash"], split=u.split_name))
        first = units[0][0]
        ck_hash = ";".join(dict.fromkeys(u.meta["checkpoint_hash"] for u, _ in units))
        common = {"data": manifest, "precision": job.precision, "device": job.device,
                  "preprocessing": first.meta["preprocessing"], "label": label,
                  "checkpoint_hash": ck_hash, **stale_keys}
        d = out / "models" / safe_name(label) if several else out
        if len(units) == 1:
            u, res = units[0]
            summary = _write_one(res, d, {**common, "split": u.spec.to_dict(), **_speed(res)}, label)
            pooled_by_label[label] = res
        else:
            for u, res in units:
                _write_one(res, d / f"fold_{u.fold}", {**common, "split": u.spec.to_dict(), **_speed(res)},
                           f"{label} fold {u.fold}")
            results = [r for _, r in units]
            pooled = merge(results)
            cks = [u.meta["checkpoint"] for u, _ in units]
            pooled.checkpoint = ";".join(dict.fromkeys(str(c) for c in cks)) if any(cks) else None
            kf = kfold_summary(results)
            pooled.extra["timing_s"] = {k: sum(r.extra.get("timing_s", {}).get(k, 0.0) for r in results)
                                        for k in ("load", "forward", "preprocess_decode_metric")}
            extra = {**common, "split": job.split.to_dict(), "kfold": kf,
                     "accuracy_pooled": pooled.accuracy_dict(), **_speed(pooled)}
            summary = _write_one(pooled, d, extra, label)
            summary["accuracy"] = kf["accuracy_mean"]
            summary["accuracy_std"] = kf["accuracy_std"]
            write_summary(summary, d)
            pooled_by_label[label] = pooled
        summaries[label] = summary
        models[label] = {k: summary.get(k) for k in ("model", "checkpoint", "checkpoint_hash", "samples",
                                                     "accuracy", "failure_reasons", "failure_reasons_text")}
        if several:
            models[label]["dir"] = str(d.relative_to(out))
    write_table(sort_table(results_table(columns), labels), out / "per_sample.parquet")
    top = {**summaries[labels[0]], **stale_keys, "models": models}
    if several:
        top["instances"] = labels
        plot_accuracy_vs_threshold(pooled_by_label, out / "accuracy_vs_threshold.png")
    write_summary(top, out)
    return top
