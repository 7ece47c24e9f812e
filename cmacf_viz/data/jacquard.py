"""The Jacquard dataset: ``<root>/<hash>/<view>_<hash>_{RGB.png, perfect_depth.tiff,
stereo_depth.tiff, mask.png, grasps.txt}`` (any depth of folders above; a single object folder
works too).

* ``depth="perfect"`` (default) or ``"stereo"``; stereo's -1 (and any value <= 0) becomes NaN.
* ``object_id`` = the object hash (object-wise splits); ``meta["mask"]`` the object mask (bool)
  when ``mask.png`` exists; ``meta["view"]`` the view number. Intrinsics are not published: None.
* :func:`write_jacquard_scene` writes the same layout (float32 LZW tiffs, ``grasps.txt`` with
  CRLF lines via :class:`~cmacf_viz.data.labelfile.LabelFile`), losslessly for depth.
"""

from __future__ import annotations

import copy
import re
from collections.abc import Iterator, Mapping
from pathlib import Path

import numpy as np
import numpy.typing as npt

from cmacf_viz.data.base import DatasetBase, Record, check_same_size, sample_labels
from cmacf_viz.data.imageio import (
    read_depth,
    read_mask,
    read_rgb,
    write_depth_tiff,
    write_mask,
    write_rgb,
)
from cmacf_viz.data.labelfile import LabelFile
from cmacf_viz.data.sample import CorruptImageError, MissingFileError, Sample
from cmacf_viz.data.walk import walk_files

FILE_RE = re.compile(r"^(\d+)_([^_/]+)_(RGB\.png|perfect_depth\.tiff|stereo_depth\.tiff|mask\.png|grasps\.txt)$")
_ROLE = {"RGB.png": "rgb", "perfect_depth.tiff": "perfect_depth", "stereo_depth.tiff": "stereo_depth",
         "mask.png": "mask", "grasps.txt": "labels"}


class FolderFiles(Mapping[str, Path]):
    """A scene's files by role, all in one folder: names kept, each Path made on access."""

    __slots__ = ("folder", "names")

    def __init__(self, folder: Path, names: dict[str, str]) -> None:
        self.folder, self.names = folder, names

    def __getitem__(self, role: str) -> Path:
        return self.folder / self.names[role]

    def __iter__(self) -> Iterator[str]:
        return iter(self.names)

    def __len__(self) -> int:
        return len(self.names)

    def __repr__(self) -> str:
        return f"FolderFiles({str(self.folder)!r}, {self.names!r})"


def is_jacquard_name(name: str) -> bool:
    return FILE_RE.match(name) is not None


def _checked_depth(depth: str) -> str:
    if depth not in ("perfect", "stereo"):
        raise ValueError(f"depth must be 'perfect' or 'stereo', not {depth!r}")
    return depth


class JacquardDataset(DatasetBase):
    """Jacquard scenes under ``root``, ordered by object hash then view number."""

    format = "jacquard"

    def __init__(self, root: str | Path, depth: str = "perfect") -> None:
        super().__init__(root)
        self.depth = _checked_depth(depth)
        scenes: dict[tuple[str, str, int, str], FolderFiles] = {}
        # One scandir per folder, symlinked folders followed (walk.py); no stat per file, and a
        # file's Path made only when asked for (275,000 Paths took ~2 s at 55,000 scenes).
        for folder, names in walk_files(self.root, is_jacquard_name):
            where = folder.as_posix()
            for name in names:
                m = FILE_RE.match(name)
                if m is None:
                    continue
                key = (m.group(2), where, int(m.group(1)), m.group(1))
                files = scenes.get(key)
                if files is None:
                    files = scenes[key] = FolderFiles(folder, {})
                files.names[_ROLE[m.group(3)]] = name
        for (obj, _parent, _view, view_s), files in sorted(scenes.items()):
            self.records.append(Record(f"{view_s}_{obj}", files, obj,  # type: ignore[arg-type]
                                       files.folder / f"{view_s}_{obj}_grasps.txt", "jacquard"))

    def with_depth(self, depth: str) -> JacquardDataset:
        """The same scenes read with the other depth file, without scanning the folders again."""
        out = copy.copy(self)
        out.depth = _checked_depth(depth)
        return out

    def _load(self, record: Record) -> Sample:
        files = record.files
        folder = next(iter(files.values())).parent
        prefix = folder / record.id
        if "rgb" not in files:
            raise MissingFileError(Path(f"{prefix}_RGB.png"), "Jacquard scene without its RGB image")
        rgb_path = files["rgb"]
        rgb = read_rgb(rgb_path)
        role = f"{self.depth}_depth"
        if role not in files:
            raise MissingFileError(Path(f"{prefix}_{role}.tiff"), f"Jacquard scene without {role}.tiff")
        depth = read_depth(files[role])
        check_same_size(rgb, depth, files[role], rgb_path)
        meta: dict[str, object] = {"view": int(record.id.split("_", 1)[0]), "depth_kind": self.depth}
        if "mask" in files:
            mask = read_mask(files["mask"])
            if mask.shape != rgb.shape[:2]:
                raise CorruptImageError(files["mask"], f"mask is {mask.shape[1]}x{mask.shape[0]}, RGB is "
                                                       f"{rgb.shape[1]}x{rgb.shape[0]}")
            meta["mask"] = mask
        warnings: list[str] = []
        grasps = sample_labels(record, warnings)
        sources = {"rgb": rgb_path, "depth": files[role]}
        for extra in ("labels", "mask"):
            if extra in files:
                sources[extra] = files[extra]
        return Sample(record.id, rgb, depth, grasps, np.zeros((0, 5)), None, record.object_id, self.format,
                      sources, warnings, meta)


def write_jacquard_scene(root: str | Path, object_hash: str, view: int, *, rgb: npt.ArrayLike,
                         perfect_depth: npt.ArrayLike, stereo_depth: npt.ArrayLike | None = None,
                         mask: npt.ArrayLike | None = None,
                         grasps: npt.ArrayLike | None = None) -> dict[str, Path]:
    """Write one Jacquard view under ``root/<object_hash>/``; returns paths by role.

    Depth is float32 metres, LZW-compressed; NaN stays NaN in ``perfect_depth`` and becomes the
    format's -1 in ``stereo_depth``. ``grasps`` ``(N, 5)`` in our convention; ``grasps.txt`` is
    written only when there is at least one (an empty one would be a bad label file).
    """
    if not re.fullmatch(r"[^_/\\]+", object_hash):
        raise ValueError(f"object hash must not contain '_' or path separators: {object_hash!r}")
    folder = Path(root) / object_hash
    prefix = f"{int(view)}_{object_hash}"
    out = {"rgb": write_rgb(folder / f"{prefix}_RGB.png", np.asarray(rgb)),
           "perfect_depth": write_depth_tiff(folder / f"{prefix}_perfect_depth.tiff", perfect_depth)}
    if stereo_depth is not None:
        out["stereo_depth"] = write_depth_tiff(folder / f"{prefix}_stereo_depth.tiff", stereo_depth, missing=-1.0)
    if mask is not None:
        out["mask"] = write_mask(folder / f"{prefix}_mask.png", mask)
    g = np.zeros((0, 5)) if grasps is None else np.asarray(grasps, dtype=np.float64).reshape(-1, 5)
    if len(g):
        out["labels"] = LabelFile.from_grasps(folder / f"{prefix}_grasps.txt", "jacquard", g).write()
    return out
