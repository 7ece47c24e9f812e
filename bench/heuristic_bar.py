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


def measure(root: str | Path) -> dict[str, object]:
    from cmacf_viz.data.jacquard import JacquardDataset
    from cmacf_viz.pipeline.baseline import DepthCentreBaseline
    from cmacf_viz.pipeline.evaluate import evaluate

    ds = JacquardDataset(root)
    t0 = time.perf_counter()
    res = evaluate(DepthCentreBaseline(), ds)
    recipe = "?"
    manifest = Path(root) / "synth.json"
    if manifest.is_file():
        doc = json.loads(manifest.read_text())
        recipe = str(doc.get("command", "?"))
    return {"root": str(root), "samples": res.samples, "accuracy": res.accuracy_dict(),
            "reasons@0.25": res.reasons(0.25), "command": recipe, "seconds": round(time.perf_counter() - t0, 1)}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("roots", nargs="+", help="Jacquard-format folders")
    ap.add_argument("--json", type=Path, help="also write the figures here")
    args = ap.parse_args(argv)
    rows = []
    print("| data | n | @0.25 | @0.30 | @0.35 | @0.40 | misses @0.25 (reason: count) |")
    print("|---|---|---|---|---|---|---|")
    for root in args.roots:
        r = measure(root)
        rows.append(r)
        acc = r["accuracy"]
        cells = " | ".join(f"{100 * float(v):.1f} %" for v in acc.values())  # type: ignore[union-attr]
        print(f"| {Path(root).name} | {r['samples']} | {cells} | "
              + ", ".join(f"{k}: {v}" for k, v in r["reasons@0.25"].items()) + " |", flush=True)  # type: ignore[union-attr]
    for r in rows:
        print(f"{Path(str(r['root'])).name}: {r['command']}")
    if args.json:
        args.json.write_text(json.dumps(rows, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
