"""The Cornell grasping dataset: ``<root>/01 … 10/pcdXXXX{r.png, d.tiff | .txt, cpos.txt,
cneg.txt}`` (a flat folder of the same files works too).

* RGB from ``r.png`` (required). Depth from ``d.tiff`` (the community file) or, if there is none
  or ``depth_source="txt"``, from the point-cloud ``.txt``: |(x, y, z)| / 1000 m at pixel
  ``index`` (0-based; row = index // 640), NaN where the cloud has no point. ``inpaint=True``
  fills the holes like the community tool (OpenCV Navier-Stokes, radius 1).
* Labels: ``cpos.txt`` GT grasps (NaN rectangles kept as NaN rows, with warnings) and
  ``cneg.txt`` negatives. A scene without ``cpos.txt`` has no grasps (not an error).
* Object ids: Cornell's own object ids live in a file of the raw release we may not have. Pass
  ``object_map`` (lines ``<scene> <object id> [anything]``, scene as ``pcd0100``, ``0100`` or
  ``100``, ``#`` comments) to get them; otherwise ``object_id`` is None and
  :func:`cmacf_viz.data.splits.object_split` falls back to GR-ConvNet's approximation, the
  unshuffled scene order.
* Intrinsics are unknown (None): the point cloud is in the robot-base frame, not the camera's.
"""

from __future__ import annotations

import re
from pathlib import Path

import cv2
import numpy as np
import numpy.typing as npt

from cmacf_viz.data.base import DatasetBase, Record, check_same_size, sample_labels
from cmacf_viz.data.imageio import read_depth, read_rgb, write_depth_tiff, write_rgb
from cmacf_viz.data.labelfile import LabelFile
from cmacf_viz.data.pcd_ascii import pcd_to_depth, write_cornell_pcd
from cmacf_viz.data.sample import LabelParseError, MissingFileError, Sample
from cmacf_viz.data.walk import walk_files

SCENE_RE = re.compile(r"^pcd(\d{4})(r\.png|d\.tiff|\.txt|cpos\.txt|cneg\.txt)$")
_ROLE = {"r.png": "rgb", "d.tiff": "depth_tiff", ".txt": "pointcloud", "cpos.txt": "labels", "cneg.txt": "negatives"}


def is_cornell_name(name: str) -> bool:
    return SCENE_RE.match(name) is not None


class CornellDataset(DatasetBase):
    """Cornell scenes under ``root`` (recursively), ordered by folder then scene number."""

    format = "cornell"

    def __init__(self, root: str | Path, depth_source: str = "auto", inpaint: bool = False,
                 object_map: str | Path | None = None) -> None:
        if depth_source not in ("auto", "tiff", "txt"):
            raise ValueError(f"depth_source must be 'auto', 'tiff' or 'txt', not {depth_source!r}")
        super().__init__(root)
        self.depth_source = depth_source
        self.inpaint = inpaint
        objects = read_object_map(object_map) if object_map is not None else {}
        scenes: dict[tuple[str, str], dict[str, Path]] = {}
        for folder, names in walk_files(self.root, is_cornell_name):  # symlinked folders too
            rel_dir = folder.relative_to(self.root).as_posix()
            for name in names:
                m = SCENE_RE.match(name)
                if m is not None:
                    scenes.setdefault((rel_dir, m.group(1)), {})[_ROLE[m.group(2)]] = folder / name
        for (rel_dir, num), files in sorted(scenes.items()):
            folder = self.root / rel_dir
            sid = f"pcd{num}" if rel_dir == "." else f"{rel_dir}/pcd{num}"
            self.records.append(Record(sid, files, objects.get(int(num)),
                                       files.get("labels", folder / f"pcd{num}cpos.txt"), "cornell"))

    def _load(self, record: Record) -> Sample:
        files = record.files
        folder, num = self._where(record)
        rgb_path = files.get("rgb", folder / f"pcd{num}r.png")
        if "rgb" not in files:
            raise MissingFileError(rgb_path, "Cornell scene without its RGB image")
        rgb = read_rgb(rgb_path)
        depth, depth_path, kind = self._depth(record, folder, num, rgb.shape[:2])
        check_same_size(rgb, depth, depth_path, rgb_path)
        warnings: list[str] = []
        grasps = sample_labels(record, warnings)
        negatives = np.zeros((0, 5))
        if "negatives" in files:
            neg = LabelFile.read(files["negatives"], "cornell", allow_empty=True)
            warnings.extend(neg.warnings)
            negatives = neg.grasps()
        sources = {"rgb": rgb_path, "depth": depth_path}
        for role in ("labels", "negatives"):
            if role in files:
                sources[role] = files[role]
        return Sample(record.id, rgb, depth, grasps, negatives, None, record.object_id, self.format,
                      sources, warnings, {"scene": num, "depth_source": kind, "inpainted": self.inpaint and kind == "txt"})

    def _where(self, record: Record) -> tuple[Path, str]:
        any_file = next(iter(record.files.values()))
        m = SCENE_RE.match(any_file.name)
        assert m is not None
        return any_file.parent, m.group(1)

    def _depth(self, record: Record, folder: Path, num: str, shape: tuple[int, ...]
               ) -> tuple[npt.NDArray[np.float32], Path, str]:
        files = record.files
        tiff, txt = files.get("depth_tiff"), files.get("pointcloud")
        if self.depth_source == "tiff" or (self.depth_source == "auto" and tiff is not None):
            if tiff is None:
                raise MissingFileError(folder / f"pcd{num}d.tiff", "no depth image")
            return read_depth(tiff), tiff, "tiff"
        if txt is None:
            raise MissingFileError(folder / f"pcd{num}.txt", f"no depth: neither pcd{num}d.tiff nor pcd{num}.txt")
        depth = pcd_to_depth(txt, (int(shape[0]), int(shape[1])))
        return (inpaint_depth(depth) if self.inpaint else depth), txt, "txt"


def inpaint_depth(depth: npt.ArrayLike) -> npt.NDArray[np.float32]:
    """Fill NaN/0 holes like the community Cornell tool: 1-px reflected border, scale to the
    maximum, ``cv2.inpaint`` Navier-Stokes radius 1, scale back."""
    d = np.asarray(depth, dtype=np.float32)
    d = np.where(np.isfinite(d), d, 0).astype(np.float32)
    padded = cv2.copyMakeBorder(d, 1, 1, 1, 1, cv2.BORDER_DEFAULT)
    mask = (padded == 0).astype(np.uint8)
    scale = float(np.abs(padded).max()) or 1.0
    filled = cv2.inpaint((padded / scale).astype(np.float32), mask, 1, cv2.INPAINT_NS)
    return (filled[1:-1, 1:-1] * scale).astype(np.float32)


def read_object_map(path: str | Path) -> dict[int, str]:
    """``scene number -> object id`` from lines ``<scene> <object id> [...]``."""
    p = Path(path)
    if not p.is_file():
        raise MissingFileError(p, "object map not found")
    out: dict[int, str] = {}
    for no, line in enumerate(p.read_text(encoding="utf-8", errors="replace").splitlines(), start=1):
        body = line.split("#", 1)[0].strip()
        if not body:
            continue
        parts = body.split()
        digits = parts[0].removeprefix("pcd")
        if len(parts) < 2 or not digits.isdigit():
            raise LabelParseError(p, "expected '<scene> <object id>'", no)
        out[int(digits)] = parts[1]
    return out


def write_cornell_scene(folder: str | Path, scene: int, *, rgb: npt.ArrayLike | None = None,
                        depth: npt.ArrayLike | None = None,
                        points: tuple[npt.ArrayLike, npt.ArrayLike] | None = None,
                        positives: npt.ArrayLike | None = None,
                        negatives: npt.ArrayLike | None = None) -> dict[str, Path]:
    """Write one scene in the real layout: ``r.png``, ``d.tiff`` (float32 m), the point-cloud
    ``.txt`` from ``points = (xyz_mm, index)``, ``cpos/cneg.txt`` from ``(N, 5)`` grasps."""
    out = Path(folder)
    stem = f"pcd{scene:04d}"
    written: dict[str, Path] = {}
    if rgb is not None:
        written["rgb"] = write_rgb(out / f"{stem}r.png", rgb)
    if depth is not None:
        written["depth"] = write_depth_tiff(out / f"{stem}d.tiff", depth, missing=0.0)
    if points is not None:
        written["pointcloud"] = write_cornell_pcd(out / f"{stem}.txt", points[0], points[1])
    for role, grasps, suffix in (("labels", positives, "cpos"), ("negatives", negatives, "cneg")):
        if grasps is not None:
            written[role] = LabelFile.from_grasps(out / f"{stem}{suffix}.txt", "cornell", grasps).write()
    return written
