"""Turn the training runs into the shipped checkpoints, their cards and the docs table.

    .venv/bin/python model/ship.py [--models cmacf,ggcnn] [--train-dir runs/train] [--force]

For each of cmacf, grconvnet3, ggcnn, se-resunet, tf-grasp whose run has written a best
checkpoint (``runs/train/<name>/<name>.{safetensors,json}``; a run still training is shipped as
its best epoch so far, and the card says so; a model whose run folder is gone, as runs/ does
not outlive a machine, is re-shipped from the weights and card model/ already holds):

1. write ``model/<name>.safetensors`` (fp16 storage where fp32 would exceed 10 MB) and
   ``model/<name>.json``;
2. evaluate the *stored* weights (top-1, raster IoU, thresholds 0.25/0.30/0.35/0.40, 1 thread,
   batch 8) on the run's held-out synthetic test split, on the bundled demo set (another seed)
   and on the real Jacquard samples in ``../shared/data`` (cross-domain); the card's
   ``metrics.accuracy`` is the synthetic test split, ``metrics.evaluations[set]`` all three;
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

from cmacf_viz.models.checkpoints import ACCURACY_KEYS, ModelCard, load_checkpoint, save_checkpoint  # noqa: E402
from cmacf_viz.pipeline.baseline import DepthCentreBaseline  # noqa: E402
from cmacf_viz.pipeline.evaluate import EvalResult, evaluate  # noqa: E402
from cmacf_viz.pipeline.predictor import Predictor  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
from official import OFFICIAL, convert_official, sha256  # noqa: E402

TRAINED = ("cmacf", "grconvnet3", "ggcnn", "se-resunet", "tf-grasp")
MODELS = (*TRAINED, *OFFICIAL)
LABELS = {"cmacf": "CMACF-Net", "grconvnet3": "GR-ConvNet3", "ggcnn": "GG-CNN", "se-resunet": "SE-ResUNet",
          "tf-grasp": "TF-Grasp", "grconvnet3-cornell": "GR-ConvNet3 (official, Cornell)",
          "ggcnn-cornell": "GG-CNN (official, Cornell)", "ggcnn2-cornell": "GG-CNN2 (official, Cornell)",
          "depth-centre": "depth-centre baseline"}
SIZE_LIMIT = 10_000_000  # bytes: the 10 MB per checkpoint
EVAL_BATCH = 8
EVAL_THREADS = 1
SETS = ("synthetic-test", "demo", "jacquard-samples")
SHARED_DATA = Path(os.environ.get("CMACF_SHARED_DATA", REPO.parent / "shared" / "data"))
MARK_START, MARK_END = "<!-- shipped_models:start -->", "<!-- shipped_models:end -->"
CMACF_BAR, MARGIN_BAR = 0.85, 0.20
CODE_SHA = ""  # set in main()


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


def rel(path: Path | str) -> str:
    p = Path(path).resolve()
    try:
        return p.relative_to(REPO).as_posix()
    except ValueError:
        return os.path.relpath(p, REPO)


def pct(v: float | None) -> str:
    return "–" if v is None else f"{100 * v:.1f}"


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


# -- data sets ----------------------------------------------------------------------------------
@dataclass
class EvalSet:
    key: str
    dataset: Any
    indices: list[int] | None
    doc: dict[str, Any] = field(default_factory=dict)


def synth_summary(manifest: dict[str, Any], path: str) -> dict[str, Any]:
    """The generator manifest without its per-scene list (which is hashed instead)."""
    keep = ("generator", "version", "seed", "scenes", "views", "size", "clutter", "families", "meshes")
    out = {k: manifest.get(k) for k in keep}
    out["command"] = str(manifest.get("command", "")).replace(" OUT ", f" {path} ")
    scenes = manifest.get("scene_list") or []
    out["scene_list_sha256"] = hashlib.sha256(json.dumps(scenes, sort_keys=True).encode()).hexdigest()[:16]
    out["grasps_per_view"] = manifest.get("grasps_per_view")
    return out


def test_split(card: ModelCard) -> EvalSet:
    """The run's held-out test split, rebuilt from the card and checked against its id hash."""
    from cmacf_viz.data.open import open_dataset
    from cmacf_viz.pipeline.splitting import SplitSpec, select_split

    td = card.training_data
    data_path = Path(td["data"]["path"])
    if not data_path.is_absolute():
        data_path = REPO / data_path
    ds = open_dataset(data_path)
    sp = td["split"]
    spec = SplitSpec(kind=sp["kind"], test_fraction=sp["test_fraction"], folds=sp.get("folds"),
                     fold=sp.get("fold"), seed=sp["seed"])
    split = select_split(ds, spec)
    got = split.describe()["test_ids_sha256"]
    if got != sp["test_ids_sha256"]:
        raise RuntimeError(f"{data_path}: test split {got} differs from the card's {sp['test_ids_sha256']}")
    synth = td["data"].get("synth", {})
    return EvalSet("synthetic-test", ds, split.test, {
        "data": f"{rel(data_path)} test split ({spec.kind}-wise, {spec.test_fraction:.0%}, seed {spec.seed}; "
                f"generator seed {synth.get('seed')})",
        "test_ids_sha256": got})


def demo_set() -> EvalSet:
    from cmacf_viz.data.jacquard import JacquardDataset
    from cmacf_viz.data.synth import demo_path

    root = demo_path()
    seed = json.loads((root / "synth.json").read_text())["seed"]
    return EvalSet("demo", JacquardDataset(root), None, {"data": f"cmacf_viz/demo (seed {seed})"})


def jacquard_set() -> EvalSet | None:
    from cmacf_viz.data.jacquard import JacquardDataset

    root = SHARED_DATA / "jacquard-samples"
    if not root.is_dir():
        return None
    return EvalSet("jacquard-samples", JacquardDataset(root), None, {
        "data": "../shared/data/jacquard-samples (real Jacquard, perfect depth; cross-domain)"})


# -- evaluation with a cache --------------------------------------------------------------------
def cached_eval(predictor: Any, es: EvalSet, cache: Path, key: dict[str, Any], force: bool) -> EvalResult:
    """Evaluate, or read back the result of the same weights/settings from ``cache``."""
    from cmacf_viz.pipeline.report import load_result, write_per_sample_csv, write_summary

    stamp = cache / "key.json"
    if not force and stamp.is_file() and json.loads(stamp.read_text()) == key and (cache / "per_sample.csv").is_file():
        return load_result(cache)
    torch.set_num_threads(EVAL_THREADS)
    res = evaluate(predictor, es.dataset, es.indices, iou_mode="raster", top_n=1, batch_size=EVAL_BATCH)
    if res.extra.get("skipped"):
        raise RuntimeError(f"{es.key}: samples skipped during evaluation: {res.extra['skipped']}")
    write_summary(res, cache)
    write_per_sample_csv(res, cache / "per_sample.csv")
    stamp.write_text(json.dumps(key, indent=1))
    return res


def eval_entry(res: EvalResult, es: EvalSet) -> dict[str, Any]:
    return {"accuracy": res.accuracy_dict(), "samples": res.samples, **es.doc, "iou_mode": res.iou_mode,
            "top_n": res.top_n, "batch_size": EVAL_BATCH, "threads": EVAL_THREADS}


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
        source_sha = sha256(snap.with_suffix(".safetensors"))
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
    weights_sha = sha256(weights)
    predictor = Predictor.load(new_card.model, out_stem)  # the stored weights, as a user gets them
    if name not in OFFICIAL:  # an official model has no split of ours: it gets CMACF-Net's test split
        sets = {**sets, "synthetic-test": test_split(new_card)}
    results: dict[str, EvalResult] = {}
    evaluations: dict[str, Any] = {}
    for key in SETS:
        es = sets.get(key)
        if es is None:
            evaluations[key] = {"accuracy": None, "note": f"not evaluated: {SHARED_DATA / key} absent"}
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
def _acc_cell(res: EvalResult | None) -> str:
    if res is None:
        return "–"
    a = res.accuracy_dict()
    return " / ".join(pct(a[k]) for k in ACCURACY_KEYS)


def docs_section(shipped: list[Shipped], missing: list[str], base: dict[str, EvalResult],
                 lat: dict[str, Any]) -> str:
    ms = lat.get("median_ms", {})
    lines = [MARK_START,
             "Run `.venv/bin/python model/ship.py` to regenerate. "
             f"Written by `model/ship.py` on {dt.datetime.now(dt.UTC).strftime('%Y-%m-%d %H:%M UTC')}. "
             "Accuracy: top-1 grasp, raster IoU (GR-ConvNet's), angle < 30°, at Jaccard thresholds "
             "0.25 / 0.30 / 0.35 / 0.40, in %, of the *stored* weights. Sets: **synthetic test** = the "
             "held-out 10 % image-wise split (seed 123) of the 2,000 training scenes (generator seed 1); "
             "**demo** = the bundled 40-scene set (generator seed 2024); **real** = the "
             f"{len(base['jacquard-samples'].rows) if 'jacquard-samples' in base else 0} real Jacquard scenes "
             "in `../shared/data/jacquard-samples` (cross-domain: nothing real was trained on).", ""]
    lines += ["| model | params | input | weights | file | training | CPU fp32 ms | CPU bf16 ms |",
              "|---|---:|---|---|---:|---|---:|---:|"]
    for s in shipped:
        td = s.card.training_data
        if s.name in OFFICIAL:
            lines.append(f"| {s.name} | {s.params:,} | {s.card.input_size}² {s.card.modality} | {s.storage} | "
                         f"{s.file_bytes / 1e6:.2f} MB | official weights, Cornell (not trained by us) | "
                         f"{ms.get(f'{s.name}/fp32', float('nan')):.0f} | {ms.get(f'{s.name}/bf16', float('nan')):.0f} |")
            continue
        train = (f"{td['epochs_completed_at_ship']} of {td['epochs_planned']} planned ep (best {td['best_epoch']}), "
                 f"{td['time_s'] / 3600:.1f} h"
                 + (" (stopped early)" if td.get("stopped_early") else "")
                 + ("" if s.status.finished else " **(partial)**"))
        lines.append(f"| {s.name} | {s.params:,} | {s.card.input_size}² {s.card.modality} | {s.storage} | "
                     f"{s.file_bytes / 1e6:.2f} MB | {train} | {ms.get(f'{s.name}/fp32', float('nan')):.0f} | "
                     f"{ms.get(f'{s.name}/bf16', float('nan')):.0f} |")
    if "depth-centre/fp32" in ms:
        lines.append(f"| depth-centre (baseline) | 0 | full image, depth | – | – | none (numpy) | "
                     f"{ms['depth-centre/fp32']:.0f} (whole predict) | – |")
    for n in missing:
        lines.append(f"| {n} | – | – | – | – | no checkpoint yet: not shipped | – | – |")
    lines += ["", f"Latency: Predictor forward timing, batch 1, one demo scene at each model's input size, "
                  f"median of {lat.get('rounds')} round-robin rounds, {lat.get('threads')} threads "
                  f"(OMP_WAIT_POLICY=PASSIVE), {lat.get('cpu')}, torch {lat.get('torch')}, "
                  f"{lat.get('date')}, load average {lat.get('load_average_start')} → "
                  f"{lat.get('load_average_end')} (trainings and other users share the CPU: absolute times "
                  "drift, compare within the column).", ""]
    n = {k: (r.samples if r else 0) for k, r in base.items()}
    lines += [f"| model | synthetic test (n={n.get('synthetic-test', 0)}) | demo (n={n.get('demo', 0)}) | "
              f"real Jacquard (n={n.get('jacquard-samples', 0)}) | margin over baseline @0.25 (test / demo / real) |",
              "|---|---|---|---|---|"]
    b25 = baseline_at_025(base)
    for s in shipped:
        margin = " / ".join(
            (f"{100 * (s.results[k].accuracy_dict()['0.25'] - b25[k]):+.1f}" if k in s.results and k in b25 else "–")
            for k in SETS)
        lines.append(f"| {s.name}{'' if s.status.finished else ' (partial)'} | {_acc_cell(s.results.get('synthetic-test'))} | "
                     f"{_acc_cell(s.results.get('demo'))} | {_acc_cell(s.results.get('jacquard-samples'))} | {margin} |")
    lines.append(f"| depth-centre (baseline) | {_acc_cell(base.get('synthetic-test'))} | {_acc_cell(base.get('demo'))} | "
                 f"{_acc_cell(base.get('jacquard-samples'))} | – |")
    bp = DepthCentreBaseline().params
    lines += ["", *bars(shipped, missing, b25), "",
              f"The baseline (`cmacf_viz/pipeline/baseline.py`, `depth-centre`) uses no learning: it fits the "
              "table plane to the depth image, takes the largest object blob, and closes the jaws across its "
              f"minor principal axis at its centroid (opening = extent × {1 + bp.margin:g} + {bp.margin_px:g} px, "
              f"jaw = {bp.jaw_fraction:g} × opening; these constants were chosen on 116 scenes of the *training* "
              "split). On these scenes, one to three primitives or tools on a plain table, that is a strong "
              "guess.", "",
              "![accuracy vs threshold, synthetic test split](img/models-accuracy.png)", "",
              "Same curves on the demo set: [img/models-accuracy-demo.png](img/models-accuracy-demo.png); "
              "on the real Jacquard samples: [img/models-accuracy-real.png](img/models-accuracy-real.png).",
              MARK_END]
    return "\n".join(lines)


def bars(shipped: list[Shipped], missing: list[str], b25: dict[str, float]) -> list[str]:
    out = ["Quality bars (synthetic test split, IoU > 0.25):", ""]
    by = {s.name: s for s in shipped}
    if "cmacf" in by:
        a = by["cmacf"].results["synthetic-test"].accuracy_dict()["0.25"]
        out.append(f"- CMACF-Net ≥ 85 %: {pct(a)} % → **{'holds' if a >= CMACF_BAR else f'misses by {100 * (CMACF_BAR - a):.1f} points'}**"
                   + ("" if by["cmacf"].status.finished else " (partial run)"))
    else:
        out.append("- CMACF-Net ≥ 85 %: not shipped yet")
    if "synthetic-test" in b25:
        need = b25["synthetic-test"] + MARGIN_BAR
        for s in shipped:
            a = s.results["synthetic-test"].accuracy_dict()["0.25"]
            verdict = "holds" if a >= need - 1e-9 else f"misses by {100 * (need - a):.1f} points"
            out.append(f"- {s.name} ≥ baseline + 20 = {100 * need:.1f} %: {pct(a)} % → **{verdict}**")
    out += [f"- {n}: no checkpoint, not judged" for n in missing]
    return out


def baseline_at_025(base: dict[str, EvalResult]) -> dict[str, float]:
    """The baseline's accuracy at IoU 0.25 per evaluation set (what both bars are judged on)."""
    return {k: r.accuracy_dict()["0.25"] for k, r in base.items()}


def card_bars(s: Shipped, b25: dict[str, float]) -> dict[str, object]:
    """The two quality bars on the synthetic test split at IoU 0.25, as the card states them."""
    a = s.results["synthetic-test"].accuracy_dict()["0.25"]
    out: dict[str, object] = {"split": "synthetic-test", "threshold": "0.25", "accuracy": a}
    if s.name == "cmacf":
        out["cmacf_bar"] = {"needed": CMACF_BAR, "holds": a >= CMACF_BAR,
                            "miss_points": round(max(0.0, 100 * (CMACF_BAR - a)), 1)}
    if "synthetic-test" in b25:
        need = b25["synthetic-test"] + MARGIN_BAR
        out["baseline_bar"] = {"baseline": "depth-centre", "baseline_accuracy": b25["synthetic-test"],
                               "needed": round(need, 4), "holds": a >= need - 1e-9,
                               "miss_points": round(max(0.0, 100 * (need - a)), 1)}
    return out


def write_docs(section: str, path: Path) -> None:
    text = path.read_text() if path.is_file() else "# Model zoo\n"
    if MARK_START in text and MARK_END in text:
        pre, rest = text.split(MARK_START, 1)
        _, post = rest.split(MARK_END, 1)
        text = pre + section + post
    else:
        text = text.rstrip("\n") + "\n\n## Shipped models\n\n" + section + "\n"
    path.write_text(text)


def write_plots(shipped: list[Shipped], base: dict[str, EvalResult], img: Path) -> None:
    from cmacf_viz.pipeline.plots import plot_accuracy_vs_threshold

    for key, fname, title in (("synthetic-test", "models-accuracy.png", "Shipped models, synthetic test split"),
                              ("demo", "models-accuracy-demo.png", "Shipped models, bundled demo set"),
                              ("jacquard-samples", "models-accuracy-real.png", "Shipped models, real Jacquard samples")):
        res = {LABELS[s.name] + ("" if s.status.finished else " (partial)"): s.results[key]
               for s in shipped if key in s.results}
        if key in base:
            res[LABELS["depth-centre"]] = base[key]
        if res:
            plot_accuracy_vs_threshold(res, img / fname, title=title)


README_HEAD = """# Shipped checkpoints

One checkpoint per model, in our format: `<name>.safetensors` (weights only: loading never
unpickles) + `<name>.json` (the model card: architecture config, input size and preprocessing,
normalisation, how it was trained, accuracies). `Predictor.load("<name>")` (and `cmacf-viz serve`
/ `predict` / `eval` without `--checkpoint`) picks them up from here.

How they were made (all on this repository's CPU machine, nothing downloaded):

1. data: `cmacf-viz synth runs/synth2000 --scenes 2000 --seed 1 --size 240 --clutter 1-3`
   (generator `cmacf_viz.data.synth`, version and per-scene list hash in each card);
2. training: `model/train.sh` (the exact `cmacf-viz train` command line of each model is in its
   card under `training_data.command`): image-wise split 80 / 10 / 10 % (train / val / test,
   seed 123), Adam 1e-3, Smooth-L1 on the four maps, best epoch by validation accuracy at 0.25;
   reduced sizes for this CPU: 112-224 px inputs, SE-ResUNet `base_width=16`, TF-Grasp
   `embed_dim=32`;
3. shipping: `.venv/bin/python model/ship.py` copies each run's best checkpoint here (fp16
   storage where fp32 would exceed 10 MB), evaluates the stored weights on the synthetic test
   split, the bundled demo set and the real Jacquard samples, and writes the cards' `metrics`
   (`accuracy` = synthetic test, keyed "0.25" / "0.30" / "0.35" / "0.40"; `evaluations` per set),
   docs/models.md's "Shipped models" table and this file's table.

`tests/models/test_shipped.py` checks each file (≤ 10 MB, safetensors, card keys) and that the
weights reproduce their card's demo accuracy.
"""


def write_readme(shipped: list[Shipped], missing: list[str], base: dict[str, EvalResult], path: Path) -> None:
    lines = [README_HEAD, "| file | model | weights | size | training state | test @0.25 | demo @0.25 | real @0.25 |",
             "|---|---|---|---:|---|---:|---:|---:|"]
    for s in shipped:
        ev = s.card.metrics["evaluations"]
        a = [ev.get(k, {}).get("accuracy") for k in SETS]
        td = s.card.training_data
        if s.name in OFFICIAL:
            lines.append(f"| `{s.name}.safetensors` | {LABELS[s.name]} | {s.storage} | {s.file_bytes / 1e6:.2f} MB | "
                         "as published, see NOTICE | " + " | ".join(pct(x["0.25"]) if x else "–" for x in a) + " |")
            continue
        state = (f"{'stopped early' if td.get('stopped_early') else 'complete'}: {td['epochs_completed_at_ship']} "
                 f"of {td['epochs_planned']} planned epochs, best epoch {td['best_epoch']}" if s.status.finished else
                 f"**partial**: best after epoch {td['epochs_at_checkpoint']} of {td['epochs_planned']}")
        lines.append(f"| `{s.name}.safetensors` | {LABELS[s.name]} | {s.storage} | {s.file_bytes / 1e6:.2f} MB | {state} | "
                     + " | ".join(pct(x["0.25"]) if x else "–" for x in a) + " |")
    lines += [f"| – | {LABELS[n]} | – | – | not trained yet: no checkpoint | – | – | – |" for n in missing]
    lines.append("| – | depth-centre baseline (`cmacf_viz/pipeline/baseline.py`, no weights) | – | – | not learned | "
                 + " | ".join(pct(base[k].accuracy_dict()["0.25"]) if k in base else "–" for k in SETS) + " |")
    path.write_text("\n".join(lines) + "\n\nFull table, latency and plots: docs/models.md, \"Shipped models\".\n")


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
    sets: dict[str, EvalSet | None] = {"demo": demo_set(), "jacquard-samples": jacquard_set()}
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
