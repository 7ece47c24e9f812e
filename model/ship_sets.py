"""The evaluation sets of model/ship.py and bench/lever_ablation.py, and their cached results."""

from __future__ import annotations

import hashlib
import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch

from cmacf_viz.models.checkpoints import ModelCard
from cmacf_viz.pipeline.evaluate import EvalResult, evaluate

REPO = Path(__file__).resolve().parents[1]
EVAL_BATCH = 8
EVAL_THREADS = 1
#: evaluation sets, in table order: the model's own held-out synthetic split, the all-levers
#: synthetic split (the set on which the depth-centre heuristic is a poor answer), the bundled
#: demo, the real Jacquard samples
SETS = ("synthetic-test", "synthetic-levers", "demo", "jacquard-samples")
#: the all-levers set (model/train.sh, ABLATION=1): `cmacf-viz synth runs/synthJ1000 --scenes 1000
#: --seed 11 --size 240 --clutter 1-3 --label-rule jacquard --camera jacquard --placement touching`
LEVERS_DATA = REPO / "runs" / "synthJ1000"
SHARED_DATA = Path(os.environ.get("CMACF_SHARED_DATA", REPO.parent / "shared" / "data"))


def rel(path: Path | str) -> str:
    p = Path(path).resolve()
    try:
        return p.relative_to(REPO).as_posix()
    except ValueError:
        return os.path.relpath(p, REPO)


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


def jacquard_set(depth: str = "perfect") -> EvalSet | None:
    """The real Jacquard samples, read with their perfect or their (real sensor) stereo depth."""
    from cmacf_viz.data.jacquard import JacquardDataset

    root = SHARED_DATA / "jacquard-samples"
    if not root.is_dir():
        return None
    key = "jacquard-samples" if depth == "perfect" else f"jacquard-samples-{depth}"
    return EvalSet(key, JacquardDataset(root, depth=depth), None, {
        "data": f"../shared/data/jacquard-samples (real Jacquard, {depth} depth; cross-domain)"})


def levers_set(root: Path = LEVERS_DATA) -> EvalSet | None:
    """The all-levers synthetic set's held-out split (image-wise, 10 %, seed 123: the split its
    GG-CNN ablation run tested on); None where the set has not been generated on this machine."""
    from cmacf_viz.data.open import open_dataset
    from cmacf_viz.pipeline.splitting import SplitSpec, select_split

    if not (root / "synth.json").is_file():
        return None
    ds = open_dataset(root)
    spec = SplitSpec(kind="image", test_fraction=0.1, seed=123)
    split = select_split(ds, spec)
    manifest = json.loads((root / "synth.json").read_text())
    return EvalSet("synthetic-levers", ds, split.test, {
        "data": f"{rel(root)} test split (image-wise, 10 %, seed 123; generator seed {manifest.get('seed')}, "
                "Jacquard camera, Jacquard labels, touching clutter)",
        "test_ids_sha256": split.describe()["test_ids_sha256"], "synth": synth_summary(manifest, rel(root))})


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
