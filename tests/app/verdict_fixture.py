"""A scene with a known pass and known fails, for the verdict tests (imported by name).

One GT rectangle per image and a predictor object with fixed outputs (the edge of these tests:
what is tested is the verdict logic and its drawing, not a network):

* rank 1 is the GT shifted by 19 px: IoU ~0.36, so it passes at 0.25 / 0.30 / 0.35 and fails at
  0.40 (reason ``iou``) - the threshold selector flips it;
* rank 2 sits on the background: fails everywhere, ``iou`` ("IoU too low");
* rank 3 is the GT turned by 45°: it overlaps by more than every threshold but is off in angle,
  ``angle`` ("angle off").

The quality map reaches 1.3 (a linear head), so the colour bar has to say so.
"""

from __future__ import annotations

import numpy as np

from cmacf_viz.core.grasp import as_grasp_array
from cmacf_viz.core.prediction import MapWindow, Prediction
from cmacf_viz.data.sample import Sample

H, W = 120, 160
GT = np.array([[80.0, 60.0, 0.0, 40.0, 30.0]])
PRED = np.array([[99.0, 60.0, 0.0, 40.0, 30.0],  # pass up to 0.35
                 [30.0, 100.0, 0.0, 20.0, 10.0],  # background
                 [80.0, 60.0, np.pi / 4, 40.0, 30.0]])  # angle off
SCORES = np.array([0.9, 0.6, 0.4])
QUALITY_MAX = 1.3


class VerdictDataset:
    """``n`` copies of the scene (ids ``v000``…) with a grey table and a red box under the GT."""

    format = "synthetic"

    def __init__(self, n: int = 2) -> None:
        self.n = n

    @property
    def ids(self) -> list[str]:
        return [f"v{i:03d}" for i in range(self.n)]

    def __len__(self) -> int:
        return self.n

    def object_id(self, index: int) -> str | None:
        return "box"

    def label_path(self, index: int):
        return None

    def load(self, index: int) -> Sample:
        rgb = np.full((H, W, 3), 70, np.uint8)
        rgb[45:75, 60:100] = (190, 60, 40)
        depth = np.full((H, W), 0.8, np.float32)
        depth[45:75, 60:100] = 0.72
        return Sample(self.ids[index], rgb, depth, as_grasp_array(GT), as_grasp_array(np.zeros((0, 5))),
                      format=self.format)


class FixedPredictor:
    """A predictor object (``.name``, ``.checkpoint``, ``.predict(sample, k)``) with the outputs
    above; ``name`` defaults to ``fixed``."""

    def __init__(self, name: str = "fixed") -> None:
        self.name, self.checkpoint = name, None

    def predict(self, sample: Sample, k: int) -> Prediction:
        size = 32
        yy, xx = np.mgrid[0:size, 0:size].astype(np.float32)
        quality = QUALITY_MAX * np.exp(-((xx - 16) ** 2 + (yy - 16) ** 2) / 60.0).astype(np.float32)
        maps = {"quality": quality, "angle": np.zeros_like(quality), "width": np.full_like(quality, 40.0)}
        return Prediction(self.name, sample.id, PRED[:k], SCORES[:k], maps, MapWindow(0, 0, H, W, size),
                          timings_ms={"total": 1.0})
