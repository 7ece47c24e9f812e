"""Turn the training runs into the shipped checkpoints, their cards and the docs table.

    .venv/bin/python model/ship.py [--models cmacf,ggcnn] [--train-dir runs/train] [--force]

For each of cmacf, grconvnet3, ggcnn, se-resunet, tf-grasp whose run has written a best
checkpoint (``runs/train/<name>/<name>.{safetensors,json}``; a run still training is shipped as
its best epoch so far, and the card says so; a model whose run folder is gone, as runs/ does
not outlive a machine, is re-shipped from the weights and card model/ already holds):

1. write ``model/<name>.safetensors`` (fp16 storage where fp32 would exceed 10 MB) and
   ``model/<name>.json``;
2. evaluate the *stored* weights (top-1, raster IoU, thresholds 0.25/0.30/0.35/0.40, 1 thread,
   batch 8) on the run's held-out synthetic test split, on the all-levers synthetic split
   (``runs/synthJ1000``, where it was generated), on the bundled demo set (another seed) and on
   the real Jacquard samples in ``../shared/data`` (cross-domain); the card's
   ``metrics.accuracy`` is the synthetic test split, ``metrics.evaluations[set]`` all four;
3. evaluate the non-learned depth-centre baseline on the same sets;
4. measure CPU latency (Predictor forward timing, batch 1, fp32 and bf16, round-robin in one run);
5. write docs/models.md's "Shipped models" section (between its markers), the
   accuracy-vs-threshold plots in docs/img/ and model/README.md's table.

Idempotent: an unchanged source checkpoint is not rewritten, and evaluations of unchanged weights
are read back from ``runs/ship/`` (``--force`` redoes them).
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")  # before torch: spinning waiters steal the shared cores

import argparse
import datetime as dt
import hashlib
import json
import shutil
import statistics
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

import torch  # noqa: E402

from cmacf_viz.models.checkpoints import ModelCard, file_sha256, load_checkpoint, save_checkpoint  # noqa: E402
from cmacf_viz.pipeline.baseline import DepthCentreBaseline  # noqa: E402
from cmacf_viz.pipeline.evaluate import EvalResult  # noqa: E402
from cmacf_viz.pipeline.predictor import Predictor  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
from official import OFFICIAL, convert_official  # noqa: E402
from ship_docs import (  # noqa: E402
    LABELS,
    baseline_at_025,
    card_bars,
    docs_section,
    write_docs,
    write_plots,
    write_readme,
)
from ship_sets import (  # noqa: E402
    EVAL_BATCH,
    EVAL_THREADS,
    LEVERS_DATA,
    SETS,
    SHARED_DATA,
    EvalSet,
    cached_eval,
    demo_set,
    eval_entry,
    jacquard_set,
    levers_set,
    rel,
    synth_summary,
    test_split,
)

TRAINED = ("cmacf", "grconvnet3", "ggcnn", "se-resunet", "tf-grasp")
MODELS = (*TRAINED, *OFFICIAL)
SIZE_LIMIT = 10_000_000  # bytes: the 10 MB per checkpoint
CODE_SHA = ""  # set in main()
ABSENT = {"jacquard-samples": str(SHARED_DATA / "jacquard-samples"), "synthetic-levers": rel(LEVERS_DATA)}


# -- small helpers ------------------------------------------------------------------------------
def code_sha() -> str:
    """Hash of the code a prediction and its verdict depend on: a cached evaluation is reused
    only while this is unchanged (e.g. the Predictor started folding BatchNorm)."""
    pkg = REPO / "cmacf_viz"
    files = sorted([*(pkg / "core").glob("*.py"), *(pkg / "models").rglob("*.py"),
                    *(pkg / "pipeline" / n for n in ("predictor.py", "preprocess.py", "evaluate.py", "cards.py",
                                                     "baseline.py")),
                    *(pkg / "data").glob("*.py")])
    h = hashlib.sha256()
    for f in files:
        h.update(f.relative_to(REPO).as_posix().encode())
        h.update(f.read_bytes())
    return h.hexdigest()[:16]


# -- the source run -----------------------------------------------------------------------------
@dataclass
class RunStatus:
    """What metrics.jsonl says about a run: how far it got and whether it finished."""

    planned_epochs: int | None = None  # the first invocation's --epochs (model/train.sh's plan)
    final_epochs: int | None = None  # the last invocation's --epochs (a run closed early sets it lower)
    commands: list[str] = field(default_factory=list)
    completed_epochs: int = 0
    best_epoch: int | None = None
    finished: bool = False
    best_val: float | None = None
    warm_epochs: int = 0  # epochs done by the checkpoint a warm start (train --init) began from


def run_status(run_dir: Path) -> RunStatus:
    st = RunStatus()
    done: set[int] = set()
    path = run_dir / "metrics.jsonl"
    if not path.is_file():
        return st
    for line in path.read_text().splitlines():
        try:
            rec = json.loads(line)
        except json.JSONDecodeError:
            continue  # a line being written right now
        kind = rec.get("kind")
        if kind == "start":
            if not rec.get("resumed") and rec["config"].get("init"):
                st.warm_epochs = int(rec.get("start_epoch", 0))
            ep = int(rec["config"]["epochs"])
            st.planned_epochs = ep if st.planned_epochs is None else st.planned_epochs
            st.final_epochs = ep
            cmd = str(rec["config"].get("command", ""))
            if cmd and cmd not in st.commands:
                st.commands.append(cmd)
            st.finished = False
        elif kind == "epoch":
            done.add(int(rec["epoch"]))
            if rec.get("best"):
                st.best_epoch, st.best_val = int(rec["epoch"]), float(rec["val_acc_0.25"])
        elif kind == "test":
            st.finished = True
    st.completed_epochs = st.warm_epochs + len(done)
    return st


def snapshot(run_dir: Path, name: str, into: Path) -> Path | None:
    """Copy the run's best checkpoint to ``into`` as a consistent pair (the trainer replaces the
    weights, then the card; retry until both come from the same save)."""
    w, c = run_dir / f"{name}.safetensors", run_dir / f"{name}.json"
    for _ in range(10):
        if not (w.is_file() and c.is_file()):
            return None
        card_before = c.read_bytes()
        shutil.copyfile(w, into / f"{name}.safetensors")
        card_after = c.read_bytes()
        if card_before == card_after and w.stat().st_mtime <= c.stat().st_mtime:
            (into / f"{name}.json").write_bytes(card_after)
            return into / name
        time.sleep(2.0)
    raise RuntimeError(f"{run_dir}: checkpoint kept changing while it was copied")


# -- one model ----------------------------------------------------------------------------------
@dataclass
class Shipped:
    name: str
    card: ModelCard
    stem: Path
    results: dict[str, EvalResult]
    params: int
    file_bytes: int
    storage: str
    status: RunStatus


def fp32_bytes(model: torch.nn.Module) -> int:
    return sum(t.numel() * (4 if t.is_floating_point() else t.element_size()) for t in model.state_dict().values())


def ship_card(card: ModelCard, name: str, run_dir: Path, status: RunStatus, storage: str,
              source_sha: str) -> ModelCard:
    """The train card, made self-describing for a reader of model/: compact data manifest,
    the commands, the run's completion state, the storage."""
    td = dict(card.training_data)
    data = dict(td.get("data", {}))
    data_path = rel(data.get("path", ""))
    if "synth" in data:
        data["synth"] = synth_summary(data["synth"], data_path)
    data["path"] = data_path
    td["data"] = data
    td["synth_command"] = data.get("synth", {}).get("command")
    td["train_script"] = f"model/train.sh (queue entry: {name})"
    ckpt_epochs = int(td.get("epochs", 0))
    best = status.best_epoch + 1 if status.best_epoch is not None else "?"
    if status.finished and status.completed_epochs < (status.planned_epochs or 0):
        td["status"] = (f"STOPPED EARLY: {status.completed_epochs} of the {status.planned_epochs} planned epochs "
                        f"(stopped at the wall-clock deadline, then finalised with --epochs {status.final_epochs}: "
                        f"best weights evaluated on the test split); best epoch {best}")
    elif status.finished:
        td["status"] = f"complete: {status.completed_epochs} of {status.planned_epochs} planned epochs; best epoch {best}"
    else:
        td["status"] = (f"PARTIAL: training still running when shipped; best checkpoint so far, saved after "
                        f"epoch {ckpt_epochs} ({status.completed_epochs} of {status.planned_epochs} planned "
                        f"epochs completed at ship time)")
    init = td.get("init")
    if init:
        td["status"] += (f"; warm start (train --init) from {rel(init['checkpoint'])} after its {init['epochs']} "
                         "epochs: that run's resume state was lost with its machine, so Adam restarted")
    td["epochs_at_checkpoint"] = ckpt_epochs
    td["epochs_planned"] = status.planned_epochs
    td["best_epoch"] = best
    td["commands"] = status.commands  # every invocation of the run, in order (resumes included)
    td["stopped_early"] = status.finished and status.completed_epochs < (status.planned_epochs or 0)
    td["epochs_completed_at_ship"] = status.completed_epochs
    td["finished"] = status.finished
    new = ModelCard.from_dict({**card.to_dict(), "training_data": td})
    new.source = f"model/ship.py from {rel(run_dir)}/{name}.safetensors (sha256 {source_sha[:16]})"
    new.extra = {**new.extra, "storage": storage, "source_sha256": source_sha,
                 "ship_command": ".venv/bin/python model/ship.py"}
    if td["stopped_early"]:
        run = f"stopped early after {status.completed_epochs} of {status.planned_epochs} planned epochs"
    elif status.finished:
        run = "complete run"
    else:
        run = "partial run, best epoch so far"
    new.notes = (f"{LABELS[name]} trained by `cmacf-viz train` on {td['data'].get('samples')} synthetic scenes "
                 f"({run}); weights stored {storage}. Accuracy: top-1, raster IoU, angle < 30 deg.")
    return new


def write_card(card: ModelCard, path: Path) -> None:
    """Validate (accuracy keys) and replace the card atomically."""
    checked = ModelCard.from_dict(card.to_dict(), str(path))
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(checked.to_json(), encoding="utf-8")
    os.replace(tmp, path)


def status_from_card(card: ModelCard) -> RunStatus:
    """The run's completion state as the shipped card recorded it (its run folder is gone)."""
    td = card.training_data
    best = td.get("best_epoch")
    return RunStatus(planned_epochs=td.get("epochs_planned"), final_epochs=None,
                     commands=list(td.get("commands", [])), completed_epochs=int(td.get("epochs_completed_at_ship", 0)),
                     best_epoch=best - 1 if isinstance(best, int) else None, finished=bool(td.get("finished")))


@dataclass
class ShipSource:
    """Where a model's shipped weights come from: the card to ship, the run's state, the storage
    (fp32/fp16), the parameter count and the trainer's own test figures to keep in the card."""

    card: ModelCard
    status: RunStatus
    storage: str
    params: int
    train_metrics: dict[str, Any]


def ship_from_run(name: str, args: argparse.Namespace) -> ShipSource | None:
    """Copy the run's best checkpoint into model/ (unless unchanged). None: the run has none."""
    run_dir = args.train_dir / name
    status = run_status(run_dir)
    out_stem = args.model_dir / name
    with tempfile.TemporaryDirectory() as tmp:
        snap = snapshot(run_dir, name, Path(tmp))
        if snap is None:
            return None
        source_sha = file_sha256(snap.with_suffix(".safetensors"))
        model, card = load_checkpoint(snap)
    params = sum(p.numel() for p in model.parameters())  # before any inference-time BN folding
    shipped_card = out_stem.with_suffix(".json")
    prev = ModelCard.from_json(shipped_card) if shipped_card.is_file() else None
    storage = "fp16" if fp32_bytes(model) > SIZE_LIMIT else "fp32"
    same_source = (prev is not None and prev.extra.get("source_sha256") == source_sha
                   and out_stem.with_suffix(".safetensors").is_file())
    new_card = ship_card(card, name, run_dir, status, storage, source_sha)
    if not same_source or args.force:
        save_checkpoint(model, new_card, out_stem, half=storage == "fp16")
    # The trainer's own test figures (fp32 weights, its process) stay beside the stored weights' ones.
    train_metrics = {"train_run_test_accuracy": card.metrics["accuracy"]} if card.metrics.get("accuracy") else {}
    return ShipSource(new_card, status, storage, params, train_metrics)


def ship_from_model_dir(name: str, args: argparse.Namespace) -> ShipSource | None:
    """Re-ship what model/ already holds when its run folder is gone (runs/ does not outlive a
    machine): the weights and the training record stay as they are, the evaluations and the
    latency are redone. None: nothing shipped either."""
    out_stem = args.model_dir / name
    if not (out_stem.with_suffix(".json").is_file() and out_stem.with_suffix(".safetensors").is_file()):
        return None
    model, card = load_checkpoint(out_stem)
    params = sum(p.numel() for p in model.parameters())
    storage = str(card.extra.get("storage", "fp32"))
    keep = {k: card.metrics[k] for k in ("train_run_test_accuracy",) if k in card.metrics}
    return ShipSource(card, status_from_card(card), storage, params, keep)


def ship_official(name: str, args: argparse.Namespace) -> ShipSource:
    """Convert an official published checkpoint (once) and ship it as it is: fp32, no training."""
    card = convert_official(name, SHARED_DATA / "checkpoints", args.model_dir)
    model, card = load_checkpoint(args.model_dir / name)
    status = RunStatus(finished=True)
    return ShipSource(card, status, "fp32", sum(p.numel() for p in model.parameters()), {})


def ship_model(name: str, args: argparse.Namespace, sets: dict[str, EvalSet | None]) -> Shipped | None:
    source = ship_official(name, args) if name in OFFICIAL else ship_from_run(name, args)
    if source is None:
        source = ship_from_model_dir(name, args)
        if source is None:
            print(f"[{name}] no checkpoint in {rel(args.train_dir / name)} or {rel(args.model_dir)}: not shipped",
                  flush=True)
            return None
        print(f"[{name}] no run in {rel(args.train_dir / name)}: re-evaluating the weights already in "
              f"{rel(args.model_dir)}", flush=True)
    new_card, status, storage = source.card, source.status, source.storage
    out_stem = args.model_dir / name
    shipped_card = out_stem.with_suffix(".json")
    weights = out_stem.with_name(f"{name}.safetensors")
    weights.chmod(0o644)  # the atomic writer's temp file is private; shipped files are for everyone
    file_bytes = weights.stat().st_size
    if file_bytes > SIZE_LIMIT:
        raise RuntimeError(f"{weights}: {file_bytes} bytes > {SIZE_LIMIT}")
    weights_sha = file_sha256(weights)
    predictor = Predictor.load(new_card.model, out_stem)  # the stored weights, as a user gets them
    if name not in OFFICIAL:  # an official model has no split of ours: it gets CMACF-Net's test split
        sets = {**sets, "synthetic-test": test_split(new_card)}
    results: dict[str, EvalResult] = {}
    evaluations: dict[str, Any] = {}
    for key in SETS:
        es = sets.get(key)
        if es is None:
            evaluations[key] = {"accuracy": None, "note": f"not evaluated: {ABSENT.get(key, key)} absent"}
            continue
        t0 = time.perf_counter()
        res = cached_eval(predictor, es, args.cache / name / key,
                          {"weights_sha256": weights_sha, "code_sha256": CODE_SHA, "set": es.doc, "batch": EVAL_BATCH,
                           "threads": EVAL_THREADS, "n": len(es.indices) if es.indices is not None else len(es.dataset)},
                          args.force)
        results[key] = res
        evaluations[key] = eval_entry(res, es)
        print(f"[{name}] {key}: {res.samples} samples, "
              + " ".join(f"{k}={100 * v:.1f}" for k, v in res.accuracy_dict().items())
              + f" ({time.perf_counter() - t0:.1f} s)", flush=True)
    test = results["synthetic-test"]
    metrics = {**new_card.metrics, **source.train_metrics}
    metrics.update({"accuracy": test.accuracy_dict(), "test_samples": test.samples, "iou_mode": "raster",
                    "top_n": 1, "accuracy_data": "synthetic-test: " + sets["synthetic-test"].doc["data"],
                    "evaluations": evaluations, "evaluated_weights_sha256": weights_sha,
                    "evaluated_code_sha256": CODE_SHA})
    new_card.metrics = metrics
    write_card(new_card, shipped_card)
    return Shipped(name, new_card, out_stem, results, source.params, file_bytes, storage, status)


def ship_baseline(args: argparse.Namespace, sets: dict[str, EvalSet | None]) -> dict[str, EvalResult]:
    base = DepthCentreBaseline()
    out = {}
    for key in SETS:
        es = sets.get(key)
        if es is None:
            continue
        res = cached_eval(base, es, args.cache / "depth-centre" / key,
                          {"code_sha256": CODE_SHA, "params": base.params.to_dict(), "set": es.doc,
                           "n": len(es.indices) if es.indices is not None else len(es.dataset)}, args.force)
        out[key] = res
        print(f"[depth-centre] {key}: " + " ".join(f"{k}={100 * v:.1f}" for k, v in res.accuracy_dict().items()),
              flush=True)
    return out


# -- latency ------------------------------------------------------------------------------------
def measure_latency(shipped: list[Shipped], threads: int, rounds: int) -> dict[str, Any]:
    """Batch-1 forward time (the Predictor's own ``timings_ms["forward"]``) on a demo scene, fp32
    and bf16, interleaved round-robin so drift from the shared CPU hits all alike."""
    from cmacf_viz.data.jacquard import JacquardDataset
    from cmacf_viz.data.synth import demo_path

    torch.set_num_threads(threads)
    sample = JacquardDataset(demo_path()).load(0)
    preds = {(s.name, prec): Predictor.load(s.card.model, s.stem, precision=prec, threads=threads)
             for s in shipped for prec in ("fp32", "bf16")}
    base = DepthCentreBaseline()
    times: dict[tuple[str, str], list[float]] = {k: [] for k in preds}
    times[("depth-centre", "fp32")] = []
    for p in preds.values():  # warm-up
        for _ in range(2):
            p.predict(sample, 1)
    load0 = os.getloadavg()[0]
    for _ in range(rounds):
        for k, p in preds.items():
            times[k].append(p.predict(sample, 1).timings_ms["forward"])
        times[("depth-centre", "fp32")].append(base.predict(sample, 1).timings_ms["total"])
    return {"threads": threads, "rounds": rounds, "load_average_start": round(load0, 1),
            "load_average_end": round(os.getloadavg()[0], 1), "cpu": _cpu(), "torch": torch.__version__,
            "date": dt.datetime.now(dt.UTC).strftime("%Y-%m-%d %H:%M UTC"),
            "median_ms": {f"{n}/{prec}": statistics.median(v) for (n, prec), v in times.items()}}


def _cpu() -> str:
    from cmacf_viz.pipeline.train import hardware

    h = hardware()
    return f"{h['cpu']} ({h['cpu_count']} cores)"


# -- docs ---------------------------------------------------------------------------------------
# -- main ---------------------------------------------------------------------------------------
def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--models", default=",".join(MODELS))
    ap.add_argument("--train-dir", type=Path, default=REPO / "runs" / "train")
    ap.add_argument("--model-dir", type=Path, default=REPO / "model")
    ap.add_argument("--cache", type=Path, default=REPO / "runs" / "ship")
    ap.add_argument("--docs", type=Path, default=REPO / "docs" / "models.md")
    ap.add_argument("--img", type=Path, default=REPO / "docs" / "img")
    ap.add_argument("--threads", type=int, default=os.cpu_count() or 1, help="threads for the latency runs")
    ap.add_argument("--rounds", type=int, default=7, help="round-robin latency rounds")
    ap.add_argument("--skip-latency", action="store_true", help="reuse runs/ship/latency.json")
    ap.add_argument("--force", action="store_true", help="rewrite and re-evaluate even unchanged checkpoints")
    args = ap.parse_args(argv)
    names = [n.strip() for n in args.models.split(",") if n.strip()]
    unknown = [n for n in names if n not in MODELS]
    if unknown:
        ap.error(f"unknown models {unknown}; choose from {MODELS}")
    args.model_dir.mkdir(parents=True, exist_ok=True)
    global CODE_SHA
    CODE_SHA = code_sha()
    t0 = time.perf_counter()
    sets: dict[str, EvalSet | None] = {"demo": demo_set(), "jacquard-samples": jacquard_set(),
                                       "synthetic-levers": levers_set()}
    # The official models and the baseline are judged on CMACF-Net's held-out synthetic split.
    cmacf_card = args.model_dir / "cmacf.json"
    sets["synthetic-test"] = test_split(ModelCard.from_json(cmacf_card)) if cmacf_card.is_file() else None
    shipped: list[Shipped] = []
    missing: list[str] = []
    for name in names:
        s = ship_model(name, args, sets)
        (shipped.append(s) if s is not None else missing.append(name))
    if not shipped:
        print("nothing to ship yet", flush=True)
        return 1
    base = ship_baseline(args, sets)
    lat_path = args.cache / "latency.json"
    if args.skip_latency and lat_path.is_file():
        lat = json.loads(lat_path.read_text())
    else:
        lat = measure_latency(shipped, args.threads, args.rounds)
        lat_path.parent.mkdir(parents=True, exist_ok=True)
        lat_path.write_text(json.dumps(lat, indent=1))
    b25 = baseline_at_025(base)
    for s in shipped:  # the quality bars, judged in the card itself (issue: say by how much they miss)
        s.card.metrics["quality_bars"] = card_bars(s, b25)
    for s in shipped:  # latency into the card as well
        s.card.metrics["cpu_latency_ms"] = {"fp32": lat["median_ms"].get(f"{s.name}/fp32"),
                                            "bf16": lat["median_ms"].get(f"{s.name}/bf16"),
                                            "batch": 1, "threads": lat["threads"], "date": lat["date"],
                                            "cpu": lat["cpu"]}
        write_card(s.card, s.stem.with_suffix(".json"))
    if set(names) == set(MODELS):  # the docs describe the full set only
        write_docs(docs_section(shipped, missing, base, lat), args.docs)
        write_plots(shipped, base, args.img)
        write_readme(shipped, missing, base, args.model_dir / "README.md")
    print(docs_section(shipped, missing, base, lat), flush=True)
    print(f"done in {time.perf_counter() - t0:.0f} s", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
