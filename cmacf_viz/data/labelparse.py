"""Reading label text: the entries and findings of a label file, the three parsers (Cornell,
Jacquard, frames) and the line helpers they share, and an entry typed by a person.

Split out of :mod:`cmacf_viz.data.labelfile` (which re-exports the public names); see that
module's docstring for the lossless guarantee these parsers keep.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt

from cmacf_viz.core.grasp import corners_to_grasps, jacquard_to_grasps, valid_mask, wrap_angle
from cmacf_viz.data.sample import LabelParseError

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
