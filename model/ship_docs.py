"""What model/ship.py writes for people: docs/models.md's section, its plots, model/README.md."""

from __future__ import annotations

import datetime as dt
from pathlib import Path
from typing import TYPE_CHECKING, Any

from official import OFFICIAL
from ship_sets import SETS

from cmacf_viz.models.checkpoints import ACCURACY_KEYS
from cmacf_viz.pipeline.baseline import DepthCentreBaseline
from cmacf_viz.pipeline.evaluate import EvalResult

if TYPE_CHECKING:
    from ship import Shipped

LABELS = {"cmacf": "CMACF-Net", "grconvnet3": "GR-ConvNet3", "ggcnn": "GG-CNN", "se-resunet": "SE-ResUNet",
          "tf-grasp": "TF-Grasp", "grconvnet3-cornell": "GR-ConvNet3 (official, Cornell)",
          "ggcnn-cornell": "GG-CNN (official, Cornell)", "ggcnn2-cornell": "GG-CNN2 (official, Cornell)",
          "depth-centre": "depth-centre baseline"}
MARK_START, MARK_END = "<!-- shipped_models:start -->", "<!-- shipped_models:end -->"
CMACF_BAR, MARGIN_BAR = 0.85, 0.20
TITLES = {"synthetic-test": "synthetic test", "synthetic-levers": "all-levers synthetic", "demo": "demo",
          "jacquard-samples": "real Jacquard"}
SHORT = {"synthetic-test": "test", "synthetic-levers": "levers", "demo": "demo", "jacquard-samples": "real"}


def pct(v: float | None) -> str:
    return "–" if v is None else f"{100 * v:.1f}"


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
             "**all-levers synthetic** = the held-out 10 % of the 1,000-scene set made with every synthetic-data "
             "lever of docs/data.md (Jacquard camera, Jacquard label rule, touching clutter; generator seed 11), "
             "the synthetic set on which the depth-centre heuristic is a poor answer; "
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
    lines += ["| model | " + " | ".join(f"{TITLES[k]} (n={n.get(k, 0)})" for k in SETS)
              + " | margin over baseline @0.25 (" + " / ".join(SHORT[k] for k in SETS) + ") |",
              "|---|" + "---|" * (len(SETS) + 1)]
    b25 = baseline_at_025(base)
    for s in shipped:
        margin = " / ".join(
            (f"{100 * (s.results[k].accuracy_dict()['0.25'] - b25[k]):+.1f}" if k in s.results and k in b25 else "–")
            for k in SETS)
        lines.append(f"| {s.name}{'' if s.status.finished else ' (partial)'} | "
                     + " | ".join(_acc_cell(s.results.get(k)) for k in SETS) + f" | {margin} |")
    lines.append("| depth-centre (baseline) | " + " | ".join(_acc_cell(base.get(k)) for k in SETS) + " | – |")
    bp = DepthCentreBaseline().params
    lines += ["", *bars(shipped, missing, b25), "",
              f"The baseline (`cmacf_viz/pipeline/baseline.py`, `depth-centre`) uses no learning: it fits the "
              "table plane to the depth image, takes the largest object blob, and closes the jaws across its "
              f"minor principal axis at its centroid (opening = extent × {1 + bp.margin:g} + {bp.margin_px:g} px, "
              f"jaw = {bp.jaw_fraction:g} × opening; these constants were chosen on 116 scenes of the *training* "
              "split). On these scenes, one to three primitives or tools on a plain table, that is a strong "
              "guess.", "",
              "![accuracy vs threshold, synthetic test split](img/models-accuracy.png)", "",
              "Same curves on the all-levers synthetic split: [img/models-accuracy-levers.png]"
              "(img/models-accuracy-levers.png); on the demo set: [img/models-accuracy-demo.png]"
              "(img/models-accuracy-demo.png); on the real Jacquard samples: [img/models-accuracy-real.png]"
              "(img/models-accuracy-real.png).",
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
                              ("synthetic-levers", "models-accuracy-levers.png",
                               "Shipped models, all-levers synthetic split"),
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
   split, the all-levers synthetic split (`runs/synthJ1000`, where generated), the bundled demo
   set and the real Jacquard samples, and writes the cards' `metrics`
   (`accuracy` = synthetic test, keyed "0.25" / "0.30" / "0.35" / "0.40"; `evaluations` per set),
   docs/models.md's "Shipped models" table and this file's table.

`tests/models/test_shipped.py` checks each file (≤ 10 MB, safetensors, card keys) and that the
weights reproduce their card's demo accuracy.
"""


def write_readme(shipped: list[Shipped], missing: list[str], base: dict[str, EvalResult], path: Path) -> None:
    lines = [README_HEAD, "| file | model | weights | size | training state | "
             + " | ".join(f"{SHORT[k]} @0.25" for k in SETS) + " |", "|---|---|---|---:|---|" + "---:|" * len(SETS)]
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
    lines += [f"| – | {LABELS[n]} | – | – | not trained yet: no checkpoint | " + " | ".join("–" for _ in SETS) + " |"
              for n in missing]
    lines.append("| – | depth-centre baseline (`cmacf_viz/pipeline/baseline.py`, no weights) | – | – | not learned | "
                 + " | ".join(pct(base[k].accuracy_dict()["0.25"]) if k in base else "–" for k in SETS) + " |")
    path.write_text("\n".join(lines) + "\n\nFull table, latency and plots: docs/models.md, \"Shipped models\".\n")
