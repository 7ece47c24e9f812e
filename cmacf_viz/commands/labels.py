"""``cmacf-viz labels lint|diff|export|apply``: check labels, review and ship corrections."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer

labels_app = typer.Typer(help="Lint GT labels; show, export and apply label edits (journals).",
                         no_args_is_help=True)


def _journal_for(path: Path, journal: Path | None, overlay: Path | None, required: bool = True) -> Path | None:
    """The edit journal for ``path``; None (when not ``required``) if there is none."""
    from cmacf_viz.labels.store import JOURNAL_NAME, STATE_DIR, state_dir_for

    if journal is not None:
        if not journal.exists():
            raise typer.BadParameter(f"{journal}: no such journal")
        return journal
    candidates = [state_dir_for(path, "overlay", overlay) / JOURNAL_NAME, path / STATE_DIR / JOURNAL_NAME]
    for c in candidates:
        if c.exists():
            return c
    if not required:
        return None
    raise typer.BadParameter(
        f"no edit journal for {path} (looked in {', '.join(str(c) for c in candidates)}); pass --journal")


@labels_app.command("lint")
def lint(path: Annotated[Path, typer.Argument(exists=True, help="dataset directory or one label file")],
         as_json: Annotated[bool, typer.Option("--json", help="print a JSON list of {file, line, kind, message}")] = False) -> None:
    """Find lines that do not parse, NaN corners, zero-area, non-rectangular, out-of-image,
    duplicate and implausible rectangles: every finding of every file. Exits 0 even when there
    are findings (they are data, not errors); 2 when PATH holds no label files."""
    from cmacf_viz.labels.lint import NoLabelFiles, lint_path

    try:
        findings = lint_path(path)
    except NoLabelFiles as exc:
        typer.echo(f"error: {exc}", err=True)
        raise typer.Exit(2) from None
    if as_json:
        typer.echo(json.dumps([f.as_dict() for f in findings], indent=1))
        return
    for f in findings:
        typer.echo(str(f))
    kinds: dict[str, int] = {}
    for f in findings:
        kinds[f.kind] = kinds.get(f.kind, 0) + 1
    summary = ", ".join(f"{n} {k}" for k, n in sorted(kinds.items())) or "no findings"
    typer.echo(f"{len(findings)} findings ({summary})", err=True)


@labels_app.command("diff")
def diff(path: Annotated[Path, typer.Argument(exists=True, file_okay=False, help="the dataset directory")],
         journal: Annotated[Path | None, typer.Option(help="edit journal (default: the dataset's overlay)")] = None,
         overlay: Annotated[Path | None, typer.Option(help="overlay directory the editor wrote to")] = None,
         as_json: Annotated[bool, typer.Option("--json", help="machine-readable output")] = False) -> None:
    """Print the edits a journal holds, per file and grasp, with line numbers."""
    from cmacf_viz.labels.diff import format_diff, journal_diff

    diffs = journal_diff(_journal_for(path, journal, overlay), path)
    if as_json:
        out = [{"file": d.file, "sample": d.sample, "edits": d.edits, "clients": d.clients,
                "edited": [{"entry": o, "line": d.lines.get(o), "before": list(a.grasp), "after": list(b.grasp)}
                           for o, a, b in d.moved],
                "deleted": [{"entry": o, "line": d.lines.get(o), "grasp": list(r.grasp)} for o, r in d.deleted],
                "added": [{"grasp": list(r.grasp), "source": r.source} for r in d.added],
                "review": {k: list(v) for k, v in d.review.items()}} for d in diffs]
        typer.echo(json.dumps(out, indent=1).replace("NaN", "null"))
        return
    typer.echo(format_diff(diffs))


@labels_app.command("export")
def export(path: Annotated[Path, typer.Argument(exists=True, file_okay=False, help="the dataset directory")],
           out: Annotated[Path, typer.Argument(help="where to write the corrected copy (new or empty)")],
           journal: Annotated[Path | None, typer.Option(help="edit journal (default: the dataset's overlay)")] = None,
           overlay: Annotated[Path | None, typer.Option(help="overlay directory the editor wrote to")] = None,
           hardlink: Annotated[bool, typer.Option(help="hard-link unchanged files instead of copying")] = False) -> None:
    """Write a corrected copy of the dataset: the originals plus the journal's edits."""
    from cmacf_viz.data.sample import DataError
    from cmacf_viz.labels.export import export_dataset, records_exist
    from cmacf_viz.labels.store import JOURNAL_NAME, state_dir_for

    found = _journal_for(path, journal, overlay, required=False)
    # no journal: nothing to apply, the copy is the dataset as it is
    jpath = found if found is not None else state_dir_for(path, "overlay", overlay) / JOURNAL_NAME
    try:
        rep = export_dataset(path, jpath, out, hardlink=hardlink)
    except DataError as exc:
        typer.echo(f"error: {exc}", err=True)
        raise typer.Exit(1) from None
    if found is None or not records_exist(found):
        where = found if found is not None else jpath
        typer.echo(f"no edits for {path} (no edit journal at {where}): {out} is an identical copy", err=True)
    typer.echo(f"exported {path} -> {out}: {len(rep.written)} label files corrected"
               + (f", {len(rep.reviews)} review notes in .cmacf-labels/reviews.json" if rep.reviews else ""))


@labels_app.command("apply")
def apply(journal: Annotated[Path, typer.Argument(exists=True, dir_okay=False, help="edit journal (JSON lines)")],
          copy: Annotated[Path, typer.Argument(exists=True, file_okay=False, help="a clean copy of the dataset")],
          force: Annotated[bool, typer.Option(help="apply even to files that differ from the journal's base")] = False) -> None:
    """Apply a journal's edits to a clean copy of the dataset (idempotent; refuses files that
    are not the ones the journal was made on)."""
    from cmacf_viz.data.sample import DataError
    from cmacf_viz.labels.export import apply_journal

    try:
        rep = apply_journal(journal, copy, force=force)
    except DataError as exc:
        typer.echo(f"error: {exc}", err=True)
        raise typer.Exit(1) from None
    typer.echo(f"applied {journal} to {copy}: {len(rep.written)} files written, "
               f"{len(rep.already)} already up to date")


def register(app: typer.Typer) -> None:
    app.add_typer(labels_app, name="labels")
