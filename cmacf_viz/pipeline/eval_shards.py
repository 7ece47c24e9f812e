"""``cmacf-viz eval`` as sharded, resumable work: one process, ``--workers N`` or ``torchrun``.

Every rank opens the dataset (with the chosen label source), works out the same test samples,
takes its parts (:mod:`cmacf_viz.pipeline.eval_parts`), evaluates the ones not already on disk
and writes each atomically; after a barrier (gloo on CPU, nccl when every rank has a GPU) rank 0
merges all parts into the files a single-process run writes: identical per-sample rows and the
same summary (only wall-clock figures such as latency and timing differ, as between any two
runs). A single process runs exactly this with one rank, so there is one code path.

Outputs: see :mod:`cmacf_viz.pipeline.eval_outputs` and ``docs/data.md``.
"""

from __future__ import annotations

import dataclasses
import hashlib
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from datetime import timedelta
from pathlib import Path
from typing import Any

from cmacf_viz.core.modelspec import ModelSpec
from cmacf_viz.pipeline.eval_parts import (
    PARTS_DIR,
    Part,
    mine,
    part_ranges,
    read_part,
    remove_temps,
    run_key,
    safe_name,
    write_part,
)
from cmacf_viz.pipeline.evaluate import THRESHOLDS, EvalResult
from cmacf_viz.pipeline.splitting import SplitSpec


class EvalIncomplete(RuntimeError):
    """Parts are missing at merge time (a rank died): rerun the same command to finish."""


@dataclass(frozen=True)
class EvalInstance:
    """One model instance: a labelled spec, and its checkpoint per fold when several are given
    (``--checkpoint`` K times with ``--folds K``); otherwise ``spec.checkpoint`` for all."""

    spec: ModelSpec
    fold_checkpoints: tuple[str, ...] = ()

    @property
    def label(self) -> str:
        assert self.spec.label is not None
        return self.spec.label

    def spec_for_fold(self, k: int) -> ModelSpec:
        if len(self.fold_checkpoints) > 1:
            return dataclasses.replace(self.spec, checkpoint=self.fold_checkpoints[k])
        return self.spec


@dataclass(frozen=True)
class EvalJob:
    """Everything ``eval`` was asked to do (picklable: ``--workers`` sends it to each worker)."""

    instances: tuple[EvalInstance, ...]
    data: Path
    out: Path
    fmt: str | None = None
    labels: str | None = None
    split: SplitSpec = field(default_factory=lambda: SplitSpec(kind="all"))
    all_folds: bool = True
    iou_mode: str = "raster"
    top_n: int = 1
    batch_size: int = 4
    part_size: int = 64
    device: str = "cpu"
    precision: str = "fp32"
    limit: int | None = None
    policy: str | None = None
    crop: int | None = None
    trust_pickle: bool = False
    threads: int | None = None
    progress: bool = False
    resume: bool = True

    def fold_specs(self) -> list[SplitSpec]:
        s = self.split
        return [s.with_fold(i) for i in range(s.folds)] if s.folds and self.all_folds else [s]


@dataclass(slots=True)
class Unit:
    """One (instance, fold): its test samples, parts and where they live."""

    instance: EvalInstance
    fold: int
    spec: SplitSpec
    test: list[int]
    ranges: list[tuple[int, int]]
    key: str = ""
    dir: Path = Path()
    meta: dict[str, Any] = field(default_factory=dict)

    def indices(self, p: int) -> list[int]:
        a, b = self.ranges[p]
        return self.test[a:b]

    @property
    def split_name(self) -> str | None:
        if self.spec.kind == "all":
            return None
        return f"fold_{self.spec.fold}" if self.spec.folds else "test"


def _say(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def _labels_hash(dataset: Any) -> str:
    grasps = getattr(dataset, "grasps_by_id", None)
    if not grasps:
        return ""
    h = hashlib.sha256()
    for sid in sorted(grasps):
        h.update(sid.encode())
        h.update(grasps[sid].astype("<f8").tobytes())
    return h.hexdigest()[:16]


def checkpoint_hash_of(predictor: Any) -> str:
    from cmacf_viz.results.schema import file_hash, untrained_hash

    ck = getattr(predictor, "checkpoint", None)
    if ck is None or not Path(ck).is_file():
        return untrained_hash(predictor.name)
    return file_hash(ck)


def load_predictor(spec: ModelSpec, job: EvalJob, device: str) -> Any:
    """The instance's predictor (any accepted checkpoint: see pipeline/instances.py), with the
    window overridden by ``--policy/--crop``."""
    from cmacf_viz.pipeline.instances import load_instance

    p = load_instance(spec, device=device, precision=job.precision, threads=job.threads,
                      trust_pickle=job.trust_pickle)
    changes = {k: v for k, v in (("policy", job.policy), ("crop", job.crop)) if v is not None}
    if changes:
        p.preprocess = p.preprocess.replace(**changes)
    return p


def _key_fields(job: EvalJob, unit: Unit, predictor: Any, ids_hash: str, source: Any,
                labels_hash: str, device_type: str) -> dict[str, Any]:
    return {"data": str(Path(job.data).resolve()), "fmt": job.fmt, "ids_hash": ids_hash,
            "label_source": source.describe(), "labels_hash": labels_hash,
            "model": predictor.name, "label": unit.instance.label,
            "checkpoint_hash": checkpoint_hash_of(predictor),
            "preprocessing": predictor.preprocess.to_dict(),
            "decode": dataclasses.asdict(predictor.decode), "split": unit.spec.to_dict(),
            "limit": job.limit, "iou_mode": job.iou_mode, "top_n": job.top_n,
            "batch_size": job.batch_size, "part_size": job.part_size, "precision": job.precision,
            "device": device_type, "thresholds": list(THRESHOLDS)}


#: how long a rank may wait at the barrier for the others (a rank whose parts were all written
#: before waits for the whole evaluation of the rest); torchrun stops the job if a rank dies
BARRIER_TIMEOUT = timedelta(hours=48)


def plan_units(job: EvalJob, dataset: Any) -> list[Unit]:
    """Every (instance, fold) with its test samples and parts, the same on every rank."""
    from cmacf_viz.pipeline.splitting import base_split

    units = []
    for inst in job.instances:
        for k, fs in enumerate(job.fold_specs()):
            _, test = base_split(dataset, fs)
            if job.limit is not None:
                test = test[:job.limit]
            units.append(Unit(inst, k, fs, test, part_ranges(len(test), job.part_size, job.batch_size)))
    return units


def _run_unit(unit: Unit, pred: Any, job: EvalJob, dataset: Any, ctx: Any, stats: dict[str, int]) -> None:
    """This rank's parts of ``unit``: skip those on disk, evaluate and write the others."""
    from cmacf_viz.pipeline.evaluate import evaluate

    tag = f"[rank {ctx.rank}/{ctx.world_size}] " if ctx.enabled else ""
    own = mine(len(unit.ranges), ctx.rank, ctx.world_size)
    todo = [p for p in own if not (job.resume and read_part(unit.dir, unit.key, p, unit.indices(p)) is not None)]
    have = len(own) - len(todo)
    stats["parts"] += len(own)
    stats["resumed"] += have
    what = unit.instance.label + (f" fold {unit.fold}" if len(job.fold_specs()) > 1 else "")
    if have:
        done = sum(len(unit.indices(p)) for p in own if p not in todo)
        _say(f"{tag}{what}: resuming: {have} of {len(own)} parts ({done} samples) already written in "
             f"{unit.dir}, skipped")
    bar = None
    if job.progress and ctx.is_main and todo:
        from tqdm.auto import tqdm

        bar = tqdm(total=sum(len(unit.indices(p)) for p in todo), desc=f"eval {what}", leave=False,
                   dynamic_ncols=True)
    for p in todo:
        idx = unit.indices(p)
        res = evaluate(pred, dataset, idx, iou_mode=job.iou_mode, top_n=job.top_n, batch_size=job.batch_size)
        write_part(unit.dir, unit.key, Part(p, idx, res.rows, res.extra.get("skipped", []),
                                            res.extra.get("timing_s", {}), unit.meta))
        stats["computed"] += 1
        if bar is not None:
            bar.update(len(idx))
    if bar is not None:
        bar.close()


def run_sharded(job: EvalJob) -> dict[str, Any] | None:
    """Run this process's share of ``job``; on rank 0 merge and return the summary."""
    from cmacf_viz.data.open import open_dataset
    from cmacf_viz.labels.source import with_label_source
    from cmacf_viz.pipeline.distributed import barrier, init_distributed, shutdown
    from cmacf_viz.results.schema import ids_hash as hash_ids

    ctx = init_distributed(job.device, timeout=BARRIER_TIMEOUT)
    try:
        dataset, source = with_label_source(open_dataset(job.data, job.fmt), job.labels)
        if ctx.is_main:
            _say(source.message(job.data))
        ih = hash_ids(dataset.ids)
        lh = _labels_hash(dataset)
        units = plan_units(job, dataset)
        loaded: tuple[str, Any] | None = None
        stats = {"parts": 0, "resumed": 0, "computed": 0}
        for unit in units:
            spec = unit.instance.spec_for_fold(unit.fold)
            if loaded is None or loaded[0] != str(spec):
                loaded = (str(spec), load_predictor(spec, job, str(ctx.device)))  # one model at a time
            pred = loaded[1]
            unit.key = run_key(_key_fields(job, unit, pred, ih, source, lh, ctx.device.type))
            unit.dir = Path(job.out) / PARTS_DIR / f"{safe_name(unit.instance.label)}-{unit.key}"
            unit.meta = {"model": pred.name, "checkpoint": pred.checkpoint, "kind": pred.kind,
                         "checkpoint_hash": checkpoint_hash_of(pred), "preprocessing": pred.preprocess.to_dict()}
            _run_unit(unit, pred, job, dataset, ctx, stats)
        loaded = None
        barrier(ctx)
    finally:
        shutdown(ctx)
    if not ctx.is_main:
        return None
    from cmacf_viz.pipeline.eval_outputs import write_outputs

    for u in units:  # every rank is past the barrier: a tmp file left now is a dead writer's
        remove_temps(u.dir)
    t0 = time.perf_counter()
    merged = [(u, merge_unit(u, job)) for u in units]
    t1 = time.perf_counter()
    summary = write_outputs(job, dataset, source, merged, ih)
    t2 = time.perf_counter()
    from cmacf_viz.results.writer import write_summary

    # merge_s: reading and checking every part; write_s: parquet, CSV, summaries and plots
    write_summary({"world_size": ctx.world_size, "parts_rank0": stats, "merge_s": t1 - t0, "write_s": t2 - t1,
                   "parts_total": sum(len(u.ranges) for u in units),
                   "parts_dirs": [str(u.dir.relative_to(job.out)) for u in units]},
                  job.out, "eval_run.json")
    return summary


def merge_unit(unit: Unit, job: EvalJob) -> EvalResult:
    """All parts of one unit as one result, in test order; missing parts are an error."""
    rows, skipped, missing = [], [], []
    timing = {"load": 0.0, "forward": 0.0, "preprocess_decode_metric": 0.0}
    meta: dict[str, Any] = {}
    for p in range(len(unit.ranges)):
        part = read_part(unit.dir, unit.key, p, unit.indices(p))
        if part is None:
            missing.append(p)
            continue
        rows.extend(part.rows)
        skipped.extend(part.skipped)
        meta = meta or part.meta
        for k in timing:
            timing[k] += float(part.timing_s.get(k, 0.0))
    if missing:
        raise EvalIncomplete(f"{unit.dir}: parts {missing} of {len(unit.ranges)} are missing (a rank died?); "
                             "rerun the same command to compute them")
    seen: set[int] = set()
    for r in rows:
        if r.index in seen:
            raise EvalIncomplete(f"{unit.dir}: sample {r.index} occurs twice")
        seen.add(r.index)
    meta = meta or unit.meta
    res = EvalResult(rows, job.iou_mode, job.top_n, THRESHOLDS, meta.get("model", unit.instance.spec.name),
                     meta.get("checkpoint"))
    res.extra["timing_s"] = timing
    if skipped:
        res.extra["skipped"] = skipped
    return res


def instances_from_cli(models: Sequence[str], checkpoints: Sequence[str | Path] = (),
                       label: str | None = None) -> tuple[EvalInstance, ...]:
    """``--model`` (repeatable, ``NAME[=CHECKPOINT][@LABEL]``), ``--checkpoint`` (one, or one per
    fold) and ``--label`` as instances. ``--checkpoint``/``--label`` go with a single ``--model``."""
    from cmacf_viz.core.modelspec import ModelSpecError, parse_model_specs
    from cmacf_viz.pipeline.instances import spec_for

    if not models:
        raise ModelSpecError("give at least one --model")
    cks = [str(c) for c in checkpoints]
    if len(models) > 1:
        if cks or label is not None:
            raise ModelSpecError("with several --model values, write each as NAME=CHECKPOINT@LABEL "
                                 "(--checkpoint and --label go with a single --model)")
        return tuple(EvalInstance(s) for s in parse_model_specs(list(models)))
    one = parse_model_specs([models[0]])[0]
    if cks and one.checkpoint is not None:
        raise ModelSpecError(f"--model {models[0]!r} already names a checkpoint; drop --checkpoint")
    if one.explicit_label and label is not None:
        raise ModelSpecError(f"--model {models[0]!r} already has a label; drop --label")
    spec = spec_for(one.name, cks[0] if cks else one.checkpoint,
                    label if label is not None else (one.label if one.explicit_label else None))
    return (EvalInstance(spec, tuple(cks) if len(cks) > 1 else ()),)
