"""Training examples: a sample -> (network input, target maps), with seeded augmentation.

Augmentation (GR-ConvNet's, plus a random crop):

* **zoom** ``z ~ U(zoom_min, 1.0)``: the window shrinks to ``z`` times the policy's window
  (``resize``: whole image; ``label-crop``: the square around the GT corners), so the object
  appears up to ``1/z`` times larger;
* **random crop**: the shrunken window is placed uniformly at random inside the policy's
  window (translation of up to ``(1 - z) / 2`` of its side each way);
* **rotation** by a random multiple of 90 degrees (``np.rot90`` of the resampled input, grasps
  rotated the same way about the map centre), so no pixel is interpolated twice.

Each example's random draw depends only on ``(seed, epoch, position)``: reproducible across
DataLoader workers, DDP ranks and resumed runs. Targets come from ``core.maps.encode_maps`` in
network pixels (width scale as configured; GR-ConvNet's 150 by default).

**Depth mix** (optional): a second reader of the same scenes (Jacquard's ``stereo_depth.tiff``)
supplies the depth of a drawn share of the examples, so a network sees sensor-like holes and
noise as well as perfect depth. The draw has its own stream: without the mix, examples are
unchanged.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
import torch

from cmacf_viz.core.grasp import rotate_grasps, valid_mask
from cmacf_viz.core.maps import encode_maps
from cmacf_viz.core.prediction import MapWindow
from cmacf_viz.data.sample import DataError, Dataset, Sample
from cmacf_viz.pipeline.preprocess import PreprocessConfig, grasps_to_map, network_input, window_for

MAP_KEYS = ("pos", "cos", "sin", "width")


@dataclass(frozen=True, slots=True)
class AugmentConfig:
    """What random changes a training example gets (``enabled=False``: none)."""

    enabled: bool = True
    rotate: bool = True
    zoom_min: float = 0.5
    crop: bool = True

    def to_dict(self) -> dict[str, object]:
        return {"enabled": self.enabled, "rotate_90": self.rotate, "zoom": [self.zoom_min, 1.0],
                "random_crop": self.crop}


def augmented_window(base: MapWindow, rng: np.random.Generator, aug: AugmentConfig) -> MapWindow:
    """A zoomed, shifted square inside ``base`` (whole pixels)."""
    if not aug.enabled or aug.zoom_min >= 1.0:
        return base
    z = float(rng.uniform(aug.zoom_min, 1.0))
    h, w = max(round(base.height * z), 1), max(round(base.width * z), 1)
    slack_y, slack_x = base.height - h, base.width - w
    if aug.crop:
        dy, dx = rng.uniform(0.0, 1.0, size=2)
    else:
        dy = dx = 0.5
    top = base.top + round(slack_y * dy)
    left = base.left + round(slack_x * dx)
    return MapWindow(float(top), float(left), float(h), float(w), base.map_size)


def make_example(sample: Sample, cfg: PreprocessConfig, aug: AugmentConfig,
                 rng: np.random.Generator, width_scale: float = 150.0
                 ) -> tuple[npt.NDArray[np.float32], npt.NDArray[np.float32]]:
    """``(C x S x S input, 4 x S x S targets)`` for one sample."""
    base = window_for(sample.shape, cfg, sample.grasps)
    win = augmented_window(base, rng, aug)
    x, win = network_input(sample, cfg, win)
    g = grasps_to_map(sample.grasps[valid_mask(sample.grasps)], win)
    k = int(rng.integers(0, 4)) if aug.enabled and aug.rotate else 0
    if k:
        x = np.ascontiguousarray(np.rot90(x, k, axes=(1, 2)))
        c = (cfg.size - 1) / 2
        g = rotate_grasps(g, k * np.pi / 2, (c, c))
    maps = encode_maps(g, (cfg.size, cfg.size), width_scale=width_scale)
    y = np.stack([np.asarray(maps[key], dtype=np.float32) for key in MAP_KEYS])
    return x, y


class GraspTorchDataset(torch.utils.data.Dataset):
    """A data-layer :class:`Dataset` (restricted to ``indices``) as a torch dataset.

    ``indices`` may repeat a dataset index (short datasets, fixed steps per epoch); each position
    draws its own augmentation. ``__getitem__`` returns ``(input, targets, dataset index)``;
    call :meth:`set_epoch` each epoch so augmentation changes between epochs reproducibly.
    """

    def __init__(self, dataset: Dataset, indices: Sequence[int], cfg: PreprocessConfig,
                 aug: AugmentConfig | None = None, seed: int = 0, width_scale: float = 150.0,
                 cache: bool = False, alt_dataset: Dataset | None = None, alt_share: float = 0.0) -> None:
        if not 0.0 <= alt_share <= 1.0:
            raise ValueError(f"the alternative depth's share must be in [0, 1], got {alt_share}")
        if alt_dataset is not None and len(alt_dataset) != len(dataset):
            raise ValueError(f"the alternative depth reader has {len(alt_dataset)} samples, the dataset {len(dataset)}")
        self.dataset = dataset
        self.alt_dataset = alt_dataset if alt_share > 0 else None
        self.alt_share = float(alt_share)
        self.indices = [int(i) for i in indices]
        self.cfg = cfg
        self.aug = aug if aug is not None else AugmentConfig()
        self.seed = int(seed)
        self.width_scale = float(width_scale)
        self.epoch = 0
        self._cache: dict[tuple[int, bool], Sample] | None = {} if cache else None
        self.bad: dict[int, str] = {}
        self.alt_bad: dict[int, str] = {}

    def set_epoch(self, epoch: int) -> None:
        self.epoch = int(epoch)

    def __len__(self) -> int:
        return len(self.indices)

    def __getitem__(self, i: int) -> tuple[torch.Tensor, torch.Tensor, int]:
        rng = np.random.default_rng([self.seed, self.epoch, i])
        index, sample = self._load_or_next(i, self.uses_alt(i))
        x, y = make_example(sample, self.cfg, self.aug, rng, self.width_scale)
        return torch.from_numpy(x), torch.from_numpy(y), index

    def uses_alt(self, i: int) -> bool:
        """Whether position ``i`` of this epoch takes its depth from the alternative reader."""
        if self.alt_dataset is None:
            return False
        return bool(np.random.default_rng([self.seed, self.epoch, i, 1]).random() < self.alt_share)

    def _load_or_next(self, i: int, alt: bool = False) -> tuple[int, Sample]:
        """A sample that fails to load is reported once and replaced by the next good one, so
        one bad file never stops a training run (the replacement is deterministic)."""
        for step in range(len(self.indices)):
            index = self.indices[(i + step) % len(self.indices)]
            if index in self.bad:
                continue
            try:
                return index, self._load(index, alt)
            except DataError as e:
                self.bad[index] = str(e)
                warnings.warn(f"skipping a training sample that does not load: {e}", stacklevel=2)
        raise DataError(getattr(self.dataset, "root", "dataset"), "no training sample could be loaded")

    def _load(self, index: int, alt: bool = False) -> Sample:
        """Decoding a 1024 px Jacquard frame costs more than augmenting it: cache on request.
        A scene without the alternative depth file keeps its primary depth (warned once)."""
        if alt and index in self.alt_bad:
            alt = False
        key = (index, alt)
        if self._cache is not None and key in self._cache:
            return self._cache[key]
        if alt:
            try:
                sample = self.alt_dataset.load(index)  # type: ignore[union-attr]
            except DataError as e:
                self.alt_bad[index] = str(e)
                warnings.warn(f"using perfect depth for a sample whose other depth does not load: {e}", stacklevel=2)
                return self._load(index, False)
        else:
            sample = self.dataset.load(index)
        if self._cache is not None:
            self._cache[key] = sample
        return sample
