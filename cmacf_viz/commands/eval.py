"""``cmacf-viz eval``: accuracy at the four Jaccard thresholds, per-sample table, plot."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer


def register(app: typer.Typer) -> None:
    @app.command("eval")
    def eval_(
        model: Annotated[list[str], typer.Option("--model", "-m", help="NAME (registered network or shipped checkpoint), or NAME[=CHECKPOINT][@LABEL]; repeat for several instances (a checkpoint sweep).")],
        data: Annotated[Path, typer.Option("--data", "-d", help="Dataset path (Cornell, Jacquard, frames, ...).")],
        out: Annotated[Path, typer.Option("--out", "-o", help="Writes summary.json, per_sample.parquet, per_sample.csv, a plot.")],
        checkpoint: Annotated[list[Path] | None, typer.Option("--checkpoint", "-c", help="Checkpoint of a single --model (default: the shipped one); any accepted format. With --folds K, K of them: one per fold.")] = None,
        label: Annotated[str | None, typer.Option("--label", help="Label of a single --model in the outputs (default: NAME).")] = None,
        labels: Annotated[str | None, typer.Option("--labels", help="GT to judge against: original, overlay (the editor's) or PATH (an overlay folder or journal). Default: the overlay when one exists.")] = None,
        format: Annotated[str | None, typer.Option("--format", help="Force a reader.")] = None,
        iou_mode: Annotated[str, typer.Option("--iou-mode", help="raster (published numbers) or exact.")] = "raster",
        top_n: Annotated[int, typer.Option("--top-n", min=1, help="An image succeeds if any of its top-n is correct.")] = 1,
        split: Annotated[str, typer.Option("--split", help="all, image (image-wise) or object (object-wise).")] = "all",
        test_fraction: Annotated[float, typer.Option("--test-fraction", help="Test share of an image/object split.")] = 0.1,
        folds: Annotated[int | None, typer.Option("--folds", min=2, help="k-fold: evaluate each fold's test part.")] = None,
        fold: Annotated[int | None, typer.Option("--fold", min=0, help="Only this fold (with --folds).")] = None,
        seed: Annotated[int, typer.Option("--seed", help="Split seed (use the training run's; 123 = GR-ConvNet's).")] = 123,
        batch_size: Annotated[int, typer.Option("--batch-size", min=1)] = 4,
        device: Annotated[str, typer.Option("--device", help="cpu, cuda (under torchrun: cuda:LOCAL_RANK) or auto.")] = "cpu",
        precision: Annotated[str, typer.Option("--precision")] = "fp32",
        limit: Annotated[int | None, typer.Option("--limit", min=1, help="At most this many samples per fold.")] = None,
        policy: Annotated[str | None, typer.Option("--policy", help="Override the card's window: resize, center-crop or label-crop.")] = None,
        crop: Annotated[int | None, typer.Option("--crop", min=1, help="Crop side in image px (crop policies).")] = None,
        workers: Annotated[int, typer.Option("--workers", min=1, help="Processes on this machine (as torchrun --nproc-per-node N).")] = 1,
        threads: Annotated[int | None, typer.Option("--threads", min=1, help="Torch threads per process (default: cores / workers).")] = None,
        part_size: Annotated[int, typer.Option("--part-size", min=1, help="Samples per shard part (the unit of resuming).")] = 64,
        resume: Annotated[bool, typer.Option("--resume/--no-resume", help="Skip parts a previous run with the same arguments wrote.")] = True,
        trust_pickle: Annotated[bool, typer.Option("--trust-pickle", help="Allow a GR-ConvNet whole-module pickle (restricted unpickler).")] = False,
        as_json: Annotated[bool, typer.Option("--json", help="Also print the summary as JSON.")] = False,
        progress: Annotated[bool, typer.Option("--progress/--no-progress")] = True,
    ) -> None:
        """Evaluate model instances with the rectangle metric (angle < 30 deg and IoU > t).

        Runs as is in one process, with --workers N, or under
        `torchrun --nproc-per-node N --no-python cmacf-viz eval ...`: each rank evaluates its
        share, rank 0 merges (the same files as one process)."""
        from cmacf_viz.core.modelspec import ModelSpecError
        from cmacf_viz.data.sample import DataError
        from cmacf_viz.pipeline.eval_shards import (
            EvalIncomplete,
            EvalJob,
            instances_from_cli,
            run_sharded,
        )
        from cmacf_viz.pipeline.eval_workers import WorkerFailed, run_workers
        from cmacf_viz.pipeline.predictor import PredictorError
        from cmacf_viz.pipeline.splitting import SplitSpec

        try:
            spec = SplitSpec(kind=split, test_fraction=test_fraction, folds=folds, fold=fold, seed=seed)
            instances = instances_from_cli(model, list(checkpoint or []), label)
            n_folds = folds if folds and fold is None else 1
            for inst in instances:
                if len(inst.fold_checkpoints) > 1 and len(inst.fold_checkpoints) != n_folds:
                    raise ValueError(f"{len(inst.fold_checkpoints)} checkpoints for {n_folds} fold(s): give one, or one per fold")
            job = EvalJob(instances=instances, data=data, out=out, fmt=format, labels=labels, split=spec,
                          all_folds=fold is None, iou_mode=iou_mode, top_n=top_n, batch_size=batch_size,
                          part_size=part_size, device=device, precision=precision, limit=limit,
                          policy=policy, crop=crop, trust_pickle=trust_pickle, threads=threads,
                          progress=progress, resume=resume)
            if workers > 1:
                run_workers(job, workers, threads)
                summary = json.loads((out / "summary.json").read_text())
            else:
                summary = run_sharded(job)
        except (PredictorError, ModelSpecError, DataError, ValueError, KeyError) as e:
            raise typer.BadParameter(str(e)) from None
        except (EvalIncomplete, WorkerFailed) as e:
            typer.echo(f"error: {e}", err=True)
            raise typer.Exit(1) from None
        if summary is None:  # a torchrun rank other than 0: rank 0 reports
            return
        if as_json:
            typer.echo(json.dumps(summary, indent=2, default=str))
        else:
            for lab, m in summary.get("models", {}).items():
                acc = "  ".join(f"@{k}: {v * 100:.1f}%" for k, v in m["accuracy"].items())
                typer.echo(f"{lab} on {m['samples']} samples ({iou_mode}, top-{top_n}): {acc}")
                why = ", ".join(f"{k} {v}" for k, v in (m.get("failure_reasons_text") or {}).items())
                if why:  # in the viewer's and the triage's words (core.metric.REASON_TEXT)
                    typer.echo(f"  failures @{next(iter(m['accuracy']))}: {why}")
            typer.echo(f"-> {out / 'summary.json'}, {out / 'per_sample.parquet'}, "
                       + ("per_sample.csv" if len(summary.get("models", {})) <= 1 else "models/<label>/per_sample.csv"))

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
