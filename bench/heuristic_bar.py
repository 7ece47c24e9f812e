"""How good an answer the non-learned depth-centre heuristic is on each dataset (issue 13's bar:
at most 60 % at IoU 0.25 on the synthetic test split, so that synthetic numbers mean something).

    nice .venv/bin/python bench/heuristic_bar.py /tmp/lev/base /tmp/lev/combo ... [--json OUT.json]

Runs :class:`~cmacf_viz.pipeline.baseline.DepthCentreBaseline` (its fixed constants, picked on
the synth2000 training split) through :func:`~cmacf_viz.pipeline.evaluate.evaluate` exactly as
``model/ship.py`` does (raster IoU, top-1), on perfect depth, and prints accuracy at every
threshold with the failure reasons at 0.25, one row per dataset. No model, no training.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

GRID = {"margin": (0.0, 0.1, 0.25), "jaw_fraction": (0.3, 0.5, 0.7)}


def measure(root: str | Path, params: Any = None) -> dict[str, Any]:
    from cmacf_viz.data.jacquard import JacquardDataset
    from cmacf_viz.pipeline.baseline import DepthCentreBaseline
    from cmacf_viz.pipeline.evaluate import evaluate

    ds = JacquardDataset(root)
    t0 = time.perf_counter()
    res = evaluate(DepthCentreBaseline(params), ds)
    recipe = "?"
    manifest = Path(root) / "synth.json"
    if manifest.is_file():
        doc = json.loads(manifest.read_text())
        recipe = str(doc.get("command", "?"))
    return {"root": str(root), "params": None if params is None else params.to_dict(),
            "samples": res.samples, "accuracy": res.accuracy_dict(),
            "reasons@0.25": res.reasons(0.25), "command": recipe, "seconds": round(time.perf_counter() - t0, 1)}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("roots", nargs="+", help="Jacquard-format folders")
    ap.add_argument("--json", type=Path, help="also write the figures here")
    ap.add_argument("--retune-on", type=Path, help="a *training* set: pick margin and jaw fraction from a small grid "
                    "on it (best @0.25), then measure every root with those too, so a low score is not an artefact "
                    "of constants picked on the old recipe")
    args = ap.parse_args(argv)
    rows = []
    tuned = None
    if args.retune_on:
        from dataclasses import replace

        from cmacf_viz.pipeline.baseline import DepthCentreParams

        best = (-1.0, DepthCentreParams())
        for m in GRID["margin"]:
            for j in GRID["jaw_fraction"]:
                p = replace(DepthCentreParams(), margin=m, jaw_fraction=j)
                acc = float(measure(args.retune_on, p)["accuracy"]["0.25"])
                print(f"retune on {args.retune_on.name}: margin {m} jaw_fraction {j}: {100 * acc:.1f} %", flush=True)
                best = max(best, (acc, p), key=lambda t: t[0])
        tuned = best[1]
        print(f"retuned: margin {tuned.margin} jaw_fraction {tuned.jaw_fraction} ({100 * best[0]:.1f} % on the training set)")
    print("| data | n | @0.25 | @0.30 | @0.35 | @0.40 | misses @0.25 (reason: count) |")
    print("|---|---|---|---|---|---|---|")
    for root in args.roots:
        r = measure(root)
        rows.append(r)
        acc = r["accuracy"]
        cells = " | ".join(f"{100 * float(v):.1f} %" for v in acc.values())
        print(f"| {Path(root).name} | {r['samples']} | {cells} | "
              + ", ".join(f"{k}: {v}" for k, v in r["reasons@0.25"].items()) + " |", flush=True)
        if tuned is not None:
            t = measure(root, tuned)
            rows.append(t)
            cells = " | ".join(f"{100 * float(v):.1f} %" for v in t["accuracy"].values())
            print(f"| {Path(root).name} (retuned) | {t['samples']} | {cells} | "
                  + ", ".join(f"{k}: {v}" for k, v in t["reasons@0.25"].items()) + " |", flush=True)
    for r in rows:
        print(f"{Path(str(r['root'])).name}: {r['command']}")
    if args.json:
        args.json.write_text(json.dumps(rows, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
