"""Point clouds (``.pcd`` / ``.ply``, read by open3d, imported lazily) as RGB-D samples.

* Organised clouds (a PCD header with ``HEIGHT > 1``) are images already: depth = z of each
  point, RGB = its colour (None when the cloud has none), missing points (NaN, z <= 0) -> NaN.
  Intrinsics, when not given, are fitted from the points (``u = fx x/z + cx``, least squares;
  kept only if the fit is within 0.5 px RMS, else None).
* Unorganised clouds (every ``.ply``; PCDs with ``HEIGHT 1``) are projected with z-buffering
  (nearest point wins a pixel). Intrinsics come from ``intrinsics`` (argument), then
  ``<stem>_intrinsics.json`` or ``intrinsics.json`` beside the file; otherwise they are
  estimated: a pinhole of ``image_size`` (640x480) with a 60 deg horizontal field of view,
  looking down +z. If the cloud lies in front of the origin (all z > 0) and inside that field
  of view, the camera sits at the origin (a camera-frame cloud keeps its depths); otherwise it
  is moved to centre the cloud's x-y extent and back along -z until that extent fills the view
  (``meta["camera_offset"]`` holds the shift applied to the points).
* Units are metres (the common convention for ``.pcd``/``.ply`` from depth cameras).
* Labels: ``<stem>_grasps.txt`` beside the file, in the frames format, in projected pixels.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import numpy.typing as npt

from cmacf_viz.core.camera import Intrinsics
from cmacf_viz.data.base import DatasetBase, Record, sample_labels
from cmacf_viz.data.frames import natural_key, read_intrinsics
from cmacf_viz.data.pcd_ascii import PcdHeader, PointCloudParseError, parse_pcd_header
from cmacf_viz.data.sample import MissingFileError, Sample
from cmacf_viz.data.walk import walk_files

SUFFIXES = (".pcd", ".ply")


class PointCloudDataset(DatasetBase):
    """One ``.pcd``/``.ply`` file, or every such file under a folder (natural order)."""

    format = "pointcloud"

    def __init__(self, root: str | Path, intrinsics: Intrinsics | None = None,
                 image_size: tuple[int, int] = (640, 480), hfov_deg: float = 60.0) -> None:
        super().__init__(root)
        self.intrinsics = intrinsics
        self.image_size = image_size
        self.hfov_deg = hfov_deg
        if self.root.is_file():
            files = [self.root] if self.root.suffix.lower() in SUFFIXES else []
            base = self.root.parent
        else:
            files = [folder / name for folder, names in walk_files(self.root)  # symlinked folders too
                     for name in names if name.lower().endswith(SUFFIXES) and not name.startswith(".")]
            base = self.root
        for p in sorted(files, key=lambda q: natural_key(q.relative_to(base).as_posix())):
            sid = p.relative_to(base).with_suffix("").as_posix()
            self.records.append(Record(sid, {"cloud": p}, None, p.with_name(f"{p.stem}_grasps.txt"), "frames"))

    def _load(self, record: Record) -> Sample:
        path = record.files["cloud"]
        xyz, colours, organised = read_cloud(path)
        K = self._given_intrinsics(path)
        meta: dict[str, object] = {"organised": organised is not None, "points": int(len(xyz))}
        if organised is not None:
            h, w = organised
            depth = xyz[:, 2].reshape(h, w).astype(np.float32).copy()
            depth[~(np.isfinite(depth) & (depth > 0))] = np.nan
            rgb = None if colours is None else colours.reshape(h, w, 3)
            if K is None:
                K = fit_intrinsics(xyz.reshape(h, w, 3))
        else:
            if K is None:
                K, offset = estimate_intrinsics(xyz, self.image_size, self.hfov_deg)
                xyz = xyz - offset
                meta["camera_offset"] = offset.tolist()
                meta["intrinsics_estimated"] = True
            depth, rgb = project_points(xyz, colours, K)
        warnings: list[str] = []
        grasps = sample_labels(record, warnings)
        sources = {"cloud": path}
        if record.label_path is not None and record.label_path.exists():
            sources["labels"] = record.label_path
        return Sample(record.id, rgb, depth, grasps, np.zeros((0, 5)), K, None, self.format, sources, warnings, meta)

    def _given_intrinsics(self, path: Path) -> Intrinsics | None:
        for cand in (path.with_name(f"{path.stem}_intrinsics.json"), path.parent / "intrinsics.json"):
            if cand.exists():
                return read_intrinsics(cand)
        return self.intrinsics


def read_cloud(path: str | Path) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.uint8] | None, tuple[int, int] | None]:
    """Points ``(N, 3)``, colours ``(N, 3)`` uint8 or None, and ``(H, W)`` if organised."""
    p = Path(path)
    if not p.is_file():
        raise MissingFileError(p, "point-cloud file not found")
    organised = None
    if p.suffix.lower() == ".pcd":
        header = parse_pcd_header(p)
        _check_pcd_length(p, header)
        if header.organised:
            organised = (header.height, header.width)
    else:
        expected = _ply_vertex_count(p)
    import open3d as o3d

    cloud = o3d.io.read_point_cloud(p, remove_nan_points=False, remove_infinite_points=False)
    xyz = np.asarray(cloud.points, dtype=np.float64)
    if len(xyz) == 0:
        raise PointCloudParseError(p, "no points could be read (empty, truncated or corrupt)")
    colours = None
    if cloud.has_colors():
        colours = np.clip(np.round(np.asarray(cloud.colors) * 255.0), 0, 255).astype(np.uint8)
    if p.suffix.lower() == ".ply" and len(xyz) != expected:
        raise PointCloudParseError(p, f"header declares {expected} vertices, {len(xyz)} could be read (truncated?)")
    if organised is not None and len(xyz) != organised[0] * organised[1]:
        raise PointCloudParseError(p, f"organised cloud WIDTH x HEIGHT = {organised[1]}x{organised[0]} "
                                      f"but {len(xyz)} points were read (truncated?)")
    return xyz, colours, organised


_PLY_SIZES = {b"char": 1, b"uchar": 1, b"int8": 1, b"uint8": 1, b"short": 2, b"ushort": 2, b"int16": 2,
              b"uint16": 2, b"int": 4, b"uint": 4, b"int32": 4, b"uint32": 4, b"float": 4, b"float32": 4,
              b"double": 8, b"float64": 8}


def _ply_vertex_count(p: Path) -> int:
    """Vertex count from the PLY header, after checking the body is long enough for it
    (open3d returns garbage points, not an error, for a truncated file)."""
    data = p.read_bytes()
    if not data.startswith(b"ply"):
        raise PointCloudParseError(p, "not a PLY file (no 'ply' magic)", 1)
    end = data.find(b"end_header")
    if end < 0:
        raise PointCloudParseError(p, "PLY header has no 'end_header'")
    body = data[data.find(b"\n", end) + 1:]
    fmt, count, stride, in_vertex, first = b"", None, 0, False, None
    for no, line in enumerate(data[:end].split(b"\n"), start=1):
        parts = line.split()
        if len(parts) >= 2 and parts[0] == b"format":
            fmt = parts[1]
        elif len(parts) == 3 and parts[0] == b"element":
            in_vertex = parts[1] == b"vertex"
            first = in_vertex if first is None else first
            if in_vertex:
                try:
                    count = int(parts[2])
                except ValueError:
                    raise PointCloudParseError(p, "bad vertex count in PLY header", no) from None
        elif in_vertex and len(parts) == 3 and parts[0] == b"property":
            stride += _PLY_SIZES.get(parts[1], 0)
    if count is None:
        raise PointCloudParseError(p, "PLY header declares no vertex element")
    if fmt.startswith(b"binary") and first and len(body) < count * stride:
        raise PointCloudParseError(p, f"truncated: {count} vertices need {count * stride} bytes, file has {len(body)}")
    if fmt == b"ascii" and first and len([ln for ln in body.split(b"\n") if ln.strip()]) < count:
        raise PointCloudParseError(p, f"truncated: fewer than the {count} vertex lines the header declares")
    return count


def _check_pcd_length(p: Path, header: PcdHeader) -> None:
    body_len = p.stat().st_size - header.body_offset
    if header.data == "binary":
        need = header.points * sum(s * c for s, c in zip(header.sizes, header.counts, strict=True))
        if body_len < need:
            raise PointCloudParseError(p, f"truncated: {header.points} points need {need} bytes, file has {body_len}")
    elif header.data == "ascii":
        with p.open("rb") as fh:
            fh.seek(header.body_offset)
            lines = sum(1 for ln in fh if ln.strip())
        if lines < header.points:
            raise PointCloudParseError(p, f"truncated: header says POINTS {header.points}, file has {lines} lines",
                                       header.n_lines + lines + 1)


def fit_intrinsics(grid: npt.NDArray[np.float64], max_rms_px: float = 0.5) -> Intrinsics | None:
    """Pinhole intrinsics of an organised cloud ``(H, W, 3)`` by least squares, or None."""
    h, w = grid.shape[:2]
    vv, uu = np.mgrid[0:h, 0:w]
    x, y, z = grid[..., 0], grid[..., 1], grid[..., 2]
    ok = np.isfinite(x) & np.isfinite(y) & np.isfinite(z) & (z > 0)
    if ok.sum() < 10:
        return None
    params = []
    for coord, pix in ((x[ok] / z[ok], uu[ok]), (y[ok] / z[ok], vv[ok])):
        A = np.column_stack([coord, np.ones_like(coord)])
        sol, *_ = np.linalg.lstsq(A, pix.astype(np.float64), rcond=None)
        rms = float(np.sqrt(np.mean((A @ sol - pix) ** 2)))
        if not np.isfinite(rms) or rms > max_rms_px or sol[0] <= 0:
            return None
        params.append(sol)
    (fx, cx), (fy, cy) = params
    return Intrinsics(float(fx), float(fy), float(cx), float(cy), int(w), int(h))


def estimate_intrinsics(xyz: npt.ArrayLike, image_size: tuple[int, int] = (640, 480), hfov_deg: float = 60.0
                        ) -> tuple[Intrinsics, npt.NDArray[np.float64]]:
    """The documented guess for an unorganised cloud: ``(K, offset)``; project ``xyz - offset``."""
    pts = np.asarray(xyz, dtype=np.float64)
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    width, height = image_size
    K = Intrinsics.default_for(width, height, hfov_deg)
    if len(pts) == 0:
        return K, np.zeros(3)
    tan_x = (width / 2) / K.fx
    tan_y = (height / 2) / K.fy
    z = pts[:, 2]
    if np.all(z > 0) and np.all(np.abs(pts[:, 0] / z) <= tan_x) and np.all(np.abs(pts[:, 1] / z) <= tan_y):
        return K, np.zeros(3)
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    centre = (lo + hi) / 2
    half = np.maximum((hi - lo) / 2, 1e-9) * 1.05
    distance = max(half[0] / tan_x, half[1] / tan_y)
    offset = np.array([centre[0], centre[1], lo[2] - distance])
    return K, offset


def project_points(xyz: npt.ArrayLike, colours: npt.ArrayLike | None, K: Intrinsics
                   ) -> tuple[npt.NDArray[np.float32], npt.NDArray[np.uint8] | None]:
    """Z-buffered projection to depth (NaN where no point) and RGB (black where no point)."""
    pts = np.asarray(xyz, dtype=np.float64)
    ok = np.all(np.isfinite(pts), axis=1) & (pts[:, 2] > 0)
    z = pts[ok, 2]
    u = np.round(K.fx * pts[ok, 0] / z + K.cx).astype(np.int64)
    v = np.round(K.fy * pts[ok, 1] / z + K.cy).astype(np.int64)
    inside = (u >= 0) & (u < K.width) & (v >= 0) & (v < K.height)
    u, v, z = u[inside], v[inside], z[inside]
    flat = v * K.width + u
    order = np.lexsort((z, flat))  # by pixel, nearest first
    first = np.ones(len(order), dtype=bool)
    first[1:] = flat[order][1:] != flat[order][:-1]
    keep = order[first]
    depth = np.full(K.width * K.height, np.nan, dtype=np.float32)
    depth[flat[keep]] = z[keep]
    rgb = None
    if colours is not None:
        col = np.asarray(colours, dtype=np.uint8)[ok][inside]
        img = np.zeros((K.width * K.height, 3), dtype=np.uint8)
        img[flat[keep]] = col[keep]
        rgb = img.reshape(K.height, K.width, 3)
    return depth.reshape(K.height, K.width), rgb


def write_pcd(path: str | Path, xyz: npt.ArrayLike, rgb: npt.ArrayLike | None = None,
              width: int | None = None, height: int = 1, binary: bool = True) -> Path:
    """Write a PCD v0.7 (organised when ``height > 1``; points in row-major pixel order),
    colour packed into a float ``rgb`` field as PCL does."""
    p = Path(path)
    pts = np.asarray(xyz, dtype=np.float32).reshape(-1, 3)
    n = len(pts)
    width = n // height if width is None else width
    if width * height != n:
        raise ValueError(f"{n} points do not fill {width}x{height}")
    fields = ["x", "y", "z"]
    cols = [pts[:, 0], pts[:, 1], pts[:, 2]]
    if rgb is not None:
        c = np.asarray(rgb, dtype=np.uint8).reshape(-1, 3).astype(np.uint32)
        packed = ((c[:, 0] << 16) | (c[:, 1] << 8) | c[:, 2]).astype(np.uint32).view(np.float32)
        fields.append("rgb")
        cols.append(packed)
    k = len(fields)
    header = (
        "# .PCD v0.7 - Point Cloud Data file format\nVERSION 0.7\n"
        f"FIELDS {' '.join(fields)}\nSIZE {' '.join(['4'] * k)}\nTYPE {' '.join(['F'] * k)}\n"
        f"COUNT {' '.join(['1'] * k)}\nWIDTH {width}\nHEIGHT {height}\nVIEWPOINT 0 0 0 1 0 0 0\n"
        f"POINTS {n}\nDATA {'binary' if binary else 'ascii'}\n"
    )
    table = np.column_stack(cols).astype(np.float32)
    p.parent.mkdir(parents=True, exist_ok=True)
    with p.open("wb") as fh:
        fh.write(header.encode("ascii"))
        if binary:
            fh.write(table.tobytes())
        else:
            body = "\n".join(" ".join(repr(float(v)) for v in row) for row in table)
            fh.write((body + "\n").encode("ascii") if n else b"")
    return p


def write_ply(path: str | Path, xyz: npt.ArrayLike, rgb: npt.ArrayLike | None = None) -> Path:
    """Write an unorganised ``.ply`` with open3d (binary little-endian)."""
    import open3d as o3d

    p = Path(path)
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.asarray(xyz, dtype=np.float64).reshape(-1, 3)))
    if rgb is not None:
        cloud.colors = o3d.utility.Vector3dVector(np.asarray(rgb, dtype=np.float64).reshape(-1, 3) / 255.0)
    p.parent.mkdir(parents=True, exist_ok=True)
    if not o3d.io.write_point_cloud(p, cloud, write_ascii=False):
        raise OSError(f"{p}: open3d could not write the cloud")
    return p
