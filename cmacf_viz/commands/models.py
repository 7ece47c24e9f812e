"""``cmacf-viz models`` (list the zoo) and ``cmacf-viz convert`` (official checkpoint → ours)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer


def models_command(
    as_json: Annotated[
        bool, typer.Option("--json", help="print a JSON list instead of a table")
    ] = False,
) -> None:
    """List every registered model and ablation with its parameter count and input.

    The latency column (CPU, batch 1, 224², fp32) comes from the last bench/bench_models.py run.
    """
    from cmacf_viz.pipeline.catalog import model_entries

    entries = model_entries()
    if as_json:
        typer.echo(json.dumps(entries, indent=1))
        return
    header = f"{'name':<16} {'params':>11} {'in':>3} {'modality':<8} {'size':>4} {'stride':>6} {'latency':>10}  description"
    typer.echo(header)
    typer.echo("-" * len(header))
    for e in entries:
        lat = f"{e['latency_ms']:.0f} ms" if e["latency_ms"] is not None else "-"
        typer.echo(
            f"{e['name']:<16} {e['params']:>11,} {e['input_channels']:>3} {e['modality']:<8} "
            f"{e['input_size']:>4} {e['stride']:>6} {lat:>10}  {e['description']}"
        )
    from cmacf_viz.pipeline.catalog import shipped_entries

    shipped = shipped_entries()
    if shipped:
        typer.echo("\ncheckpoints in model/ (each usable as --model NAME):")
        for c in shipped:
            what = f"{c['network']}, {c['kind']}" if c["network"] else f"unreadable: {c['error']}"
            typer.echo(f"  {c['name']:<24} ({what})")
    if not any(e["latency_ms"] is not None for e in entries):
        typer.echo("(no latency: run bench/bench_models.py)", err=True)


def convert_command(
    src: Annotated[
        Path, typer.Argument(exists=True, dir_okay=False, help="official checkpoint file")
    ],
    dst: Annotated[Path, typer.Argument(help="output stem: writes DST.safetensors and DST.json")],
    model: Annotated[
        str | None, typer.Option("--model", help="zoo name (default: inferred from the file)")
    ] = None,
    trust_pickle: Annotated[
        bool,
        typer.Option(
            "--trust-pickle",
            help="allow a whole-module pickle (GR-ConvNet), read with a restricted unpickler",
        ),
    ] = False,
) -> None:
    """Convert an official GG-CNN/GG-CNN2 state_dict or GR-ConvNet module pickle to our format."""
    from cmacf_viz.models.checkpoints import CheckpointError, checkpoint_paths
    from cmacf_viz.models.legacy import PickleRefused, convert

    stem = checkpoint_paths(dst)[0].with_suffix("")
    try:
        weights, card = convert(src, stem, model=model, trust_pickle=trust_pickle)
    except PickleRefused as e:
        typer.echo(f"refused: {e}", err=True)
        raise typer.Exit(code=2) from e
    except (CheckpointError, KeyError) as e:
        typer.echo(f"error: {e}", err=True)
        raise typer.Exit(code=1) from e
    typer.echo(f"wrote {weights} and {card}")


def register(app: typer.Typer) -> None:
    app.command("models")(models_command)
    app.command("convert")(convert_command)
