"""``cmacf-viz train``: train a registered model on a dataset (works under torchrun too)."""

from __future__ import annotations

import json
import shlex
import sys
from pathlib import Path
from typing import Annotated

import typer


def _parse_config(items: list[str]) -> dict[str, object]:
    """``KEY=VALUE`` pairs; values are JSON when they parse (``channel_size=8``, ``dropout=true``)."""
    cfg: dict[str, object] = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise typer.BadParameter(f"expected KEY=VALUE, got {item!r}", param_hint="--config")
        try:
            cfg[key] = json.loads(value)
        except json.JSONDecodeError:
            cfg[key] = value
    return cfg


def register(app: typer.Typer) -> None:
    @app.command("train")
    def train(
        model: Annotated[str, typer.Option("--model", "-m", help="Registered model name.")],
        data: Annotated[Path, typer.Option("--data", "-d", help="Dataset path.")],
        out: Annotated[Path, typer.Option("--out", "-o", help="Run folder: <name>.safetensors + card, metrics.jsonl.")],
        format: Annotated[str | None, typer.Option("--format", help="cornell, jacquard, frames (default: detected).")] = None,
        config: Annotated[list[str] | None, typer.Option("--config", help="Model option KEY=VALUE (repeatable), e.g. channel_size=8.")] = None,
        name: Annotated[str | None, typer.Option("--name", help="Checkpoint stem (default: the model name).")] = None,
        preset: Annotated[str, typer.Option("--preset", help="paper (default: 1,000 batches of 32 per epoch, patience 20, 224 px) or cpu-fast (one pass, batches of 8, 112 px); options below override it.")] = "paper",
        epochs: Annotated[int | None, typer.Option("--epochs", min=1, help="Most epochs (paper: 200, cpu-fast: 20).")] = None,
        steps_per_epoch: Annotated[int | None, typer.Option("--steps-per-epoch", min=0, help="Batches per epoch (paper: 1000; 0 = one pass over the training split, cpu-fast's).")] = None,
        batch_size: Annotated[int | None, typer.Option("--batch-size", min=1, help="Global batch, split over DDP ranks (paper: 32, cpu-fast: 8).")] = None,
        lr: Annotated[float | None, typer.Option("--lr", help="Adam learning rate (1e-3).")] = None,
        lr_gamma: Annotated[float | None, typer.Option("--lr-gamma", help="ExponentialLR decay per epoch (0.98).")] = None,
        patience: Annotated[int | None, typer.Option("--patience", min=1, help="Early stopping: epochs without a better val accuracy (20).")] = None,
        size: Annotated[int | None, typer.Option("--size", min=8, help="Network input size (paper: 224, cpu-fast: 112).")] = None,
        policy: Annotated[str | None, typer.Option("--policy", help="resize | center-crop | label-crop (default: label-crop for Cornell, else resize).")] = None,
        crop: Annotated[int | None, typer.Option("--crop", help="Crop side in image px (crop policies).")] = None,
        split: Annotated[str, typer.Option("--split", help="image (image-wise) or object (object-wise).")] = "image",
        test_fraction: Annotated[float, typer.Option("--test-fraction")] = 0.1,
        val_fraction: Annotated[float, typer.Option("--val-fraction", help="Share of the training part held out for validation.")] = 0.1,
        folds: Annotated[int | None, typer.Option("--folds", min=2, help="k-fold cross-validation: K folds ...")] = None,
        fold: Annotated[int, typer.Option("--fold", min=0, help="... and this run tests on fold I.")] = 0,
        seed: Annotated[int, typer.Option("--seed")] = 123,
        precision: Annotated[str, typer.Option("--precision", help="fp32 or bf16 (autocast).")] = "fp32",
        device: Annotated[str, typer.Option("--device", help="auto, cpu, cuda, cuda:1 ...")] = "auto",
        workers: Annotated[int, typer.Option("--workers", min=0, help="DataLoader worker processes.")] = 0,
        no_augment: Annotated[bool, typer.Option("--no-augment", help="No rotation/zoom/crop.")] = False,
        zoom_min: Annotated[float, typer.Option("--zoom-min", help="Zoom factor drawn from U(zoom_min, 1).")] = 0.5,
        iou_mode: Annotated[str, typer.Option("--iou-mode")] = "raster",
        cache: Annotated[bool, typer.Option("--cache", help="Keep decoded samples in memory.")] = False,
        resume: Annotated[bool, typer.Option("--resume", help="Continue from OUT/last_state.*")] = False,
        init: Annotated[Path | None, typer.Option("--init", help="Warm start from this checkpoint (same model and config): its epochs count as done, --epochs is the total; Adam starts afresh.")] = None,
        stereo_share: Annotated[float, typer.Option("--stereo-share", min=0.0, max=1.0, help="Share of training examples that take the scene's stereo_depth.tiff instead of its perfect depth (Jacquard format); validation and test keep the perfect depth.")] = 0.0,
        progress: Annotated[bool, typer.Option("--progress/--no-progress")] = True,
    ) -> None:
        """Adam + exponential decay, Smooth-L1 on the four maps, early stopping on val accuracy."""
        from cmacf_viz.pipeline.splitting import SplitSpec
        from cmacf_viz.pipeline.train import TrainConfig, preset_values
        from cmacf_viz.pipeline.train import train as run

        if split not in ("image", "object"):
            raise typer.BadParameter("choose image or object", param_hint="--split")
        try:
            recipe = preset_values(preset, epochs=epochs, steps_per_epoch=steps_per_epoch, batch_size=batch_size,
                                   size=size, lr=lr, lr_gamma=lr_gamma, patience=patience)
            cfg = TrainConfig(
                model=model, data=str(data), out=str(out), format=format, name=name,
                model_config=_parse_config(config or []), preset=preset, **recipe,
                policy=policy, crop=crop,
                split=SplitSpec(kind=split, test_fraction=test_fraction, folds=folds,
                                fold=fold if folds else None, seed=seed),
                val_fraction=val_fraction, seed=seed, precision=precision, device=device,
                workers=workers, augment=not no_augment, zoom_min=zoom_min, iou_mode=iou_mode,
                cache=cache, resume=resume, progress=progress, init=str(init) if init else None,
                stereo_share=stereo_share,
                command=shlex.join(["cmacf-viz", *sys.argv[1:]]))
            result = run(cfg)
        except (ValueError, KeyError) as e:
            raise typer.BadParameter(str(e)) from None
        if result.card is not None:  # rank 0
            acc = (result.card.metrics or {}).get("accuracy")
            shown = "  ".join(f"@{k}: {v * 100:.1f}%" for k, v in acc.items()) if acc else "no test split"
            typer.echo(f"best epoch {result.best_epoch + 1}; test {shown}")
            typer.echo(f"-> {result.checkpoint} (+ .json card), {out / 'metrics.jsonl'}")
