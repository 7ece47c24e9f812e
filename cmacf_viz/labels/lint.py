"""Label linter: the mistakes hand-made grasp labels contain, each reported with file:line.

Kinds: ``parse-error`` (a line that does not parse, one finding per line, or a file that does
not read at all), ``nan`` (non-finite corners or values),
``zero-area``, ``non-rectangular`` (Cornell corners that do not form a rectangle),
``out-of-image``, ``duplicate``, ``implausible-size``. Findings are plain dicts
``{file, line, kind, message}`` (the ``labels lint --json`` contract).
"""

from __future__ import annotations

import math
import struct
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt

from cmacf_viz.core.grasp import angle_difference, grasps_to_corners
from cmacf_viz.data.labelfile import LabelFile
from cmacf_viz.data.sample import DataError
from cmacf_viz.labels.tree import find_label_files

KINDS = ("parse-error", "nan", "zero-area", "non-rectangular", "out-of-image", "duplicate",
         "implausible-size")

# Hand-clicked Cornell corners are a few pixels off; these flag clear mistakes only.
RIGHT_ANGLE_TOL_DEG = 12.0
EDGE_MISMATCH_TOL = (3.0, 0.2)  # pixels, fraction: opposite edges may differ by the larger one
DUP_POS_TOL = 0.5
DUP_ANGLE_TOL_DEG = 0.5
MIN_OPENING, MIN_JAW = 2.0, 1.0
MAX_SIZE_FRACTION = 0.75  # of the image's longer side
MAX_SIZE_UNKNOWN = 1500.0
OUTSIDE_TOL = 2.0  # pixels a corner may lie outside the image


@dataclass(frozen=True, slots=True)
class Finding:
    file: str
    line: int | None
    kind: str
    message: str

    def as_dict(self) -> dict[str, object]:
        return asdict(self)

    def __str__(self) -> str:
        where = f"{self.file}:{self.line}" if self.line is not None else self.file
        return f"{where}: {self.kind}: {self.message}"


@dataclass(frozen=True, slots=True)
class Problem:
    """A finding about row ``index`` of a grasp array (no file): what the editor shows."""

    index: int
    kind: str
    message: str


def _quad_problem(c: npt.NDArray[np.float64]) -> str | None:
    edges = np.roll(c, -1, axis=0) - c
    lengths = np.hypot(edges[:, 0], edges[:, 1])
    if np.any(lengths < 1e-9):
        return None  # degenerate: reported as zero-area
    cosines = [abs(float(np.dot(edges[k], edges[(k + 1) % 4]) / (lengths[k] * lengths[(k + 1) % 4])))
               for k in range(4)]
    worst = max(math.degrees(math.asin(min(1.0, v))) for v in cosines)
    abs_tol, rel_tol = EDGE_MISMATCH_TOL
    mism = [abs(lengths[k] - lengths[k + 2]) for k in (0, 1)]
    lim = [max(abs_tol, rel_tol * max(lengths[k], lengths[k + 2])) for k in (0, 1)]
    if worst > RIGHT_ANGLE_TOL_DEG:
        return f"corner angle off a right angle by {worst:.1f} deg (corners {np.round(c, 1).tolist()})"
    if mism[0] > lim[0] or mism[1] > lim[1]:
        return (f"opposite edges differ: {lengths[0]:.1f} vs {lengths[2]:.1f} px and "
                f"{lengths[1]:.1f} vs {lengths[3]:.1f} px")
    return None


def _polygon_areas(c: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
    """Shoelace areas of ``(N, 4, 2)`` quadrilaterals."""
    x, y = c[..., 0], c[..., 1]
    return 0.5 * np.abs((x * np.roll(y, -1, axis=-1)).sum(-1) - (y * np.roll(x, -1, axis=-1)).sum(-1))


def lint_grasps(grasps: npt.ArrayLike, image_size: tuple[int, int] | None = None,
                corners: list[npt.NDArray[np.float64] | None] | None = None) -> list[Problem]:
    """Problems of ``(N, 5)`` grasps; ``image_size = (height, width)``; ``corners`` are the
    corners as written (Cornell), used for the rectangle check."""
    g = np.asarray(grasps, dtype=np.float64).reshape(-1, 5)
    out: list[Problem] = []
    finite = np.asarray(np.isfinite(g).all(axis=1), dtype=np.bool_)
    if corners is not None:
        finite &= np.array([c is None or bool(np.isfinite(c).all()) for c in corners], dtype=bool)
    max_size = MAX_SIZE_UNKNOWN if image_size is None else MAX_SIZE_FRACTION * max(image_size)
    # Corners and areas of every finite row at once: the editor lints the shown sample on each
    # step, and per-row calls took a third of a warm step on the demo (175 grasps a scene).
    quads = np.zeros((len(g), 4, 2))
    rows = np.flatnonzero(finite)
    if rows.size:
        quads[rows] = grasps_to_corners(g[rows])
    written = [int(r) for r in rows if corners is not None and corners[r] is not None]
    for r in written:
        quads[r] = np.asarray(corners[r], dtype=np.float64)  # type: ignore[index]
    areas = _polygon_areas(quads)
    for i in range(len(g)):
        if not finite[i]:
            out.append(Problem(i, "nan", "non-finite values (NaN corners): the whole rectangle is invalid"))
            continue
        x, y, a, o, j = g[i]
        quad = quads[i]
        if o <= 1e-6 or j <= 1e-6 or areas[i] <= 1e-6:
            out.append(Problem(i, "zero-area", f"zero-area rectangle (opening {o:.3g} px, jaw {j:.3g} px)"))
            continue
        if corners is not None and corners[i] is not None:
            why = _quad_problem(quad)
            if why:
                out.append(Problem(i, "non-rectangular", why))
        if o < MIN_OPENING or j < MIN_JAW:
            out.append(Problem(i, "implausible-size", f"tiny rectangle: opening {o:.2f} px, jaw {j:.2f} px"))
        elif o > max_size or j > max_size:
            out.append(Problem(i, "implausible-size",
                               f"huge rectangle: opening {o:.1f} px, jaw {j:.1f} px (limit {max_size:.0f})"))
        if image_size is not None:
            h, w = image_size
            if not (-0.5 <= x <= w - 0.5 and -0.5 <= y <= h - 0.5):
                out.append(Problem(i, "out-of-image", f"centre ({x:.1f}, {y:.1f}) outside the {w}x{h} image"))
            else:
                lo = quad.min(axis=0)
                hi = quad.max(axis=0)
                over = max(-0.5 - lo[0], -0.5 - lo[1], hi[0] - (w - 0.5), hi[1] - (h - 0.5))
                if over > OUTSIDE_TOL:
                    out.append(Problem(i, "out-of-image", f"corners reach {over:.1f} px outside the {w}x{h} image"))
    out.extend(_duplicates(g, finite))
    out.sort(key=lambda p: p.index)
    return out


def _duplicates(g: npt.NDArray[np.float64], finite: npt.NDArray[np.bool_]) -> list[Problem]:
    idx = np.flatnonzero(finite)
    if len(idx) < 2:
        return []
    v = g[idx]
    pos = np.abs(v[:, None, [0, 1, 3, 4]] - v[None, :, [0, 1, 3, 4]]).max(axis=2) <= DUP_POS_TOL
    ang = angle_difference(v[:, None, 2], v[None, :, 2]) <= math.radians(DUP_ANGLE_TOL_DEG)
    same = np.triu(pos & ang, k=1)
    out = []
    seen: set[int] = set()
    for a, b in zip(*np.nonzero(same), strict=True):
        if int(idx[b]) in seen:
            continue
        seen.add(int(idx[b]))
        out.append(Problem(int(idx[b]), "duplicate", f"duplicate of grasp {int(idx[a])}"))
    return out


# -- files ----------------------------------------------------------------------------------
def png_size(path: Path) -> tuple[int, int] | None:
    """``(height, width)`` from a PNG header without decoding the image."""
    try:
        with open(path, "rb") as fh:
            head = fh.read(24)
    except OSError:
        return None
    if len(head) < 24 or head[:8] != b"\x89PNG\r\n\x1a\n" or head[12:16] != b"IHDR":
        return None
    w, h = struct.unpack(">II", head[16:24])
    return int(h), int(w)


def image_for_label(path: Path) -> Path | None:
    """The RGB image a label file belongs to, by the formats' naming rules."""
    name = path.name
    candidates = []
    if name.endswith("cpos.txt"):
        candidates.append(path.with_name(name[: -len("cpos.txt")] + "r.png"))
    if name.endswith("_grasps.txt"):
        candidates.append(path.with_name(name[: -len("_grasps.txt")] + "_RGB.png"))
    if name.endswith("_grasps.txt"):  # frames: <stem>_grasps.txt next to <stem>_rgb.png
        candidates.append(path.with_name(name[: -len("_grasps.txt")] + "_rgb.png"))
    stem = path.name.split(".")[0]
    candidates += [path.with_name(stem + s) for s in ("_rgb.png", ".png", "_RGB.png")]
    candidates.append(path.parent / "rgb.png")
    return next((c for c in candidates if c.exists()), None)


def lint_file(path: Path, fmt: str | None = None, image_size: tuple[int, int] | None = None,
              display: str | None = None) -> list[Finding]:
    """Lint one label file; ``display`` is the name findings use (default: the path)."""
    path = Path(path)
    name = display or str(path)
    try:
        lf = LabelFile.read(path, fmt, allow_empty=True)
    except DataError as exc:
        return [Finding(name, exc.line, "parse-error", exc.message)]
    if image_size is None:
        img = image_for_label(path)
        image_size = png_size(img) if img is not None else None
    ents = lf.entries
    corners = [e.corners for e in ents] if lf.format == "cornell" else None
    out = [(f.entry, Finding(name, f.line, "parse-error", f.message)) for f in lf.findings]
    bad = {k for k, _ in out}  # an unparsable entry is NaN: report it once, as what it is
    out += [(p.index, Finding(name, ents[p.index].first_line, p.kind, p.message))
            for p in lint_grasps(lf.grasps(), image_size, corners) if p.index not in bad]
    out.sort(key=lambda t: (t[1].line or 0, t[0]))
    return [f for _, f in out]


class NoLabelFiles(DataError):
    """A directory without a single label file (a wrong path, not a clean dataset)."""


def lint_path(path: Path) -> list[Finding]:
    """Lint a label file or every label file under a dataset directory (every finding of every
    file). Raises :class:`NoLabelFiles` for a directory that holds none."""
    path = Path(path)
    root = path if path.is_dir() else path.parent
    files = find_label_files(path)
    if not files:
        raise NoLabelFiles(path, "no label files found (Cornell pcd*cpos.txt, Jacquard *_grasps.txt "
                                 "or frames *.txt with the cmacf-viz header)")
    out: list[Finding] = []
    for p, fmt in files:
        out.extend(lint_file(p, fmt, display=p.relative_to(root).as_posix() if path.is_dir() else str(p)))
    return out
