"""``cmacf-viz record`` (every model over a split into one .rrd) and ``cmacf-viz replay``."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Annotated

import typer


def register(app: typer.Typer) -> None:
    @app.command("record")
    def record(
        out: Annotated[Path, typer.Argument(help="Recording to write (.rrd).")],
        data: Annotated[Path, typer.Option("--data", "-d", help="Dataset path (Cornell, Jacquard, frames, ...).")],
        model: Annotated[list[str] | None, typer.Option("--model", "-m", help=(
            "NAME[=CHECKPOINT][@LABEL]; repeat for each instance (the same NAME with other checkpoints too)."))] = None,
        split: Annotated[str, typer.Option("--split", help="all, train or test (the viewer's split).")] = "all",
        limit: Annotated[int | None, typer.Option("--limit", min=1, help="At most this many samples.")] = None,
        format: Annotated[str | None, typer.Option("--format", help="Force a reader.")] = None,
        random_init: Annotated[bool, typer.Option("--random-init", help="Models given without a checkpoint and with none shipped get untrained weights (smoke tests, demos).")] = False,
        top_k: Annotated[int, typer.Option("--top-k", min=1, help="Grasps logged per model and sample.")] = 5,
        iou_mode: Annotated[str, typer.Option("--iou-mode", help="raster (published numbers) or exact.")] = "raster",
        device: Annotated[str, typer.Option("--device")] = "cpu",
        trust_pickle: Annotated[bool, typer.Option("--trust-pickle", help="Allow a GR-ConvNet whole-module pickle (restricted unpickler).")] = False,
        progress: Annotated[bool, typer.Option("--progress/--no-progress")] = True,
        labels: Annotated[str | None, typer.Option("--labels", help="GT: original, overlay (the editor's) or PATH; default: the overlay when one exists.")] = None,
        results: Annotated[list[Path] | None, typer.Option("--results", help="Record stored results (an `eval --out` folder; repeatable) instead of running --model.")] = None,
    ) -> None:
        """Run every model over the split and log inputs, GT, predictions, maps, per-sample
        metrics and accuracy per Jaccard threshold into one Rerun recording."""
        from cmacf_viz.data.sample import DataError
        from cmacf_viz.labels.source import open_labeled
        from cmacf_viz.pipeline.instances import load_instances
        from cmacf_viz.pipeline.predictor import PredictorError
        from cmacf_viz.record.batch import record_batch, split_indices

        if out.suffix != ".rrd":
            raise typer.BadParameter(f"{out}: the recording should end in .rrd")
        if results:
            from cmacf_viz.record.from_results import record_command

            raise typer.Exit(record_command(out, data, results, models=model, split=split, limit=limit,
                                            fmt=format, labels=labels, progress=progress))
        if not model:
            raise typer.BadParameter("give --model (one per instance) or --results DIR", param_hint="--model")
        try:
            predictors = load_instances(model, device=device, trust_pickle=trust_pickle,
                                        untrained="fallback" if random_init else "never")
            dataset, label_source = open_labeled(data, format, labels)
            typer.echo(label_source.message(data), err=True)
            indices = split_indices(dataset, split, limit)
        except (PredictorError, DataError, ValueError) as e:
            raise typer.BadParameter(str(e)) from None
        if not indices:
            raise typer.BadParameter(f"{data}: split {split!r} has no samples")
        out.parent.mkdir(parents=True, exist_ok=True)
        result = record_batch(dataset, predictors, out, indices=indices, top_k=top_k,
                              iou_mode=iou_mode, progress=progress)
        for name in result.models:
            acc = "  ".join(f"@{t:.2f}: {v * 100:.1f}%" for t, v in result.accuracy(name).items())
            typer.echo(f"{name}: {acc}")
        t = result.timing_s
        typer.echo(f"{len(result.indices) - len(result.skipped)} samples, {len(result.skipped)} skipped; "
                   f"inference {t['inference']:.1f}s, evaluation {t['evaluate']:.1f}s, logging {t['logging']:.1f}s")
        typer.echo(f"-> {result.path}  (open with: cmacf-viz replay {result.path})")

    @app.command("replay")
    def replay(
        file: Annotated[Path, typer.Argument(help="A .rrd recording.")],
        web: Annotated[bool | None, typer.Option("--web/--native", help="Force the web or the native viewer (default: native where a display exists).")] = None,
        port: Annotated[int, typer.Option("--port", help="Port the recording is served on to the viewer (HTTP for the web viewer).")] = 9876,
        web_port: Annotated[int, typer.Option("--web-port", help="HTTP port of the web viewer.")] = 9090,
        bind: Annotated[str, typer.Option("--bind", help="Address to listen on (loopback by default).")] = "127.0.0.1",
    ) -> None:
        """Open a recording in the Rerun viewer (offline; the web viewer comes with rerun-sdk)."""
        from cmacf_viz.record import replay as rp

        try:
            plan = rp.plan(file, web=web, port=port, web_port=web_port, bind=bind)
        except FileNotFoundError as e:
            raise typer.BadParameter(str(e)) from None
        def started(_proc) -> None:
            if plan.url:
                typer.echo(f"Rerun web viewer: {plan.url}")
                typer.echo("Ctrl+C (or SIGTERM) stops it.")
                sys.stdout.flush()

        rp.run(plan, started)  # stops the viewer's process group on exit, Ctrl-C and SIGTERM

