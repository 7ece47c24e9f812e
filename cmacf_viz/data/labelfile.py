"""Lossless grasp-label files: Cornell ``cpos/cneg``, Jacquard ``grasps.txt`` and our own
frames format.

Why a codec of its own: label files are hand-made research data. Reading one and writing it back
untouched must give the same bytes, and an edit must change only the lines of the entries it
touches, so ``git diff`` of a corrected dataset shows exactly the corrections. A
:class:`LabelFile` therefore keeps every raw line (with its trailing spaces and line terminator)
and re-serialises only what :meth:`LabelFile.with_changes` touches.

Written numbers (only for touched or new entries):

* Cornell: 4 lines ``x y`` per rectangle (corners from :func:`grasps_to_corners`), each number
  rounded to 3 decimals with trailing zeros and a bare ``.`` trimmed (``283``, ``286.999``).
* Jacquard: ``x;y;theta;opening;jaw`` with ``theta = -degrees(angle)``; x and y rounded to 5
  decimals, theta, opening and jaw to 4, trailing zeros trimmed but one decimal kept
  (``584.0``) -- what Python's ``repr(round(v, n))`` gives, which is how the originals look.
* Frames: ``x y angle_deg opening jaw`` after the header line :data:`FRAMES_HEADER`; angle in
  degrees in our convention (counter-clockwise on screen), 4 decimals; the others 3 decimals;
  trailing zeros trimmed.

A malformed line does not make the file unreadable: it becomes an *unparsable entry* (``error``
set, grasp NaN, valid False) that keeps its raw lines and its place, and is listed in
:attr:`LabelFile.findings`. An untouched unparsable entry is written back byte for byte; replacing
it (a fix) writes a well-formed line in its place, so the indices of the other entries never
move. Cornell rectangles are positional (4 non-blank lines each): a bad line spoils the
rectangle it is in, not the ones after it. Bytes that are not UTF-8 are carried through
``surrogateescape`` (see :func:`decode_text`) so they too survive a save. Only whole-file
problems still raise :class:`LabelParseError`: unreadable, binary (NUL bytes), empty where not
allowed, a frames file without its header.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import numpy.typing as npt

from cmacf_viz.data.labelparse import (
    BAD_LINE_MARK,
    FORMATS,
    FRAMES_HEADER,
    FloatArray,
    LabelEntry,
    LineFinding,
    _Chunk,
    _dominant_newline,
    _line_of,
    _parse_cornell,
    _parse_frames,
    _parse_jacquard,
    _terminator,
    bad_line_warning,
    decode_text,
    entry_text_lines,
    guess_label_format,
    parse_entry_text,
    same_entry,
    split_lines,
)
from cmacf_viz.data.labelwrite import _checked_grasp, _restyle, _set_last, encode_text, format_lines
from cmacf_viz.data.sample import LabelParseError, MissingFileError

# The parsing and writing halves live in labelparse / labelwrite; these names stay importable here.
__all__ = ["BAD_LINE_MARK", "FORMATS", "FRAMES_HEADER", "LabelEntry", "LabelFile", "LineFinding",
           "bad_line_warning", "decode_text", "encode_text", "entry_text_lines", "format_lines",
           "guess_label_format", "parse_entry_text", "same_entry", "split_lines"]


@dataclass(frozen=True, slots=True, eq=False)
class LabelFile:
    """A parsed label file that can render itself back byte for byte."""

    path: Path
    format: str
    chunks: tuple[_Chunk, ...]
    newline: str = "\n"
    warnings: list[str] = field(default_factory=list)

    # -- reading -----------------------------------------------------------------------------
    @classmethod
    def read(cls, path: str | Path, fmt: str | None = None, *, allow_empty: bool = False) -> LabelFile:
        """Read ``path`` (format guessed from its name when ``fmt`` is None)."""
        p = Path(path)
        fmt = fmt or guess_label_format(p)
        try:
            data = p.read_bytes()
        except FileNotFoundError:
            raise MissingFileError(p, "label file not found") from None
        except OSError as exc:
            raise LabelParseError(p, f"cannot read label file: {exc.strerror or exc}") from None
        if b"\x00" in data:
            raise LabelParseError(p, "binary data (NUL bytes) in a label file", _line_of(data, b"\x00"))
        return cls.parse(decode_text(data), p, fmt, allow_empty=allow_empty)

    @classmethod
    def parse(cls, text: str, path: str | Path, fmt: str, *, allow_empty: bool = False) -> LabelFile:
        """Parse ``text`` (named ``path`` in errors and warnings) as format ``fmt``.

        ``allow_empty``: a Cornell or Jacquard file without a single entry is an error unless
        set (a frames file with just its header is always fine: it says "no grasps").
        """
        if fmt not in FORMATS:
            raise ValueError(f"unknown label format {fmt!r}; expected one of {FORMATS}")
        p = Path(path)
        raw = split_lines(text)
        warnings: list[str] = []
        parser = {"cornell": _parse_cornell, "jacquard": _parse_jacquard, "frames": _parse_frames}[fmt]
        chunks = parser(p, raw, warnings)
        n_entries = sum(c.entry is not None for c in chunks)
        if n_entries == 0 and fmt != "frames" and not allow_empty:
            what = "empty label file" if not text.strip() else "no grasps in label file"
            raise LabelParseError(p, what, 1 if raw else None)
        return cls(p, fmt, tuple(chunks), _dominant_newline(raw, fmt), warnings)

    @classmethod
    def empty(cls, path: str | Path, fmt: str, newline: str | None = None) -> LabelFile:
        """A label file with no entries (frames: just the header), to append to."""
        if fmt not in FORMATS:
            raise ValueError(f"unknown label format {fmt!r}; expected one of {FORMATS}")
        nl = newline or ("\r\n" if fmt == "jacquard" else "\n")
        chunks = (_Chunk((FRAMES_HEADER + nl,)),) if fmt == "frames" else ()
        return cls(Path(path), fmt, chunks, nl, [])

    @classmethod
    def from_grasps(cls, path: str | Path, fmt: str, grasps: npt.ArrayLike, newline: str | None = None) -> LabelFile:
        """A new file holding ``grasps`` (``(N, 5)``, our convention) in format ``fmt``."""
        g = np.asarray(grasps, dtype=np.float64).reshape(-1, 5)
        return cls.empty(path, fmt, newline).with_changes(append=list(g))

    # -- views -------------------------------------------------------------------------------
    @property
    def entries(self) -> list[LabelEntry]:
        return [c.entry for c in self.chunks if c.entry is not None]

    def __len__(self) -> int:
        return sum(c.entry is not None for c in self.chunks)

    def grasps(self) -> FloatArray:
        """``(N, 5)`` in file order; invalid entries are NaN rows (indices match the file)."""
        ents = self.entries
        if not ents:
            return np.zeros((0, 5), dtype=np.float64)
        return np.stack([e.grasp for e in ents]).astype(np.float64)

    @property
    def findings(self) -> list[LineFinding]:
        """Every unparsable entry, in file order (a file that reads cleanly has none)."""
        return [LineFinding(self.path, e.error_line or e.first_line, e.error, e.index, e.text)
                for e in self.entries if e.error is not None]

    @property
    def n_valid(self) -> int:
        return sum(e.valid for e in self.entries)

    @property
    def n_invalid(self) -> int:
        return sum(not e.valid for e in self.entries)

    def render(self) -> str:
        """The file's text; exactly the original when nothing was changed."""
        return "".join(line for c in self.chunks for line in c.lines)

    def to_bytes(self) -> bytes:
        """:meth:`render` as the file's bytes (non-UTF-8 bytes of the original restored)."""
        return encode_text(self.render())

    def write(self, path: str | Path | None = None) -> Path:
        """Write :meth:`render` to ``path`` (default: where it was read) atomically."""
        target = Path(path) if path is not None else self.path
        target.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
        try:
            with os.fdopen(fd, "wb") as fh:
                fh.write(self.to_bytes())
            os.replace(tmp, target)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise
        return target

    # -- editing -----------------------------------------------------------------------------
    def with_changes(
        self,
        replace: Mapping[int, npt.ArrayLike] | None = None,
        delete: Iterable[int] = (),
        append: Iterable[npt.ArrayLike] = (),
        replace_text: Mapping[int, str] | None = None,
    ) -> LabelFile:
        """A new file with entries replaced, deleted and appended (indices are this file's).

        Untouched lines stay byte-identical and in order. A replaced entry keeps the leading
        and trailing whitespace and terminators of its old lines; a replacement equal to the
        current grasp is a no-op. New entries go after the last entry and copy its whitespace;
        if the file ended without a final newline, the line before them gains one and the new
        last line again has none. ``replace_text`` gives, for some replaced entries, the text a
        person typed for them (see :func:`parse_entry_text`): written as typed (stripped, the
        old lines' whitespace and terminators kept) instead of in our number format; it must
        parse to the replacement grasp (ValueError otherwise).
        """
        replace = dict(replace or {})
        delete = set(delete)
        n = len(self)
        for i in [*replace, *delete]:
            if not 0 <= i < n:
                raise IndexError(f"{self.path}: no label entry {i} (file has {n})")
        if set(replace) & delete:
            raise ValueError(f"entries both replaced and deleted: {sorted(set(replace) & delete)}")
        new_rows = [_checked_grasp(g, "append") for g in append]
        typed = dict(replace_text or {})
        for i, text in typed.items():
            if i not in replace:
                raise ValueError(f"replace_text[{i}] without a replacement grasp")
            if not same_entry(parse_entry_text(self.format, text, self.path), _checked_grasp(replace[i], "replace")):
                raise ValueError(f"replace_text[{i}] {text!r} does not give the replacement grasp")

        out: list[list[str]] = []
        is_entry: list[bool] = []
        template: tuple[str, ...] | None = None
        open_tail = False  # the last kept entry is an incomplete Cornell rectangle, kept as it is
        for chunk in self.chunks:
            e = chunk.entry
            if e is None:
                out.append(list(chunk.lines))
                is_entry.append(False)
                continue
            template = chunk.lines
            if e.index in delete:
                continue
            open_tail = self.format == "cornell" and e.error is not None and e.n_lines < 4 and e.index not in replace
            if e.index in replace:
                g = _checked_grasp(replace[e.index], f"replace[{e.index}]")
                if e.valid and np.array_equal(g, e.grasp):
                    out.append(list(chunk.lines))
                else:
                    bodies = entry_text_lines(self.format, typed[e.index]) if e.index in typed else format_lines(self.format, g)
                    out.append(_restyle(bodies, chunk.lines, None, self.newline))
            else:
                out.append(list(chunk.lines))
            is_entry.append(True)

        if new_rows:
            pos = max((k + 1 for k, ent in enumerate(is_entry) if ent), default=len(out))
            added = [_restyle(format_lines(self.format, g), template, self.newline) for g in new_rows]
            if open_tail:  # a blank line closes it, or the new corners would complete it
                added.insert(0, [self.newline])
            before = [ln for chunk_lines in out[:pos] for ln in chunk_lines]
            after_lines = [ln for chunk_lines in out[pos:] for ln in chunk_lines]
            if not after_lines and before and not _terminator(before[-1]):
                # The original had no final newline: keep it that way at the new end.
                _set_last(out, pos, lambda s: s + self.newline)
                last = added[-1]
                last[-1] = last[-1][: len(last[-1]) - len(_terminator(last[-1]))]
            out[pos:pos] = added
            is_entry[pos:pos] = [True] * len(added)

        text = "".join(line for chunk_lines in out for line in chunk_lines)
        return LabelFile.parse(text, self.path, self.format, allow_empty=True)
