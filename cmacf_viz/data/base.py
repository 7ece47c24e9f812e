"""What all readers share: an ordered list of sample records, per-sample error isolation and
``scan()``, so one bad file never stops a dataset."""

from __future__ import annotations

import copy
from abc import ABC, abstractmethod
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Self

import numpy as np
import numpy.typing as npt

from cmacf_viz.data.imageio import image_warnings
from cmacf_viz.data.labelfile import LabelFile
from cmacf_viz.data.sample import BadSample, CorruptImageError, DataError, Sample


@dataclass(frozen=True, slots=True)
class Record:
    """Where one sample's files are (``files`` by role: rgb, depth, labels, …)."""

    id: str
    files: dict[str, Path]
    object_id: str | None = None
    label_path: Path | None = None
    label_format: str | None = None


class DatasetBase(ABC):
    """Implements the :class:`~cmacf_viz.data.sample.Dataset` protocol over ``records``;
    subclasses set ``format`` and ``records`` and implement ``_load(record)``."""

    format: str = ""

    def __init__(self, root: str | Path, records: list[Record] | None = None) -> None:
        self.root = Path(root)
        self.records: list[Record] = list(records or [])

    def __repr__(self) -> str:
        return f"{type(self).__name__}({str(self.root)!r}, {len(self)} samples)"

    @property
    def ids(self) -> list[str]:
        return [r.id for r in self.records]

    def __len__(self) -> int:
        return len(self.records)

    def __iter__(self) -> Iterator[Sample]:
        for i in range(len(self)):
            yield self.load(i)

    def head(self, n: int) -> Self:
        """The first ``n`` samples: the same reader over fewer records (``--watch`` holds
        back a frame that is still being written)."""
        out = copy.copy(self)
        out.records = self.records[:n]
        return out

    def files(self, index: int) -> dict[str, Path]:
        """The files sample ``index`` is read from, by role (rgb, depth, …)."""
        return dict(self.records[index].files)

    def index_of(self, sample_id: str) -> int:
        for k, r in enumerate(self.records):
            if r.id == sample_id:
                return k
        raise KeyError(f"{self.root}: no sample {sample_id!r}")

    def object_id(self, index: int) -> str | None:
        return self.records[index].object_id

    def object_ids(self) -> list[str | None]:
        return [r.object_id for r in self.records]

    def label_path(self, index: int) -> Path | None:
        """Where this sample's GT labels are (or would be written); may not exist yet."""
        return self.records[index].label_path

    def label_format(self, index: int) -> str | None:
        """The label-file format of this sample (``cornell``, ``jacquard`` or ``frames``)."""
        return self.records[index].label_format

    def load_labels(self, index: int) -> LabelFile | None:
        """The sample's label file, parsed losslessly; None when it has none."""
        r = self.records[index]
        if r.label_path is None or r.label_format is None or not r.label_path.exists():
            return None
        return LabelFile.read(r.label_path, r.label_format)

    def load(self, index: int) -> Sample:
        with image_warnings() as decoder_said:  # libpng/libtiff warnings, naming the file
            sample = self._load(self.records[index])
        sample.warnings.extend(decoder_said)
        return sample

    @abstractmethod
    def _load(self, record: Record) -> Sample:
        """Read one sample of this format (raises :class:`DataError` naming the file)."""

    def scan(self, images: bool = True) -> list[BadSample]:
        """Every sample that fails to load (``images=False``: labels only, fast)."""
        bad = []
        for k, r in enumerate(self.records):
            try:
                self.load(k) if images else self.load_labels(k)
            except DataError as exc:
                bad.append(BadSample(r.id, exc.path, str(exc)))
        return bad


def sample_labels(record: Record, warnings: list[str]) -> npt.NDArray[np.float64]:
    """GT grasps of ``record`` (``(0, 5)`` without a label file); warnings appended."""
    if record.label_path is None or record.label_format is None or not record.label_path.exists():
        return np.zeros((0, 5))
    lf = LabelFile.read(record.label_path, record.label_format)
    warnings.extend(lf.warnings)
    return lf.grasps()


def check_same_size(rgb: npt.NDArray | None, depth: npt.NDArray | None, depth_path: Path, rgb_path: Path | None) -> None:
    """RGB and depth of one frame must cover the same pixels."""
    if rgb is None or depth is None:
        return
    if rgb.shape[:2] != depth.shape[:2]:
        raise CorruptImageError(
            depth_path,
            f"depth is {depth.shape[1]}x{depth.shape[0]} but RGB {rgb_path.name if rgb_path else ''} "
            f"is {rgb.shape[1]}x{rgb.shape[0]}",
        )
