"""The label store: current GT per sample, versioned edits, durable writes, crash recovery.

Order of one edit (:meth:`LabelStore.edit`):

1. check the edit's ``base_version`` against the sample's version (stale -> :class:`StaleEdit`
   carrying the current state, so the later writer is told and can redraw);
2. apply the op to the state (bad op -> :class:`EditRejected`, nothing written);
3. render the label file in its own format through :meth:`LabelFile.with_changes` (only the
   touched entries' lines change) and parse it back (a render that does not read back as the
   new state is rejected, so a bad write never reaches disk);
4. on the first edit of a file, snapshot its pristine text under ``<state>/base/``;
5. append the journal record and fsync it: **this is the acknowledgement**;
6. write the label file atomically (overlay by default, the dataset itself only in
   ``in-place`` mode, where the original is kept once as ``<name>.orig``).

On open, the journal is replayed and every touched label file is re-rendered from the last
acknowledged state, which repairs a crash between steps 5 and 6.

A line of the base file that does not parse is an invalid (NaN) row of the state whose origin is
its entry: while no edit touches that row, every render copies its raw bytes at its place; a fix
(:meth:`LabelStore.fix_line`) is an ordinary journaled ``replace`` of that row, written as the
person typed it (the row's source is ``typed:<text>`` while its grasp is what the text says).
"""

from __future__ import annotations

import contextlib
import dataclasses
import fcntl
import hashlib
import math
import os
import threading
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from cmacf_viz.data.labelfile import (
    FORMATS,
    LabelFile,
    LineFinding,
    decode_text,
    encode_text,
    guess_label_format,
    parse_entry_text,
    same_entry,
)
from cmacf_viz.data.sample import DataError, Dataset, LabelParseError
from cmacf_viz.labels.atomic import atomic_write_bytes, remove_stale_temps
from cmacf_viz.labels.journal import Journal, JournalError, Record
from cmacf_viz.labels.state import EditRejected, SampleState, apply_op, changes_against, same_grasp

STATE_DIR = ".cmacf-labels"
JOURNAL_NAME = "journal.jsonl"
MODES = ("overlay", "in-place")

# How close a re-read label must be to the state it was rendered from (file precision:
# Cornell 3 decimals on corners, Jacquard 4-5 decimals).
_POS_TOL = 0.02
_ANG_TOL = 2e-3


class StaleEdit(Exception):
    """An edit based on an old version: someone else changed the sample first."""

    def __init__(self, sample: str, base_version: int, current: Snapshot) -> None:
        self.sample = sample
        self.base_version = base_version
        self.current = current
        super().__init__(
            f"sample {sample}: edit based on version {base_version}, but it is at version "
            f"{current.version} (changed by {current.last_client or 'another client'}); reload and retry"
        )


class StoreLocked(Exception):
    """Another process holds this store's journal."""


@dataclass(frozen=True, slots=True)
class Snapshot:
    sample: str
    state: SampleState
    version: int
    file: str
    last_client: str = ""


@dataclass(frozen=True, slots=True)
class Ack:
    """An edit that is durable in the journal (and, if ``file_written``, on disk)."""

    record: Record
    snapshot: Snapshot
    file_written: bool = True


@dataclass(slots=True)
class _Entry:
    index: int
    rel: str
    fmt: str
    base: LabelFile | None = None
    base_state: SampleState | None = None
    base_sha: str = ""
    state: SampleState | None = None
    version: int = 0
    last_client: str = ""


@dataclass(slots=True)
class RecoveryReport:
    records: int = 0
    torn_bytes: int = 0
    rewritten: list[str] = field(default_factory=list)
    stale_temps: int = 0
    warnings: list[str] = field(default_factory=list)


def default_overlay_dir(root: Path) -> Path:
    """Per-dataset overlay under ``$XDG_DATA_HOME/cmacf-viz/labels`` (same for every cwd, so
    ``labels diff`` finds what ``serve`` wrote)."""
    base = Path(os.environ.get("XDG_DATA_HOME") or Path.home() / ".local" / "share")
    root = Path(root).resolve()
    tag = hashlib.sha1(str(root).encode()).hexdigest()[:8]
    return base / "cmacf-viz" / "labels" / f"{root.name}-{tag}"


def state_dir_for(root: Path, mode: str, overlay: Path | None) -> Path:
    if mode == "in-place":
        return Path(root) / STATE_DIR
    return Path(overlay if overlay is not None else default_overlay_dir(root)) / STATE_DIR


def sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def label_format(dataset_format: str, path: Path) -> str:
    return dataset_format if dataset_format in FORMATS else guess_label_format(path)


TYPED = "typed:"  # Row.source of a line fixed by typing it: the text follows


def typed_texts(fmt: str, state: SampleState, replaced: Iterable[int]) -> dict[int, str]:
    """Entries of the base file that a fix replaced with typed text and that still hold the
    grasp that text gives (a later drag of the row makes it an ordinary re-written entry)."""
    out: dict[int, str] = {}
    for r in state.rows:
        if r.origin is not None and r.origin in replaced and r.source.startswith(TYPED):
            text = r.source[len(TYPED):]
            try:
                g = parse_entry_text(fmt, text)
            except LabelParseError:
                continue
            if same_entry(g, r.array()):
                out[r.origin] = text
    return out


def render(base: LabelFile, base_state: SampleState, state: SampleState) -> str:
    """The label file text for ``state``: ``base`` with only the changed entries re-written
    (a fixed line as it was typed)."""
    ch = changes_against(base_state, state)
    if ch.empty:
        return base.render()
    try:
        typed = typed_texts(base.format, state, ch.replace)
        return base.with_changes(replace=ch.replace, delete=ch.delete, append=ch.append,
                                 replace_text=typed).render()
    except (ValueError, IndexError) as exc:
        raise EditRejected(f"{base.path}: cannot write this label: {exc}") from exc


def grasps_match(a: npt.ArrayLike, b: npt.ArrayLike) -> bool:
    """Same rows within file precision (NaN matches NaN)."""
    a = np.asarray(a, dtype=np.float64).reshape(-1, 5)
    b = np.asarray(b, dtype=np.float64).reshape(-1, 5)
    if a.shape != b.shape:
        return False
    nan_a, nan_b = ~np.isfinite(a).all(axis=1), ~np.isfinite(b).all(axis=1)
    if not np.array_equal(nan_a, nan_b):
        return False
    a, b = a[~nan_a], b[~nan_b]
    pos = np.abs(a[:, [0, 1, 3, 4]] - b[:, [0, 1, 3, 4]]).max(initial=0.0) <= _POS_TOL
    da = np.abs((a[:, 2] - b[:, 2] + np.pi / 2) % np.pi - np.pi / 2)
    # Short edges carry the angle less precisely through rounded corners.
    tol = _ANG_TOL + 2 * _POS_TOL / np.maximum(np.minimum(a[:, 3], a[:, 4]), 1.0)
    return bool(pos and np.all(da <= tol))


class LabelStore:
    """Editable GT of a dataset. Thread-safe (viser callbacks run on worker threads)."""

    def __init__(self, dataset: Dataset, overlay: Path | None = None, *, mode: str = "overlay",
                 journal_path: Path | None = None) -> None:
        if mode not in MODES:
            raise ValueError(f"unknown label write mode {mode!r}; expected one of {MODES}")
        self.dataset = dataset
        self.root = Path(dataset.root)
        self.mode = mode
        self.overlay = None if mode == "in-place" else Path(overlay or default_overlay_dir(self.root))
        self.state_dir = state_dir_for(self.root, mode, self.overlay)
        self.base_dir = self.state_dir / "base"
        self._lock = threading.RLock()
        self._entries: dict[str, _Entry] = {}
        self._by_rel: dict[str, str] = {}
        real_root = self.root.resolve()
        for i, sid in enumerate(dataset.ids):
            lp = dataset.label_path(i)
            if lp is None:
                continue
            lp = Path(lp)
            # Where the reader found it under root, symlinks kept: a tree whose object folders
            # (or files) are links to other disks keeps its layout, and costs no resolve() each.
            try:
                rel = lp.relative_to(self.root).as_posix()
            except ValueError:
                try:
                    rel = lp.resolve().relative_to(real_root).as_posix()
                except ValueError:
                    rel = lp.name
            per_file = getattr(dataset, "label_format", None)
            fmt = per_file(i) if callable(per_file) else label_format(dataset.format, lp)
            self._entries[sid] = _Entry(i, rel, fmt)
            self._by_rel[rel] = sid
        self.state_dir.mkdir(parents=True, exist_ok=True)
        self.journal_path = Path(journal_path or self.state_dir / JOURNAL_NAME)
        self._lockfile = open(self.state_dir / "lock", "a")  # noqa: SIM115
        try:
            fcntl.flock(self._lockfile.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            self._lockfile.close()
            raise StoreLocked(f"{self.state_dir}: another cmacf-viz process is editing these labels") from None
        self.journal = Journal.open(self.journal_path)
        self.recovery = self._recover()

    # -- paths ------------------------------------------------------------------------------
    def original_path(self, sample: str) -> Path:
        return self.root / self._entry(sample).rel

    def target_path(self, sample: str) -> Path:
        """Where this sample's label file is written."""
        rel = self._entry(sample).rel
        return (self.root / rel) if self.overlay is None else (self.overlay / rel)

    def _entry(self, sample: str) -> _Entry:
        try:
            return self._entries[sample]
        except KeyError:
            raise EditRejected(f"sample {sample!r} has no label file in this dataset") from None

    # -- reading ----------------------------------------------------------------------------
    def _load_base(self, e: _Entry) -> None:
        """The pristine file: the snapshot if this journal has one, else the dataset's file."""
        if e.base is not None:
            return
        snap = self.base_dir / e.rel
        src = snap if snap.exists() else self.root / e.rel
        if src.exists():
            data = src.read_bytes()
            lf = LabelFile.parse(decode_text(data), self.root / e.rel, e.fmt, allow_empty=True)
        else:
            data = b""
            lf = LabelFile.empty(self.root / e.rel, e.fmt)
        e.base, e.base_sha = lf, sha256(data)
        e.base_state = SampleState.from_grasps(lf.grasps())
        if e.state is None:
            e.state = e.base_state

    def snapshot(self, sample: str) -> Snapshot:
        """Current state and version of ``sample`` (raises DataError for an unreadable file)."""
        with self._lock:
            e = self._entry(sample)
            self._load_base(e)
            assert e.state is not None
            return Snapshot(sample, e.state, e.version, e.rel, e.last_client)

    def grasps(self, sample: str) -> npt.NDArray[np.float64]:
        return self.snapshot(sample).state.grasps()

    def has_labels(self, sample: str) -> bool:
        return sample in self._entries

    def findings(self, sample: str) -> list[tuple[int, LineFinding]]:
        """The base file's unparsable lines that the current state still carries unfixed, as
        ``(row index in the state, finding)``; a row that was fixed or deleted is gone."""
        with self._lock:
            e = self._entry(sample)
            self._load_base(e)
            assert e.base is not None and e.state is not None
            bad = {f.entry: f for f in e.base.findings}
            if not bad:
                return []
            return [(k, bad[r.origin]) for k, r in enumerate(e.state.rows)
                    if r.origin in bad and not np.isfinite(r.grasp).all()]

    def fix_op(self, sample: str, row: int, text: str) -> dict[str, Any]:
        """The edit op that replaces unparsable row ``row`` with the entry typed as ``text`` (one
        line in the file's own format; Cornell: its 4 lines ``x y``): a ``replace`` that also
        records the line and the typed text. Raises :class:`EditRejected` when ``text`` is not
        one valid entry or the row is no unparsable line (nothing is written)."""
        with self._lock:
            e = self._entry(sample)
            line = next((f.line for k, f in self.findings(sample) if k == row), None)
            if line is None:
                raise EditRejected(f"sample {sample}: row {row} is not an unparsable line (fixed already?)")
            try:
                g = parse_entry_text(e.fmt, text, self.root / e.rel)
            except LabelParseError as exc:
                raise EditRejected(f"not a valid {e.fmt} entry: {exc.message}") from None
            return {"kind": "replace", "index": row, "grasp": g.tolist(), "fix_line": line, "text": text}

    def fix_line(self, sample: str, row: int, text: str, base_version: int, client: str = "local") -> Ack:
        """Fix one unparsable line (see :meth:`fix_op`), journaled and durable like any edit."""
        with self._lock:
            return self.edit(sample, self.fix_op(sample, row, text), base_version, client)

    def touched(self) -> list[str]:
        with self._lock:
            return [s for s, e in self._entries.items() if e.version > 0]

    # -- writing ----------------------------------------------------------------------------
    def edit(self, sample: str, op: dict[str, Any], base_version: int, client: str = "local") -> Ack:
        """Apply one op (see :func:`cmacf_viz.labels.state.apply_op`) durably."""
        with self._lock:
            snap = self.snapshot(sample)
            if base_version != snap.version:
                raise StaleEdit(sample, base_version, snap)
            new = apply_op(snap.state, op)
            if op.get("kind") == "replace" and isinstance(op.get("text"), str):  # a fix: write it as typed
                rows = list(new.rows)
                rows[op["index"]] = dataclasses.replace(rows[op["index"]], source=TYPED + op["text"])
                new = dataclasses.replace(new, rows=tuple(rows))
            return self._commit(sample, op, new, client)

    def restore(self, sample: str, state: SampleState, base_version: int, client: str,
                op: dict[str, Any]) -> Ack:
        """Set a whole state (undo/redo); versioned like any edit."""
        with self._lock:
            snap = self.snapshot(sample)
            if base_version != snap.version:
                raise StaleEdit(sample, base_version, snap)
            return self._commit(sample, op, state, client)

    def _commit(self, sample: str, op: dict[str, Any], new: SampleState, client: str) -> Ack:
        e = self._entry(sample)
        assert e.base is not None and e.base_state is not None and e.state is not None
        text = render(e.base, e.base_state, new)
        try:
            back = LabelFile.parse(text, self.root / e.rel, e.fmt, allow_empty=True)
        except DataError as exc:
            raise EditRejected(f"the edited label file would not read back: {exc}") from exc
        if not grasps_match(back.grasps(), new.grasps()):
            raise EditRejected("the edited label file would not read back as the edit (value out of range?)")
        if e.version == 0:
            self._snapshot_base(e)
        rec = self.journal.append(
            client=client, sample=sample, file=e.rel, format=e.fmt, op=_jsonable(op),
            before=e.state.to_json(), after=new.to_json(), version=e.version + 1,
            base_sha256=e.base_sha, extra={"file_sha256": sha256(encode_text(text))},
        )
        # Acknowledged from here on: the journal record is on disk.
        e.state, e.version, e.last_client = new, rec.version, client
        written = True
        try:
            self._write_file(e, text)
        except OSError:
            written = False  # replayed on the next open
        return Ack(rec, Snapshot(sample, new, e.version, e.rel, client), written)

    def _snapshot_base(self, e: _Entry) -> None:
        snap = self.base_dir / e.rel
        if not snap.exists():
            assert e.base is not None
            atomic_write_bytes(snap, e.base.to_bytes())

    def _write_file(self, e: _Entry, text: str) -> None:
        target = (self.root / e.rel) if self.overlay is None else (self.overlay / e.rel)
        data = encode_text(text)
        if target.exists() and target.read_bytes() == data:
            return
        atomic_write_bytes(target, data, backup=self.mode == "in-place")

    # -- recovery ---------------------------------------------------------------------------
    def _recover(self) -> RecoveryReport:
        rep = RecoveryReport(records=len(self.journal.records), torn_bytes=self.journal.dropped_tail)
        for rec in self.journal.records:
            sid = rec.sample if rec.sample in self._entries else self._by_rel.get(rec.file)
            if sid is None:
                rep.warnings.append(f"{self.journal_path}: seq {rec.seq}: sample {rec.sample} not in the dataset")
                continue
            e = self._entries[sid]
            if rec.version != e.version + 1:
                raise JournalError(self.journal_path, f"sample {sid}: version {rec.version} follows "
                                   f"{e.version}", line=rec.seq)
            try:
                e.state = SampleState.from_json(rec.after)
            except (ValueError, TypeError, IndexError) as exc:
                raise JournalError(self.journal_path, f"bad state: {exc}", line=rec.seq) from exc
            e.version, e.last_client = rec.version, rec.client
        for sid in self.touched():
            e = self._entries[sid]
            state = e.state
            self._load_base(e)
            e.state = state
            if e.base_sha and self.journal.records:
                first = next(r for r in self.journal.records if r.file == e.rel)
                if first.base_sha256 and first.base_sha256 != e.base_sha:
                    rep.warnings.append(f"{e.rel}: base file differs from the one the journal was made on")
            assert e.base is not None and e.base_state is not None and state is not None
            text = render(e.base, e.base_state, state)
            target = self.target_path(sid)
            if not target.exists() or target.read_bytes() != encode_text(text):
                self._write_file(e, text)
                rep.rewritten.append(e.rel)
        dirs = {self.target_path(s).parent for s in self.touched()}
        if self.overlay is not None and self.overlay.exists():
            dirs.add(self.overlay)
        for d in dirs:
            if d.exists():
                rep.stale_temps += len(remove_stale_temps(d) if d == self.overlay else _temps_in(d))
        if self.overlay is None or self.state_dir.parent != self.overlay:
            rep.stale_temps += len(remove_stale_temps(self.state_dir))  # base snapshots
        return rep

    def close(self) -> None:
        self.journal.close()
        with contextlib.suppress(OSError, ValueError):
            fcntl.flock(self._lockfile.fileno(), fcntl.LOCK_UN)
            self._lockfile.close()

    def __enter__(self) -> LabelStore:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _temps_in(directory: Path) -> list[Path]:
    """Stale temp files in one directory only (in-place mode: never walk the whole dataset)."""
    out = []
    for p in directory.glob(".*.tmp"):
        with contextlib.suppress(OSError):
            p.unlink()
            out.append(p)
    return out


def _jsonable(op: Any) -> Any:
    """Ops come from GUI callbacks: numpy scalars/arrays become plain JSON values."""
    if isinstance(op, dict):
        return {str(k): _jsonable(v) for k, v in op.items()}
    if isinstance(op, list | tuple):
        return [_jsonable(v) for v in op]
    if isinstance(op, np.ndarray):
        return _jsonable(op.tolist())
    if isinstance(op, np.generic):
        return op.item()
    if isinstance(op, float) and not math.isfinite(op):
        return None
    return op


__all__ = [
    "Ack",
    "EditRejected",
    "LabelStore",
    "Snapshot",
    "StaleEdit",
    "StoreLocked",
    "default_overlay_dir",
    "grasps_match",
    "render",
    "same_grasp",
]
