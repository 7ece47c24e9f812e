"""``cmacf-viz predict``: run a model on a dataset or one sample; grasps JSON + overlay PNG."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Annotated

import typer


def register(app: typer.Typer) -> None:
    @app.command("predict")
    def predict(
        input: Annotated[Path, typer.Argument(help="A dataset path, or one sample (file or folder).")],
        model: Annotated[str, typer.Option("--model", "-m", help="A registered network (see `cmacf-viz models`) or a checkpoint name in model/.")],
        out: Annotated[Path, typer.Option("--out", "-o", help="Output folder: <id>.json and <id>.png per sample.")],
        checkpoint: Annotated[Path | None, typer.Option("--checkpoint", "-c", help="Any checkpoint file: ours (.safetensors + card) or an official one (format told from the content); default: the shipped model/<name>.")] = None,
        label: Annotated[str | None, typer.Option("--label", help="Name this instance in the outputs (default: the model name).")] = None,
        trust_pickle: Annotated[bool, typer.Option("--trust-pickle", help="Allow a GR-ConvNet whole-module pickle (restricted unpickler).")] = False,
        top_k: Annotated[int, typer.Option("--top-k", min=1, help="Grasps kept per sample, best first.")] = 5,
        format: Annotated[str | None, typer.Option("--format", help="Force a reader (cornell, jacquard, frames, ...).")] = None,
        device: Annotated[str, typer.Option("--device")] = "cpu",
        precision: Annotated[str, typer.Option("--precision", help="fp32 or bf16 (autocast).")] = "fp32",
        limit: Annotated[int | None, typer.Option("--limit", min=1, help="At most this many samples.")] = None,
        random_init: Annotated[bool, typer.Option("--random-init", help="Untrained weights (to try the tool before a checkpoint exists).")] = False,
        no_gt: Annotated[bool, typer.Option("--no-gt", help="Do not draw the GT rectangles in the PNG.")] = False,
        policy: Annotated[str | None, typer.Option("--policy", help="Override the card's window: resize, center-crop (raw Cornell frames) or label-crop.")] = None,
        crop: Annotated[int | None, typer.Option("--crop", min=1, help="Crop side in image px (crop policies).")] = None,
        min_quality: Annotated[float | None, typer.Option("--min-quality", help="Peak threshold on the quality map (default: GR-ConvNet's 0.2).")] = None,
        labels: Annotated[str | None, typer.Option("--labels", help="GT drawn: original, overlay (the editor's) or PATH; default: the overlay when one exists.")] = None,
    ) -> None:
        """Predict grasps; coordinates in the original image's pixels."""
        from cmacf_viz.data.sample import DataError
        from cmacf_viz.labels.source import with_label_source
        from cmacf_viz.pipeline.inputs import open_input
        from cmacf_viz.pipeline.instances import load_instance, spec_for
        from cmacf_viz.pipeline.predict_io import run_predict
        from cmacf_viz.pipeline.predictor import PredictorError

        try:
            pred = load_instance(spec_for(model, checkpoint, label), device=device, precision=precision,
                                 trust_pickle=trust_pickle,
                                 untrained="always" if random_init and checkpoint is None else "never")
            if policy is not None or crop is not None:
                pred.preprocess = pred.preprocess.replace(**{k: v for k, v in (("policy", policy), ("crop", crop)) if v is not None})
            if min_quality is not None:
                pred.decode = dataclasses.replace(pred.decode, threshold_abs=float(min_quality))
        except (PredictorError, ValueError, KeyError) as e:
            raise typer.BadParameter(str(e), param_hint="--model/--checkpoint") from None
        dataset, indices = open_input(input, format)
        try:
            dataset, label_source = with_label_source(dataset, labels)
        except DataError as e:
            raise typer.BadParameter(str(e), param_hint="--labels") from None
        typer.echo(label_source.message(input), err=True)
        if limit is not None:
            indices = indices[:limit]
        n, failed = run_predict(pred, dataset, indices, out, top_k=top_k, show_gt=not no_gt)
        typer.echo(f"{n} sample(s) -> {out}" + (f"; {len(failed)} skipped" if failed else ""))
        for msg in failed:
            typer.echo(f"  skipped: {msg}", err=True)
        if failed and n == 0:
            raise typer.Exit(1)
