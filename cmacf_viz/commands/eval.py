"""``cmacf-viz eval``: accuracy at the four Jaccard thresholds, per-sample table, plot."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer


def register(app: typer.Typer) -> None:
    @app.command("eval")
    def eval_(
        model: Annotated[str, typer.Option("--model", "-m", help="Registered model name.")],
        data: Annotated[Path, typer.Option("--data", "-d", help="Dataset path (Cornell, Jacquard, frames, ...).")],
        out: Annotated[Path, typer.Option("--out", "-o", help="Writes summary.json, per_sample.csv, a plot.")],
        checkpoint: Annotated[list[Path] | None, typer.Option("--checkpoint", "-c", help="Our checkpoint (default: the shipped one). With --folds K, K of them: one per fold.")] = None,
        format: Annotated[str | None, typer.Option("--format", help="Force a reader.")] = None,
        iou_mode: Annotated[str, typer.Option("--iou-mode", help="raster (published numbers) or exact.")] = "raster",
        top_n: Annotated[int, typer.Option("--top-n", min=1, help="An image succeeds if any of its top-n is correct.")] = 1,
        split: Annotated[str, typer.Option("--split", help="all, image (image-wise) or object (object-wise).")] = "all",
        test_fraction: Annotated[float, typer.Option("--test-fraction", help="Test share of an image/object split.")] = 0.1,
        folds: Annotated[int | None, typer.Option("--folds", min=2, help="k-fold: evaluate each fold's test part.")] = None,
        fold: Annotated[int | None, typer.Option("--fold", min=0, help="Only this fold (with --folds).")] = None,
        seed: Annotated[int, typer.Option("--seed", help="Split seed (use the training run's; 123 = GR-ConvNet's).")] = 123,
        batch_size: Annotated[int, typer.Option("--batch-size", min=1)] = 4,
        device: Annotated[str, typer.Option("--device")] = "cpu",
        precision: Annotated[str, typer.Option("--precision")] = "fp32",
        limit: Annotated[int | None, typer.Option("--limit", min=1, help="At most this many samples per fold.")] = None,
        policy: Annotated[str | None, typer.Option("--policy", help="Override the card's window: resize, center-crop or label-crop.")] = None,
        crop: Annotated[int | None, typer.Option("--crop", min=1, help="Crop side in image px (crop policies).")] = None,
        as_json: Annotated[bool, typer.Option("--json", help="Also print the summary as JSON.")] = False,
        progress: Annotated[bool, typer.Option("--progress/--no-progress")] = True,
    ) -> None:
        """Evaluate a checkpoint with the rectangle metric (angle < 30 deg and IoU > t)."""
        from cmacf_viz.pipeline.predictor import PredictorError
        from cmacf_viz.pipeline.runs import run_eval
        from cmacf_viz.pipeline.splitting import SplitSpec

        try:
            spec = SplitSpec(kind=split, test_fraction=test_fraction, folds=folds, fold=fold, seed=seed)
            summary = run_eval(model, list(checkpoint or []), data, out, fmt=format, spec=spec,
                               iou_mode=iou_mode, top_n=top_n, batch_size=batch_size, device=device,
                               precision=precision, limit=limit, progress=progress, all_folds=fold is None,
                               policy=policy, crop=crop)
        except (PredictorError, ValueError, KeyError) as e:
            raise typer.BadParameter(str(e)) from None
        if as_json:
            typer.echo(json.dumps(summary, indent=2, default=str))
        else:
            acc = "  ".join(f"@{k}: {v * 100:.1f}%" for k, v in summary["accuracy"].items())
            typer.echo(f"{summary['model']} on {summary['samples']} samples ({iou_mode}, top-{top_n}): {acc}")
            why = ", ".join(f"{k} {v}" for k, v in summary.get("failure_reasons_text", {}).items())
            if why:
                typer.echo(f"failures @{next(iter(summary['accuracy']))}: {why}")
            typer.echo(f"-> {out / 'summary.json'}, {out / 'per_sample.csv'}")

    @app.command("eval-plot")
    def eval_plot(
        runs: Annotated[list[Path], typer.Argument(help="Folders written by `cmacf-viz eval`.")],
        out: Annotated[Path, typer.Option("--out", "-o", help="PNG path.")],
    ) -> None:
        """Accuracy-vs-threshold curves of several eval runs (models) in one plot."""
        from cmacf_viz.pipeline.plots import plot_accuracy_vs_threshold
        from cmacf_viz.pipeline.report import load_result

        results = {}
        for r in runs:
            res = load_result(r)
            results[f"{res.model or r.name} [{r.name}]"] = res
        plot_accuracy_vs_threshold(results, out)
        typer.echo(f"-> {out}")
