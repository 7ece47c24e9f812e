"""PCD headers and the Cornell point-cloud ``.txt`` (PCD v.7, ascii): fast parse, depth image,
writer.

Why a parser of our own: open3d drops Cornell's ``index`` field in its legacy reader and its
tensor reader is slower than a columnar CSV parse, and a per-line Python loop (what the
community ``d.tiff`` tool does) takes about half a second per scene. We hand the body to
pyarrow's multithreaded CSV reader (pyarrow comes with rerun-sdk); without pyarrow a numpy
split-and-convert fallback is used. Errors are located with a slow scan only once the fast path
has failed, so the line number in the error is exact.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt

from cmacf_viz.data.sample import DataError, MissingFileError

CORNELL_SHAPE = (480, 640)
CORNELL_FIELDS = ("x", "y", "z", "rgb", "index")


class PointCloudParseError(DataError):
    """A point-cloud file that cannot be parsed (bad header, garbage, truncated, bad index)."""


@dataclass(frozen=True, slots=True)
class PcdHeader:
    """The parsed header of a ``.pcd`` file. ``body_offset`` is the byte where data starts and
    ``n_lines`` the number of header lines (comments included)."""

    fields: tuple[str, ...]
    sizes: tuple[int, ...]
    types: tuple[str, ...]
    counts: tuple[int, ...]
    width: int
    height: int
    points: int
    data: str
    body_offset: int
    n_lines: int

    @property
    def organised(self) -> bool:
        return self.height > 1


def parse_pcd_header(path: str | Path, data: bytes | None = None) -> PcdHeader:
    """Parse a PCD header (ascii or binary file: the header is always text)."""
    p = Path(path)
    if data is None:
        data = _read(p, limit=1 << 16)
    values: dict[str, list[str]] = {}
    offset = 0
    n_lines = 0
    while offset < len(data):
        end = data.find(b"\n", offset)
        end = len(data) if end < 0 else end + 1
        n_lines += 1
        line = data[offset:end].decode("ascii", errors="replace").strip()
        offset = end
        if not line or line.startswith("#"):
            continue
        key, *rest = line.split()
        values[key.upper()] = rest
        if key.upper() == "DATA":
            break
    else:
        raise PointCloudParseError(p, "no 'DATA' line: not a PCD file or a truncated header", n_lines or None)
    fields = tuple(values.get("FIELDS", []))
    if not fields:
        raise PointCloudParseError(p, "PCD header has no FIELDS line", n_lines)
    try:
        sizes = tuple(int(v) for v in values.get("SIZE", ["4"] * len(fields)))
        counts = tuple(int(v) for v in values.get("COUNT", ["1"] * len(fields)))
        width = int(values.get("WIDTH", ["0"])[0])
        height = int(values.get("HEIGHT", ["1"])[0])
        points = int(values.get("POINTS", [str(width * height)])[0])
    except (ValueError, IndexError):
        raise PointCloudParseError(p, "PCD header has a non-integer SIZE/COUNT/WIDTH/HEIGHT/POINTS", n_lines) from None
    types = tuple(values.get("TYPE", ["F"] * len(fields)))
    if not (len(sizes) == len(types) == len(counts) == len(fields)):
        raise PointCloudParseError(p, "PCD header: FIELDS, SIZE, TYPE and COUNT differ in length", n_lines)
    data_kind = (values.get("DATA") or ["?"])[0].lower()
    return PcdHeader(fields, sizes, types, counts, width, height, points, data_kind, offset, n_lines)


def read_pcd_ascii(path: str | Path, fields: tuple[str, ...] | None = None, int_fields: tuple[str, ...] = (),
                   float_dtype: type[np.floating] = np.float64) -> tuple[PcdHeader, dict[str, npt.NDArray]]:
    """Parse an ascii PCD (one value per field and point) into ``{field: (N,) float_dtype}``
    (only ``fields`` when given: the others are tokenised but not converted; ``int_fields``
    come back as int64, which parses faster than floats; ``float32`` converts about 10 % faster
    and is exact enough for 7-digit ascii values)."""
    p = Path(path)
    data = _read(p)  # not mmap: a file truncated while mapped kills the process (SIGBUS)
    header = parse_pcd_header(p, data)
    if header.data != "ascii":
        raise PointCloudParseError(p, f"expected 'DATA ascii', got 'DATA {header.data}'", header.n_lines)
    if any(c != 1 for c in header.counts):
        raise PointCloudParseError(p, "only COUNT 1 fields are supported in ascii point clouds", header.n_lines)
    wanted = header.fields if fields is None else fields
    missing = [f for f in wanted if f not in header.fields]
    if missing:
        raise PointCloudParseError(p, f"point cloud lacks field(s) {', '.join(missing)}; has {' '.join(header.fields)}",
                                   header.n_lines)
    body = memoryview(data)[header.body_offset:]  # no copy of a 10 MB body
    cols = (_parse_body(body, header.fields, wanted, int_fields, float_dtype) if header.points
            else {f: np.zeros(0, dtype=float_dtype) for f in wanted})
    if cols is None or any(len(c) != header.points for c in cols.values()):
        line, msg = _locate_error(bytes(body), len(header.fields), header)
        raise PointCloudParseError(p, msg, line)
    return header, cols


def pcd_to_depth(path: str | Path, shape: tuple[int, int] = CORNELL_SHAPE) -> npt.NDArray[np.float32]:
    """A Cornell point-cloud ``.txt`` to a depth image in metres (NaN where no point).

    depth = |(x, y, z)| / 1000 (mm to m, distance from the robot-base origin, as the community
    ``d.tiff`` files); pixel = ``index`` 0-based, row = index // width, col = index % width.
    Coordinates are parsed as float32 (about 10 % faster than float64; the ascii values carry 7
    significant digits) and the distance is taken in float64: the depth is within one float32
    ulp (0.24 um at 2 m) of a float64 parse.
    """
    p = Path(path)
    header, cols = read_pcd_ascii(p, ("x", "y", "z", "index"), int_fields=("index",), float_dtype=np.float32)
    h, w = shape
    idx = cols["index"]
    row = _first_bad_index(idx, h * w)
    if row is not None:
        raise PointCloudParseError(
            p, f"pixel index {idx[row]:g} is not an integer in 0..{h * w - 1} ({w}x{h} image)", header.n_lines + row + 1
        )
    x, y, z = cols["x"], cols["y"], cols["z"]
    dist = np.square(x, dtype=np.float64)
    dist += np.square(y, dtype=np.float64)
    dist += np.square(z, dtype=np.float64)
    np.sqrt(dist, out=dist)
    dist *= 1e-3
    depth = np.full(h * w, np.nan, dtype=np.float32)
    depth[idx.astype(np.intp, copy=False)] = dist
    return depth.reshape(h, w)


def _first_bad_index(idx: npt.NDArray, n: int) -> int | None:
    """Row of the first index that is not an integer in ``0..n-1`` (two reductions on the clean
    integer path, the element-wise scan only to name the row)."""
    if idx.size == 0 or (idx.dtype.kind in "iu" and idx.min() >= 0 and idx.max() < n):
        return None
    bad = (idx < 0) | (idx >= n)
    if idx.dtype.kind == "f":
        bad |= idx != np.floor(idx)
    rows = np.flatnonzero(bad)
    return int(rows[0]) if rows.size else None


def write_cornell_pcd(path: str | Path, xyz_mm: npt.ArrayLike, index: npt.ArrayLike,
                      rgb: npt.ArrayLike | None = None) -> Path:
    """Write points in the Cornell ``.txt`` layout (header as in the real files, ``%.7g``)."""
    p = Path(path)
    xyz = np.asarray(xyz_mm, dtype=np.float64).reshape(-1, 3)
    idx = np.asarray(index, dtype=np.int64).reshape(-1)
    if len(idx) != len(xyz):
        raise ValueError(f"{len(xyz)} points but {len(idx)} indices")
    colour = np.zeros(len(xyz)) if rgb is None else np.asarray(rgb, dtype=np.float64).reshape(-1)
    n = len(xyz)
    header = (
        "# .PCD v.7 - Point Cloud Data file format\n"
        "FIELDS x y z rgb index\nSIZE 4 4 4 4 4\nTYPE F F F F U\nCOUNT 1 1 1 1 1\n"
        f"WIDTH {n}\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {n}\nDATA ascii\n"
    )
    p.parent.mkdir(parents=True, exist_ok=True)
    with p.open("w", newline="\n") as fh:
        fh.write(header)
        if n:
            table = np.column_stack([xyz, colour, idx.astype(np.float64)])
            np.savetxt(fh, table, fmt=["%.7g", "%.7g", "%.7g", "%.7g", "%d"])
    return p


# -- internals -----------------------------------------------------------------------------------
def _read(p: Path, limit: int | None = None) -> bytes:
    try:
        with p.open("rb") as fh:
            return fh.read() if limit is None else fh.read(limit)
    except FileNotFoundError:
        raise MissingFileError(p, "point-cloud file not found") from None
    except OSError as exc:
        raise PointCloudParseError(p, f"cannot read: {exc.strerror or exc}") from None


def _parse_body(body: memoryview, fields: tuple[str, ...], wanted: tuple[str, ...], int_fields: tuple[str, ...] = (),
                float_dtype: type[np.floating] = np.float64) -> dict[str, npt.NDArray] | None:
    """Fast path: columns of the body; None when it is not a clean table."""
    try:
        import pyarrow as pa
        import pyarrow.csv as pcsv
    except ImportError:  # pragma: no cover - pyarrow ships with rerun-sdk
        return _parse_body_numpy(body, fields, wanted, float_dtype)
    names = [f"c{k}" for k in range(len(fields))]
    keep = [names[fields.index(f)] for f in wanted]
    arrow_float = pa.from_numpy_dtype(np.dtype(float_dtype))
    try:
        tab = pcsv.read_csv(
            pa.py_buffer(body),
            read_options=pcsv.ReadOptions(column_names=names, use_threads=True),
            parse_options=pcsv.ParseOptions(delimiter=" ", quote_char=False, double_quote=False,
                                            escape_char=False, ignore_empty_lines=True),
            convert_options=pcsv.ConvertOptions(column_types={c: pa.int64() if f in int_fields else arrow_float
                                                              for f, c in zip(wanted, keep, strict=True)},
                                                include_columns=keep,
                                                check_utf8=False, null_values=[]),
        )
    except (pa.ArrowInvalid, pa.ArrowTypeError):
        # Irregular spacing, tabs, odd tokens: the whitespace-tolerant numpy path decides.
        return _parse_body_numpy(body, fields, wanted, float_dtype)
    return {f: tab.column(c).combine_chunks().to_numpy() for f, c in zip(wanted, keep, strict=True)}


def _parse_body_numpy(body: memoryview, fields: tuple[str, ...], wanted: tuple[str, ...],
                      float_dtype: type[np.floating] = np.float64) -> dict[str, npt.NDArray] | None:
    try:
        flat = np.array(bytes(body).split(), dtype=float_dtype)
    except ValueError:
        return None
    if flat.size % len(fields):
        return None
    table = flat.reshape(-1, len(fields))
    return {f: table[:, fields.index(f)] for f in wanted}


def _locate_error(body: bytes, n_fields: int, header: PcdHeader) -> tuple[int, str]:
    """Slow scan for the first bad line (only after the fast path failed)."""
    rows = 0
    line_no = header.n_lines
    for line_no, raw in enumerate(body.split(b"\n"), start=header.n_lines + 1):
        parts = raw.split()
        if not parts:
            continue
        if len(parts) != n_fields:
            return line_no, f"expected {n_fields} values ({' '.join(header.fields)}), got {len(parts)}"
        try:
            [float(v) for v in parts]
        except ValueError:
            bad = next(v for v in parts if not _is_float(v))
            return line_no, f"not a number: {bad[:40].decode('ascii', 'replace')!r}"
        rows += 1
    if rows < header.points:
        return line_no, f"truncated: header says POINTS {header.points}, file has {rows} points"
    return line_no, f"header says POINTS {header.points}, file has {rows} points"


def _is_float(v: bytes) -> bool:
    try:
        float(v)
    except ValueError:
        return False
    return True
