"""Accuracy-vs-Jaccard-threshold plots (matplotlib, Agg backend: no display needed)."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

from cmacf_viz.pipeline.evaluate import EvalResult


def plot_accuracy_vs_threshold(results: Mapping[str, EvalResult], path: str | Path,
                               title: str | None = None) -> Path:
    """One curve per labelled result (a run, or several models side by side), the four
    reported thresholds marked."""
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    many = len(results) > 3  # a legend inside would cover the curves: put it beside the axes
    fig, ax = plt.subplots(figsize=(9, 4) if many else (6, 4), dpi=110)
    try:
        for label, res in results.items():
            t, acc = res.curve()
            line, = ax.plot(t, acc * 100, label=f"{label} (n={res.samples}, {res.iou_mode}, top-{res.top_n})")
            marks = res.accuracy
            ax.scatter(list(marks), [v * 100 for v in marks.values()], color=line.get_color(), zorder=3, s=18)
        for x in (0.25, 0.30, 0.35, 0.40):
            ax.axvline(x, color="0.85", lw=0.8, zorder=0)
        ax.set_xlabel("Jaccard threshold (IoU >)")
        ax.set_ylabel("grasp accuracy (%)")
        ax.set_ylim(-2, 102)
        ax.set_xlim(0.05, 0.95)
        ax.set_title(title or "Accuracy vs Jaccard threshold (angle < 30 deg)")
        ax.grid(alpha=0.3)
        if many:
            ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0)
        else:
            ax.legend(fontsize=7, loc="lower left")
        fig.tight_layout()
        fig.savefig(path)
    finally:
        plt.close(fig)
    return path
