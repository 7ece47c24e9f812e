"""``cmacf-viz eval`` as a function: dataset + checkpoint(s) + split -> files in ``out``.

Writes ``summary.json`` (model, checkpoint, samples, accuracy at 0.25/0.30/0.35/0.40, iou_mode,
top_n, the split, data manifest, timing), ``per_sample.csv`` and ``accuracy_vs_threshold.png``;
with k-fold also ``fold_<i>/`` per fold, and ``accuracy`` is the mean over folds (the papers'
convention) with the standard deviation beside it.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

from cmacf_viz.pipeline.evaluate import EvalResult
from cmacf_viz.pipeline.splitting import SplitSpec


def run_eval(model: str, checkpoints: Sequence[str | Path], data: str | Path, out: str | Path, *,
             fmt: str | None = None, spec: SplitSpec | None = None, iou_mode: str = "raster",
             top_n: int = 1, batch_size: int = 4, device: str = "cpu", precision: str = "fp32",
             limit: int | None = None, progress: bool = False, all_folds: bool = True,
             policy: str | None = None, crop: int | None = None, labels: str | None = None,
             label: str | None = None, trust_pickle: bool = False) -> dict[str, Any]:
    """One model (with one checkpoint, or one per fold) in this process: what
    ``cmacf-viz eval --model M --checkpoint C`` does; see :mod:`cmacf_viz.pipeline.eval_shards`
    for several instances, ``--workers`` and torchrun."""
    from cmacf_viz.pipeline.eval_shards import EvalJob, instances_from_cli, run_sharded

    job = EvalJob(instances=instances_from_cli([model], list(checkpoints), label), data=Path(data),
                  out=Path(out), fmt=fmt, labels=labels, split=spec or SplitSpec(kind="all"),
                  all_folds=all_folds, iou_mode=iou_mode, top_n=top_n, batch_size=batch_size,
                  device=device, precision=precision, limit=limit, policy=policy, crop=crop,
                  trust_pickle=trust_pickle, progress=progress)
    summary = run_sharded(job)
    assert summary is not None  # one process is rank 0
    return summary


def _speed(res: EvalResult) -> dict[str, Any]:
    t = res.extra.get("timing_s", {})
    other = t.get("preprocess_decode_metric", 0.0)
    with_load = other + t.get("load", 0.0)
    return {"images_per_s_excluding_forward": res.samples / with_load if with_load > 0 else None,
            "images_per_s_excluding_forward_and_load": res.samples / other if other > 0 else None}
