"""Synthetic-data levers, one at a time (issue 13): the same network and budget trained on sets
that differ by one generator option, each evaluated on the same test sets, printed side by side.

Each run is a ``cmacf-viz train`` folder (``<run>/<name>.safetensors`` + card); the data it was
trained on is read from its card. Every model is evaluated on:

* ``own test``: the held-out 10 % of its own set (image-wise, seed 123), i.e. its own recipe;
* ``today test`` / ``levers test``: the held-out splits of the first and second ``--reference``
  runs' sets (so every row is also scored on today's recipe and on all levers at once);
* ``demo``: the bundled 40 scenes; ``real``: the 13 real Jacquard samples (evaluation only:
  nothing here chose a lever, a range or a checkpoint by them; the runs stop by epochs, and
  each keeps its best *synthetic validation* epoch); ``real stereo``: the same 13 scenes read
  with their stereo depth (Jacquard's simulated sensor, with its holes) instead of the perfect one.

The depth-centre heuristic is scored on the same sets (its row shows how hard each set is).
± is the binomial standard error of the @0.25 figure.

    .venv/bin/python bench/lever_ablation.py runs/ablation/D runs/ablation/J runs/ablation/C ...
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path
from typing import Any

import torch

REPO = Path(__file__).resolve().parents[1]
SHARED = REPO.parent / "shared" / "data" / "jacquard-samples"
sys.path.insert(0, str(REPO / "model"))

from ship_sets import demo_set, jacquard_set, test_split  # noqa: E402

from cmacf_viz.models.checkpoints import ModelCard  # noqa: E402
from cmacf_viz.pipeline.baseline import DepthCentreBaseline  # noqa: E402
from cmacf_viz.pipeline.evaluate import evaluate  # noqa: E402
from cmacf_viz.pipeline.predictor import Predictor  # noqa: E402


def recipe_of(card: ModelCard) -> str:
    """The generator options the run's training set differs by (from its synth manifest)."""
    data = Path(card.training_data["data"]["path"])
    manifest = json.loads(((data if data.is_absolute() else REPO / data) / "synth.json").read_text())
    rec = manifest.get("recipe") or {}
    on = [f"{k} {v}" for k, v in sorted(rec.items()) if v not in (None, "default", "apart")]
    families = manifest.get("families") or []
    if manifest.get("meshes") and families:
        share = families.count("user") / len(families)
        on.append(f"{100 * share:.0f} % meshes from {Path(manifest['meshes']).name}")
    stereo = (card.training_data or {}).get("stereo_share")
    if stereo:
        on.append(f"{100 * stereo:.0f} % stereo depth")
    return ", ".join(on) or "today's recipe"


def run_info(run: Path) -> dict[str, Any]:
    epochs = [json.loads(line) for line in (run / "metrics.jsonl").read_text().splitlines()
              if line.startswith('{"kind": "epoch"')]
    best = [e for e in epochs if e.get("best")]
    return {"epochs": len(epochs), "best_epoch": best[-1]["epoch"] + 1 if best else None,
            "train_s": sum(e["epoch_s"] for e in epochs), "best_val": best[-1]["val_acc_0.25"] if best else None}


def checkpoint_in(run: Path) -> Path:
    """The stem of the one checkpoint (``<stem>.safetensors`` + card) a train folder holds."""
    stems = [w.with_suffix("") for w in sorted(run.glob("*.safetensors")) if w.stem != "last_state"
             and w.with_suffix(".json").is_file()]
    if len(stems) != 1:
        raise SystemExit(f"{run}: expected one checkpoint, found {[s.name for s in stems]}; pass --name")
    return stems[0]


def pct_se(acc: float, n: int) -> str:
    return f"{100 * acc:.1f} ± {100 * math.sqrt(max(acc * (1 - acc), 1e-12) / max(n, 1)):.1f}"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("runs", nargs="+", type=Path, help="train output folders (the first two are the references)")
    ap.add_argument("--name", help="checkpoint stem in each run folder (default: the one card there)")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--json", type=Path, help="also write the figures here")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)

    stems = {run: run / args.name if args.name else checkpoint_in(run) for run in args.runs}
    cards = {run: ModelCard.from_json(stems[run].with_suffix(".json")) for run in args.runs}
    refs = [test_split(cards[r]) for r in args.runs[:2]]
    shared_sets = {"today test": refs[0], "levers test": refs[1] if len(refs) > 1 else None,
                   "demo": demo_set(), "real": jacquard_set(), "real stereo": jacquard_set("stereo")}
    columns = ["own test", *[k for k, v in shared_sets.items() if v is not None]]

    def score(model: Any, sets: dict[str, Any]) -> dict[str, dict[str, Any]]:
        out = {}
        for key, es in sets.items():
            if es is None:
                continue
            res = evaluate(model, es.dataset, es.indices, iou_mode="raster", top_n=1, batch_size=8)
            out[key] = {"acc": res.accuracy_dict(), "n": res.samples}
        return out

    rows: list[dict[str, Any]] = []
    t0 = time.perf_counter()
    for run in args.runs:
        predictor = Predictor.load(cards[run].model, stems[run])
        figures = score(predictor, {"own test": test_split(cards[run]), **shared_sets})
        rows.append({"run": str(run), "model": cards[run].model, "recipe": recipe_of(cards[run]),
                     "size": cards[run].input_size, "init": (cards[run].training_data or {}).get("init"),
                     **run_info(run), "figures": figures})
        print(f"[{run}] " + "  ".join(f"{k}={100 * v['acc']['0.25']:.1f}" for k, v in figures.items()), flush=True)
    heuristic = score(DepthCentreBaseline(), {"own test": None, **shared_sets})

    print("\ntop-1 grasp, raster IoU, angle < 30°; accuracy @0.25 in % ± s.e. "
          f"(evaluated in {time.perf_counter() - t0:.0f} s, {args.threads} thread)\n")
    print("| model | trained on | input | epochs (best) | train min | " + " | ".join(columns) + " |")
    print("|---|---|---:|---:|---:|" + "---:|" * len(columns))
    for r in rows:
        cells = [pct_se(r["figures"][c]["acc"]["0.25"], r["figures"][c]["n"]) if c in r["figures"] else "—"
                 for c in columns]
        start = f" + {r['init']['epochs']} before" if r.get("init") else ""
        print(f"| {r['model']} | {r['recipe']} | {r['size']} | {r['epochs']}{start} ({r['best_epoch']}) | "
              f"{r['train_s'] / 60:.0f} | " + " | ".join(cells) + " |")
    cells = [pct_se(heuristic[c]["acc"]["0.25"], heuristic[c]["n"]) if c in heuristic else "—" for c in columns]
    print("| depth-centre heuristic | (no training) | — | — | — | " + " | ".join(cells) + " |")
    if args.json:
        args.json.write_text(json.dumps({"rows": rows, "heuristic": heuristic}, indent=1))


if __name__ == "__main__":
    main()
