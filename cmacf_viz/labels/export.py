"""Export a corrected copy of a dataset, and apply a journal to a clean copy.

Applying checks each file before touching it: a file whose bytes match the journal's base
(``base_sha256``) is rewritten to the journal's final state; one that already matches the
final state is left (apply is idempotent); any other content means the copy is not the dataset
the journal was made on, and the file is refused rather than overwritten.
"""

from __future__ import annotations

import json
import os
import shutil
from dataclasses import dataclass, field
from pathlib import Path

from cmacf_viz.data.labelfile import LabelFile, decode_text, encode_text
from cmacf_viz.data.sample import DataError
from cmacf_viz.labels.atomic import atomic_write_bytes, atomic_write_text
from cmacf_viz.labels.diff import final_records
from cmacf_viz.labels.journal import read_records
from cmacf_viz.labels.state import SampleState
from cmacf_viz.labels.store import STATE_DIR, render, sha256


class ApplyError(DataError):
    """A journal that does not fit the copy it is applied to."""


@dataclass(slots=True)
class ApplyReport:
    written: list[str] = field(default_factory=list)
    already: list[str] = field(default_factory=list)
    refused: list[str] = field(default_factory=list)
    reviews: dict[str, dict[str, object]] = field(default_factory=dict)


def apply_journal(journal: Path, copy: Path, *, force: bool = False) -> ApplyReport:
    """Bring the label files under ``copy`` to the journal's final state."""
    journal, copy = Path(journal), Path(copy)
    records, _ = read_records(journal)
    rep = ApplyReport()
    for rel, (first, last, _, _) in final_records(records).items():
        target = copy / rel
        data = target.read_bytes() if target.exists() else b""
        have = sha256(data)
        want = str(last.extra.get("file_sha256", ""))
        after = SampleState.from_json(last.after)
        if after.reviewed or after.flagged or after.comment:
            rep.reviews[rel] = {"sample": last.sample, "reviewed": after.reviewed,
                                "flagged": after.flagged, "comment": after.comment}
        if want and have == want:
            rep.already.append(rel)
            continue
        if first.base_sha256 and have != first.base_sha256 and not force:
            rep.refused.append(rel)
            continue
        try:
            base = (LabelFile.parse(decode_text(data), target, first.format, allow_empty=True)
                    if data else LabelFile.empty(target, first.format))
        except (DataError, UnicodeDecodeError) as exc:
            raise ApplyError(target, f"cannot read the file the journal applies to: {exc}") from exc
        text = render(base, SampleState.from_grasps(base.grasps()), after)
        atomic_write_bytes(target, encode_text(text))
        rep.written.append(rel)
    if rep.refused and not force:
        raise ApplyError(copy, "these files differ from the ones the journal was made on (use --force "
                         "to apply anyway): " + ", ".join(rep.refused))
    return rep


def _ignore_state(directory: str, names: list[str]) -> list[str]:
    return [n for n in names if n == STATE_DIR or n.endswith(".orig") or n.endswith(".tmp")]


def export_dataset(root: Path, journal: Path, out: Path, *, hardlink: bool = False) -> ApplyReport:
    """Copy the dataset under ``root`` to ``out`` and apply ``journal`` there.

    Label files come from the journal's base snapshots where it has them (in-place mode
    overwrote the dataset's own), so the export is the original plus the journal, exactly.
    ``hardlink`` links unchanged files instead of copying (safe: label writes replace files).
    """
    root, out, journal = Path(root), Path(out), Path(journal)
    if out.exists() and any(out.iterdir()):
        raise ApplyError(out, "export target exists and is not empty")
    copy_fn = _link_or_copy if hardlink else shutil.copy2
    shutil.copytree(root, out, ignore=_ignore_state, copy_function=copy_fn, dirs_exist_ok=True)
    base_dir = journal.parent / "base"
    if base_dir.is_dir():
        for p in base_dir.rglob("*"):
            if p.is_file():
                atomic_write_bytes(out / p.relative_to(base_dir), p.read_bytes())
    rep = apply_journal(journal, out)
    if rep.reviews:
        atomic_write_text(out / STATE_DIR / "reviews.json", json.dumps(rep.reviews, indent=2) + "\n")
    if records_exist(journal):
        (out / STATE_DIR).mkdir(exist_ok=True)
        # Not named journal.jsonl: that would be replayed onto the already-corrected files.
        shutil.copy2(journal, out / STATE_DIR / "applied-journal.jsonl")
    return rep


def records_exist(journal: Path) -> bool:
    return Path(journal).exists() and Path(journal).stat().st_size > 0


def _link_or_copy(src: str, dst: str) -> None:
    try:
        os.link(src, dst)
    except OSError:
        shutil.copy2(src, dst)
