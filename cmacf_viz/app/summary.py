"""Text the GUI shows beside the images: metrics, latencies, the sample list (pure strings).

Kept apart from the viser adapter so tests can check the numbers without a browser.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import numpy as np

from cmacf_viz.core.metric import ImageVerdict, reason_text
from cmacf_viz.core.prediction import Prediction


def _fmt_ms(v: float | None) -> str:
    return "–" if v is None or not math.isfinite(v) else f"{v:.0f}"


def metrics_markdown(verdicts: Mapping[str, ImageVerdict | str | None], models: Sequence[str],
                     threshold: float | None = None) -> str:
    """Per-model table: success at each Jaccard threshold, best IoU, angle error, reason (at
    ``threshold``, the one the panels' marks use, in bold; default the first), in the words of
    :data:`~cmacf_viz.core.metric.REASON_TEXT`.

    A value that is a string is an error message (model failed); None means not computed yet."""
    ths: tuple[float, ...] = ()
    for v in verdicts.values():
        if isinstance(v, ImageVerdict):
            ths = v.thresholds
            break
    if not ths:
        ths = (0.25, 0.30, 0.35, 0.40)
    col = 0 if threshold is None else min(range(len(ths)), key=lambda j: abs(ths[j] - threshold))
    head = ("| model | " + " | ".join(f"**@{t:.2f}**" if j == col else f"@{t:.2f}" for j, t in enumerate(ths))
            + " | best IoU | Δθ | reason |")
    sep = "|---" * (len(ths) + 4) + "|"
    rows = [head, sep]
    for m in models:
        v = verdicts.get(m)
        if isinstance(v, ImageVerdict):
            marks = " | ".join("✓" if s else "✗" for s in v.success)
            ang = "–" if not math.isfinite(v.angle_error) else f"{np.rad2deg(v.angle_error):.0f}°"
            rows.append(f"| {m} | {marks} | {v.best_iou:.2f} | {ang} | {reason_text(v.reasons[col])} |")
        elif isinstance(v, str):
            rows.append(f"| {m} | " + " | ".join("!" for _ in ths) + f" | – | – | error: {v[:60]} |")
        else:
            rows.append(f"| {m} | " + " | ".join("…" for _ in ths) + " | – | – | computing |")
    return "\n".join(rows)


def latency_markdown(load_ms: float | None, draw_ms: float | None,
                     predictions: Mapping[str, Prediction], queue_ms: Mapping[str, float],
                     models: Sequence[str]) -> str:
    """Per-stage latency: load and draw for the sample, queue/preprocess/forward/decode per model."""
    rows = [f"load {_fmt_ms(load_ms)} ms · draw {_fmt_ms(draw_ms)} ms", "",
            "| model | queue | pre | forward | decode | total |", "|---|---|---|---|---|---|"]
    for m in models:
        p = predictions.get(m)
        t = p.timings_ms if p is not None else {}
        rows.append(f"| {m} | {_fmt_ms(queue_ms.get(m))} | {_fmt_ms(t.get('preprocess'))} | "
                    f"{_fmt_ms(t.get('forward'))} | {_fmt_ms(t.get('decode'))} | {_fmt_ms(t.get('total'))} |")
    return "\n".join(rows) + "\n\n(ms; queue = wait for the worker)"


def samples_markdown(order: Sequence[int], position: int, ids: Sequence[str], models: Sequence[str],
                     best_iou: Mapping[tuple[str, str], float], errors: Mapping[str, str],
                     window: int = 10) -> str:
    """A window of the (filtered, sorted) sample list around ``position`` with each model's best
    IoU once computed; the current sample in bold, samples that failed to load marked."""
    if not order:
        return "_no samples_"
    lo = max(0, min(position - window // 2, len(order) - window))
    hi = min(len(order), lo + window)
    head = "| # | id | " + " | ".join(models) + " |"
    rows = [head, "|---" * (len(models) + 2) + "|"]
    for pos in range(lo, hi):
        i = order[pos]
        sid = ids[i]
        short = sid if len(sid) <= 22 else "…" + sid[-21:]
        cells = []
        for m in models:
            v = best_iou.get((sid, m))
            cells.append("·" if v is None else f"{v:.2f}")
        name = f"**{short}**" if pos == position else short
        if sid in errors:
            name += " ⚠"
        rows.append(f"| {i} | {name} | " + " | ".join(cells) + " |")
    return "\n".join(rows) + f"\n\n{position + 1} of {len(order)} shown · best IoU per model"


def warnings_note(warnings: Sequence[str], limit: int = 3) -> str:
    """The sample's first warnings for the status line (each names file and line: a label line
    that does not parse, a NaN rectangle, a decoder warning), and how many more there are."""
    shown = list(warnings[:limit])
    if len(warnings) > limit:
        shown.append(f"… and {len(warnings) - limit} more warnings")
    return "\n\n".join(shown)


def status_markdown(index: int, total: int, sample_id: str, ready: int, n_models: int,
                    note: str = "") -> str:
    """The line tests and the benchmark wait for: it is updated only after the scene messages
    for the overlays it counts have been sent (see ``ClientSession._publish_status``)."""
    state = "ready" if ready == n_models else "computing"
    text = f"**{index + 1}/{total}** `{sample_id}` · overlays {ready}/{n_models} {state}"
    return text + (f"\n\n{note}" if note else "")


def grasp_markdown(source: str, index: int, grasp: np.ndarray, score: float | None,
                   centre_m: np.ndarray | None, opening_m: float | None, filled: bool) -> str:
    """The selected rectangle in pixels and its gripper pose in metres (camera frame)."""
    x, y, a, o, j = (float(v) for v in grasp[:5])
    lines = [f"**{source} #{index + 1}**" + (f" score {score:.2f}" if score is not None else ""),
             f"centre ({x:.1f}, {y:.1f}) px · angle {np.rad2deg(a):.1f}° · opening {o:.1f} px · jaw {j:.1f} px"]
    if centre_m is not None and opening_m is not None:
        lines.append(f"3D centre ({centre_m[0]:.3f}, {centre_m[1]:.3f}, {centre_m[2]:.3f}) m · "
                     f"opening {opening_m * 100:.1f} cm" + (" · no depth under centre (filled)" if filled else ""))
    return "\n\n".join(lines)
