"""Which labels a command reads: the dataset's own files or the editor's overlay.

The editor (``serve``) journals every acknowledged edit in an overlay beside the dataset (see
:mod:`cmacf_viz.labels.store`). ``eval``, ``record`` and ``predict`` open their dataset through
:func:`open_labeled`, so a correction made in the browser changes their results at once, with
no export. The overlay is read from the journal (the source of truth: it holds the full state
after every acknowledged edit), read-only and without the store's lock, so a running ``serve``
may keep editing while ``eval`` reads.

``labels``: ``None`` (default: the overlay when one with edits exists, else the originals),
``"original"``, ``"overlay"`` (the default overlay; an error when there is none) or a path (an
overlay folder such as ``serve --overlay DIR`` wrote, its ``.cmacf-labels`` folder, or a
``journal.jsonl``).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from cmacf_viz.data.sample import DataError, Dataset, Sample
from cmacf_viz.data.wrapped import WrappedDataset
from cmacf_viz.labels.journal import read_records
from cmacf_viz.labels.state import SampleState
from cmacf_viz.labels.store import JOURNAL_NAME, STATE_DIR, default_overlay_dir

LABEL_CHOICES = ("original", "overlay")


class LabelSourceError(DataError):
    """A ``--labels`` choice that cannot be honoured (names the path looked at)."""


@dataclass(frozen=True, slots=True)
class LabelSource:
    """What a command used: ``kind`` is ``original``, ``overlay`` (the dataset's default
    overlay) or ``path`` (an overlay or journal given by path)."""

    kind: str
    journal: Path | None = None
    edited: tuple[str, ...] = ()
    looked_in: Path | None = None

    def describe(self) -> str:
        """The ``label_source`` string of ``summary.json``: ``original``, ``overlay:<path>``
        or ``<path>``."""
        if self.kind == "original":
            return "original"
        overlay = _overlay_of(self.journal) if self.journal else None
        return f"overlay:{overlay}" if self.kind == "overlay" else str(overlay)

    def message(self, data: str | Path) -> str:
        """One line for stderr saying which labels were read."""
        if self.kind == "original":
            where = f" (no label overlay at {self.looked_in})" if self.looked_in else ""
            return f"labels: original files of {data}{where}"
        n = len(self.edited)
        return (f"labels: overlay {_overlay_of(self.journal)} ({n} edited sample{'s' * (n != 1)}); "
                "pass --labels original for the files on disk")


def _overlay_of(journal: Path | None) -> Path | None:
    if journal is None:
        return None
    return journal.parent.parent if journal.parent.name == STATE_DIR else journal.parent


def _journal_at(path: Path) -> Path:
    """The journal file for an overlay folder, its state folder or a journal path."""
    for cand in (path, path / STATE_DIR / JOURNAL_NAME, path / JOURNAL_NAME):
        if cand.is_file():
            return cand
    raise LabelSourceError(path, f"no label journal here (looked for {path / STATE_DIR / JOURNAL_NAME})")


def edited_grasps(journal: Path) -> dict[str, npt.NDArray[np.float64]]:
    """Per sample id, the GT after the journal's last acknowledged edit."""
    records, _ = read_records(journal)
    out: dict[str, npt.NDArray[np.float64]] = {}
    for r in records:  # in order: the last record of a sample wins
        out[r.sample] = SampleState.from_json(r.after).grasps()
    return out


class OverlayDataset(WrappedDataset):
    """``dataset`` with the GT of edited samples replaced by the journal's state."""

    OWN = ("base", "grasps_by_id", "label_source")

    def __init__(self, dataset: Dataset, grasps: dict[str, npt.NDArray[np.float64]], source: LabelSource) -> None:
        super().__init__(dataset)
        self.grasps_by_id = grasps
        self.label_source = source

    def load(self, index: int) -> Sample:
        sample = self.base.load(index)
        g = self.grasps_by_id.get(sample.id)
        if g is None:
            return sample
        return replace(sample, grasps=np.array(g, dtype=np.float64), meta={**sample.meta, "labels": "overlay"})


def with_label_source(dataset: Dataset, labels: str | Path | None = None) -> tuple[Any, LabelSource]:
    """``dataset`` reading the chosen labels, and what was chosen (see the module docstring)."""
    root = Path(dataset.root)
    default = default_overlay_dir(root) / STATE_DIR / JOURNAL_NAME
    if labels is None or str(labels) == "overlay":
        if default.is_file() and default.stat().st_size > 0:
            journal, kind = default, "overlay"
        elif labels is not None:
            raise LabelSourceError(default.parent.parent, f"--labels overlay: no label overlay for {root} "
                                   "(edit labels in `cmacf-viz serve` first, or pass --labels PATH)")
        else:  # (``serve --write-labels in-place`` edits are in the dataset's own files)
            return dataset, LabelSource("original", looked_in=default.parent.parent)
    elif str(labels) == "original":
        return dataset, LabelSource("original")
    else:
        journal, kind = _journal_at(Path(labels)), "path"
    grasps = edited_grasps(journal)
    known = set(dataset.ids)
    grasps = {k: v for k, v in grasps.items() if k in known}
    source = LabelSource(kind, journal, tuple(sorted(grasps)))
    if not grasps:
        return dataset, source
    return OverlayDataset(dataset, grasps, source), source


def open_labeled(data: str | Path, fmt: str | None = None, labels: str | Path | None = None,
                 **opts: Any) -> tuple[Any, LabelSource]:
    """``open_dataset(data, fmt)`` with the chosen label source applied."""
    from cmacf_viz.data.open import open_dataset

    return with_label_source(open_dataset(data, fmt, **opts), labels)
