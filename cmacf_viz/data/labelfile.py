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

import math
import os
import re
import tempfile
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import numpy.typing as npt

from cmacf_viz.core.grasp import (
    corners_to_grasps,
    grasps_to_corners,
    grasps_to_jacquard,
    jacquard_to_grasps,
    valid_mask,
    wrap_angle,
)
from cmacf_viz.data.sample import LabelParseError, MissingFileError

FORMATS = ("cornell", "jacquard", "frames")
FRAMES_HEADER = "# cmacf-viz grasps v1: x y angle_deg opening jaw"
_FRAMES_MAGIC = "# cmacf-viz grasps v1"
FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True, slots=True, eq=False)
class LabelEntry:
    """One grasp of a label file.

    ``grasp`` is ``(5,)`` in our convention (NaN when invalid); ``first_line`` is 1-based;
    ``lines`` are the raw lines including their terminators; ``corners`` the Cornell corners
    as written in the file (``(4, 2)``), None for the other formats.
    """

    index: int
    grasp: FloatArray
    first_line: int
    n_lines: int
    valid: bool
    lines: tuple[str, ...]
    corners: FloatArray | None = None
    error: str | None = None  # set for an unparsable entry: what is wrong
    error_line: int | None = None  # the 1-based line the error is on

    @property
    def text(self) -> str:
        """The entry's raw lines without their terminators, joined by ``\\n``."""
        return "\n".join(_content(ln) for ln in self.lines)


@dataclass(frozen=True, slots=True)
class LineFinding:
    """A line that did not parse: ``path:line: message``; ``entry`` is the index it holds."""

    path: Path
    line: int
    message: str
    entry: int
    text: str

    def __str__(self) -> str:
        return f"{self.path}:{self.line}: {self.message}"


@dataclass(frozen=True, slots=True)
class _Chunk:
    """A run of raw lines: one entry (``entry`` set) or filler (blank lines, comments, header)."""

    lines: tuple[str, ...]
    entry: LabelEntry | None = None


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
                    bodies = entry_text_lines(self.format, typed[e.index]) if e.index in typed else self._format_lines(g)
                    out.append(_restyle(bodies, chunk.lines, None, self.newline))
            else:
                out.append(list(chunk.lines))
            is_entry.append(True)

        if new_rows:
            pos = max((k + 1 for k, ent in enumerate(is_entry) if ent), default=len(out))
            added = [_restyle(self._format_lines(g), template, self.newline) for g in new_rows]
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

    def _format_lines(self, g: FloatArray) -> list[str]:
        if self.format == "cornell":
            corners = grasps_to_corners(g[None])[0]
            return [f"{_trim(x, 3)} {_trim(y, 3)}" for x, y in corners]
        if self.format == "jacquard":
            x, y, theta, opening, jaw = grasps_to_jacquard(g[None])[0]
            return [";".join(_repr_round(v, d) for v, d in ((x, 5), (y, 5), (theta, 4), (opening, 4), (jaw, 4)))]
        x, y, a, opening, jaw = g
        return [" ".join([_trim(x, 3), _trim(y, 3), _trim(math.degrees(a), 4), _trim(opening, 3), _trim(jaw, 3)])]


# -- helpers shared by the parsers ---------------------------------------------------------------
def guess_label_format(path: Path) -> str:
    name = path.name.lower()
    if name.endswith(("cpos.txt", "cneg.txt")):
        return "cornell"
    if name.endswith("_grasps.txt") and _looks_jacquard(name):
        return "jacquard"
    return "frames"


def _looks_jacquard(name: str) -> bool:
    parts = name.split("_")
    return len(parts) >= 3 and parts[0].isdigit() and all(c in "0123456789abcdef" for c in parts[1])


def decode_text(data: bytes) -> str:
    """Label bytes as text; bytes that are not UTF-8 become lone surrogates, so the line they are
    on is reported (not the whole file) and :func:`encode_text` gives the same bytes back."""
    return data.decode("utf-8", "surrogateescape")


def encode_text(text: str) -> bytes:
    """The inverse of :func:`decode_text`."""
    return text.encode("utf-8", "surrogateescape")


def parse_entry_text(fmt: str, text: str, path: str | Path = "<input>") -> FloatArray:
    """One entry typed by a person (a Jacquard or frames line, or Cornell's 4 lines ``x y``;
    Cornell lines may also be separated by ``;`` or ``|``) as a ``(5,)`` grasp in our convention.
    Raises :class:`LabelParseError` (line numbers relative to ``text``) when it is not one
    finite, positive-size entry: what a fix in the editor must be."""
    p = Path(path)
    if fmt == "cornell":
        parts = entry_text_lines(fmt, text)
        if len(parts) != 4:
            raise LabelParseError(p, f"a Cornell rectangle is 4 corner lines 'x y', got {len(parts)}", 1)
        corners = np.asarray([_numbers(p, k + 1, s.split(), 2, "x y") for k, s in enumerate(parts)])
        g = corners_to_grasps(corners[None])[0]
    elif fmt in ("jacquard", "frames"):
        body = text.strip()
        if not body or "\n" in body:
            raise LabelParseError(p, "type exactly one line", 1)
        if fmt == "jacquard":
            vals = _numbers(p, 1, [f.strip() for f in body.split(";")], 5, "x;y;theta;opening;jaw")
            g = jacquard_to_grasps(np.asarray(vals)[None])[0]
        else:
            x, y, deg, opening, jaw = _numbers(p, 1, body.split(), 5, "x y angle_deg opening jaw")
            g = np.array([x, y, wrap_angle(math.radians(deg)) if math.isfinite(deg) else deg, opening, jaw])
    else:
        raise ValueError(f"unknown label format {fmt!r}; expected one of {FORMATS}")
    if not (np.all(np.isfinite(g)) and bool(valid_mask(g[None])[0])):
        raise LabelParseError(p, "not a valid grasp (non-finite values or zero size)", 1)
    return np.asarray(g, dtype=np.float64)


def entry_text_lines(fmt: str, text: str) -> list[str]:
    """The file lines of an entry typed as ``text`` (Cornell: its 4 corner lines, which may be
    typed separated by newlines, ``;`` or ``|``; the others: one line), stripped."""
    if fmt == "cornell":
        return [part.strip() for part in re.split(r"[\n;|]", text) if part.strip()]
    return [text.strip()]


def same_entry(a: FloatArray, b: FloatArray) -> bool:
    """The same grasp up to float noise and the angle's period (pi)."""
    d_ang = abs((float(a[2]) - float(b[2]) + math.pi / 2) % math.pi - math.pi / 2)
    return bool(np.allclose(a[[0, 1, 3, 4]], b[[0, 1, 3, 4]], rtol=0, atol=1e-6) and d_ang < 1e-6)


def split_lines(text: str) -> list[str]:
    """Split on ``\\n`` only, keeping terminators (``str.splitlines`` also splits on form feeds
    and other characters, which would not round-trip)."""
    parts = text.split("\n")
    lines = [p + "\n" for p in parts[:-1]]
    if parts[-1]:
        lines.append(parts[-1])
    return lines


def _terminator(line: str) -> str:
    if line.endswith("\r\n"):
        return "\r\n"
    return "\n" if line.endswith("\n") else ""


def _content(line: str) -> str:
    return line[: len(line) - len(_terminator(line))]


def _dominant_newline(lines: list[str], fmt: str) -> str:
    crlf = sum(line.endswith("\r\n") for line in lines)
    lf = sum(line.endswith("\n") for line in lines) - crlf
    if crlf == lf == 0:
        return "\r\n" if fmt == "jacquard" else "\n"
    return "\r\n" if crlf > lf else "\n"


def _line_of(data: bytes, needle: bytes) -> int:
    return data[: data.index(needle)].count(b"\n") + 1


def _set_last(out: list[list[str]], pos: int, fn: Callable[[str], str]) -> None:
    """Apply ``fn`` to the last line before chunk ``pos``."""
    for k in range(pos - 1, -1, -1):
        if out[k]:
            out[k][-1] = fn(out[k][-1])
            return


def _restyle(bodies: list[str], template: tuple[str, ...] | None, newline: str | None,
             fallback: str = "\n") -> list[str]:
    """Give new line bodies the leading/trailing whitespace of ``template``'s lines, and its
    terminators too when ``newline`` is None (a replacement in place). A replacement with more
    lines than it replaces (a fixed incomplete Cornell rectangle) ends its extra lines with
    ``fallback`` and its last line as the template's last line ended."""
    out = []
    for k, body in enumerate(bodies):
        if template and k < len(template):
            content = _content(template[k])
            lead = content[: len(content) - len(content.lstrip())]
            trail = content[len(content.rstrip()):]
            end = _terminator(template[k]) if newline is None else newline
            if newline is None and k < len(bodies) - 1 and not end:
                end = fallback  # more lines follow inside this entry
            out.append(lead + body + trail + end)
        elif newline is None and template:
            end = _terminator(template[-1]) if k == len(bodies) - 1 else (_terminator(template[-1]) or fallback)
            out.append(body + end)
        else:
            out.append(body + (newline or "\n"))
    return out


def _checked_grasp(g: npt.ArrayLike, what: str) -> FloatArray:
    arr = np.asarray(g, dtype=np.float64).reshape(-1)
    if arr.shape != (5,):
        raise ValueError(f"{what}: a grasp needs 5 values (x, y, angle, opening, jaw), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{what}: grasps written to a label file must be finite; delete invalid entries instead")
    return arr


def _trim(v: float, decimals: int) -> str:
    s = f"{float(v):.{decimals}f}"
    if "." in s:
        s = s.rstrip("0").rstrip(".")
    return "0" if s in ("-0", "") else s


def _repr_round(v: float, decimals: int) -> str:
    s = _trim(v, decimals)
    return s if "." in s else s + ".0"


def _numbers(path: Path, line_no: int, fields: list[str], expected: int, layout: str) -> list[float]:
    if len(fields) != expected:
        raise LabelParseError(path, f"expected {expected} fields '{layout}', got {len(fields)}", line_no)
    try:
        return [float(f) for f in fields]
    except ValueError:
        bad = next(f for f in fields if not _is_float(f))
        raise LabelParseError(path, f"not a number: {bad[:40]!r} (expected '{layout}')", line_no) from None


def _is_float(s: str) -> bool:
    try:
        float(s)
    except ValueError:
        return False
    return True


def _entry(path: Path, index: int, grasp: FloatArray, first: int, lines: list[str], warnings: list[str],
           corners: FloatArray | None = None) -> _Chunk:
    valid = bool(valid_mask(grasp[None])[0])
    if not valid:
        last = first + len(lines) - 1
        span = f"line {first}" if last == first else f"lines {first}-{last}"
        why = "non-finite values (NaN)" if not np.all(np.isfinite(grasp)) else "zero or negative size"
        warnings.append(f"{path}:{first}: grasp {index} ({span}) has {why}; kept as an invalid entry")
        if not np.all(np.isfinite(grasp)):
            grasp = np.full(5, np.nan)
    entry = LabelEntry(index, grasp, first, len(lines), valid, tuple(lines), corners)
    return _Chunk(tuple(lines), entry)


def _bad_entry(path: Path, index: int, first: int, lines: list[str], error_line: int, message: str,
               warnings: list[str]) -> _Chunk:
    """An entry that does not parse: kept verbatim as an invalid (NaN) entry, reported."""
    warnings.append(bad_line_warning(path, error_line, message, index))
    entry = LabelEntry(index, np.full(5, np.nan), first, len(lines), False, tuple(lines), None, message, error_line)
    return _Chunk(tuple(lines), entry)


BAD_LINE_MARK = "; kept as it is (invalid entry "


def bad_line_warning(path: Path, line: int, message: str, index: int) -> str:
    """The warning a sample carries for an unparsable line (the viewer's status shows it)."""
    return f"{path}:{line}: {message}{BAD_LINE_MARK}{index})"


_SURROGATE = re.compile("[\udc80-\udcff]")


def _not_utf8(path: Path, line_no: int, body: str) -> None:
    if not body.isascii() and _SURROGATE.search(body):  # decode_text's escapes of non-UTF-8 bytes
        raise LabelParseError(path, "not UTF-8 text", line_no)


# -- the three parsers -----------------------------------------------------------------------
def _parse_cornell(path: Path, raw: list[str], warnings: list[str]) -> list[_Chunk]:
    chunks: list[_Chunk] = []
    group: list[str] = []
    points: list[list[float]] = []
    errors: list[LabelParseError] = []  # of the rectangle being read: every bad line is named
    first = n = 0

    def bad(incomplete: str | None = None, suffix: str = "") -> None:
        """One unparsable entry for ``group``: the first bad line's message, the other bad lines
        with their numbers, then why the rectangle is incomplete (if it is)."""
        nonlocal n
        parts = [errors[0].message, *(f"line {e.line}: {e.message}" for e in errors[1:])] if errors else []
        if incomplete:
            parts.append(f"incomplete rectangle: {len(group)} of 4 corner lines {incomplete} "
                         "(a rectangle is 4 lines 'x y')")
        line = (errors[0].line or first) if errors else first
        chunks.append(_bad_entry(path, n, first, group, line, "; ".join(parts) + suffix, warnings))
        n += 1

    for no, line in enumerate(raw, start=1):
        body = _content(line).strip()
        if not body:
            if group:
                bad(incomplete=f"before the blank line {no}")
                group, points, errors = [], [], []
            chunks.append(_Chunk((line,)))
            continue
        if not group:
            first = no
        group.append(line)
        try:
            _not_utf8(path, no, body)
            points.append(_numbers(path, no, body.split(), 2, "x y"))
        except LabelParseError as exc:
            errors.append(exc)
        if len(group) == 4:
            if errors:
                bad(suffix=f" (in the rectangle of lines {first}-{no})")
            else:
                corners = np.asarray(points, dtype=np.float64)
                grasp = corners_to_grasps(corners[None])[0]
                chunks.append(_entry(path, n, grasp, first, group, warnings, corners))
                n += 1
            group, points, errors = [], [], []
    if group:
        bad(incomplete="at the end of the file")
    return chunks


def _parse_jacquard(path: Path, raw: list[str], warnings: list[str]) -> list[_Chunk]:
    chunks: list[_Chunk] = []
    n = 0
    for no, line in enumerate(raw, start=1):
        body = _content(line).strip()
        if not body:
            chunks.append(_Chunk((line,)))
            continue
        try:
            _not_utf8(path, no, body)
            vals = _numbers(path, no, [f.strip() for f in body.split(";")], 5, "x;y;theta;opening;jaw")
        except LabelParseError as exc:
            chunks.append(_bad_entry(path, n, no, [line], no, exc.message, warnings))
        else:
            grasp = jacquard_to_grasps(np.asarray(vals)[None])[0]
            chunks.append(_entry(path, n, grasp, no, [line], warnings))
        n += 1
    return chunks


def _parse_frames(path: Path, raw: list[str], warnings: list[str]) -> list[_Chunk]:
    chunks: list[_Chunk] = []
    n = 0
    seen_header = False
    for no, line in enumerate(raw, start=1):
        body = _content(line).strip()
        if not body:
            chunks.append(_Chunk((line,)))
            continue
        if not seen_header:
            if not body.startswith(_FRAMES_MAGIC):
                raise LabelParseError(path, f"missing header line {FRAMES_HEADER!r}", no)
            seen_header = True
            chunks.append(_Chunk((line,)))
            continue
        if body.startswith("#"):
            chunks.append(_Chunk((line,)))
            continue
        try:
            _not_utf8(path, no, body)
            x, y, deg, opening, jaw = _numbers(path, no, body.split(), 5, "x y angle_deg opening jaw")
        except LabelParseError as exc:
            chunks.append(_bad_entry(path, n, no, [line], no, exc.message, warnings))
        else:
            grasp = np.array([x, y, wrap_angle(math.radians(deg)) if math.isfinite(deg) else deg, opening, jaw])
            chunks.append(_entry(path, n, grasp, no, [line], warnings))
        n += 1
    if not seen_header:
        raise LabelParseError(path, f"empty label file (expected the header {FRAMES_HEADER!r})", 1 if raw else None)
    return chunks
