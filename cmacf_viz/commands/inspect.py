"""``cmacf-viz inspect PATH``: what a dataset holds and what is wrong with it."""

from __future__ import annotations

import json
import sys
from enum import StrEnum
from pathlib import Path
from typing import Annotated

import typer


class DatasetFormat(StrEnum):
    cornell = "cornell"
    jacquard = "jacquard"
    frames = "frames"
    pointcloud = "pointcloud"


def inspect(
    path: Annotated[Path, typer.Argument(help="Dataset folder (or a .pcd/.ply file).")],
    format: Annotated[DatasetFormat | None, typer.Option("--format", "-f", help="Skip detection.")] = None,  # noqa: A002
    as_json: Annotated[bool, typer.Option("--json", help="Print one JSON object instead of a summary.")] = False,
    labels_only: Annotated[bool, typer.Option("--labels-only", help="Do not decode images (fast).")] = False,
    workers: Annotated[int, typer.Option("--workers", "-j", min=0, help="Processes to read with (0: every core).")] = 0,
    progress: Annotated[bool | None, typer.Option("--progress/--no-progress",
                                                  help="Progress bar on stderr (default: when stderr is a terminal).")] = None,
) -> None:
    """Summarise a dataset: samples, valid and invalid GT grasps, bad samples, warnings.

    Exit code 0 when the dataset was read (bad samples are listed, not fatal); 2 when PATH
    cannot be read as any format.
    """
    from cmacf_viz.data.open import open_dataset
    from cmacf_viz.data.sample import DataError

    try:
        ds = open_dataset(path, format.value if format else None)
    except DataError as exc:
        print(f"error: {exc}", file=sys.stderr)
        raise typer.Exit(2) from None
    if len(ds) == 0:
        print(f"error: {path}: no {ds.format} samples found", file=sys.stderr)
        raise typer.Exit(2)
    summary = _summarize_with_progress(ds, not labels_only, workers or None,
                                       sys.stderr.isatty() if progress is None else progress)
    if as_json:
        print(json.dumps(summary.to_json_dict()))
        return
    _print_summary(summary)


def _summarize_with_progress(ds: object, images: bool, workers: int | None, show: bool) -> object:
    """:func:`~cmacf_viz.data.summary.summarize` over ``workers`` processes with a tqdm bar on
    stderr (stdout, the ``--json`` contract, stays untouched)."""
    from tqdm import tqdm

    from cmacf_viz.data.summary import default_workers, summarize

    n = workers or default_workers()
    what = "images and labels" if images else "labels"
    with tqdm(total=len(ds), desc=f"inspect ({what}, {n} worker{'s' if n > 1 else ''})",  # type: ignore[arg-type]
              unit=" samples", file=sys.stderr, disable=not show, mininterval=0.5, dynamic_ncols=True) as bar:
        return summarize(ds, images=images, workers=n, progress=bar.update)  # type: ignore[arg-type]


def _print_summary(s: object) -> None:
    from rich.console import Console
    from rich.markup import escape
    from rich.table import Table

    from cmacf_viz.data.summary import Summary

    assert isinstance(s, Summary)
    console = Console()
    console.print(f"[bold]{escape(s.root)}[/bold]  format: {s.format}", soft_wrap=True, highlight=False)
    table = Table(show_header=False)
    table.add_row("samples", str(s.samples))
    table.add_row("with labels", str(s.labelled))
    table.add_row("GT grasps (valid)", str(s.grasps))
    table.add_row("invalid grasps", str(s.invalid_grasps))
    table.add_row("bad samples", str(len(s.bad_samples)))
    table.add_row("warnings", str(len(s.warnings)))
    console.print(table)
    for bad in s.bad_samples:
        console.print(f"[red]bad[/red] {escape(bad['id'])}: {escape(bad['error'])}", highlight=False, soft_wrap=True)
    for w in s.warnings[:50]:
        console.print(f"[yellow]warning[/yellow] {escape(w)}", highlight=False, soft_wrap=True)
    if len(s.warnings) > 50:
        console.print(f"… and {len(s.warnings) - 50} more warnings (use --json for all)")


def register(app: typer.Typer) -> None:
    app.command("inspect")(inspect)
