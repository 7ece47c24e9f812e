"""A dataset whose GT comes from the label store, so every reader of samples (the viewer's cache,
evaluation, recording) sees the corrected labels rather than the files on disk."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import numpy.typing as npt

from cmacf_viz.core.grasp import as_grasp_array
from cmacf_viz.core.maps import encode_maps
from cmacf_viz.data.labelfile import BAD_LINE_MARK, bad_line_warning
from cmacf_viz.data.sample import Dataset, Sample
from cmacf_viz.data.wrapped import WrappedDataset
from cmacf_viz.labels.store import LabelStore


class LabeledDataset(WrappedDataset):
    """Wraps ``dataset``; ``load(i)`` returns the sample with ``grasps`` from ``store``."""

    OWN = ("base", "store")

    def __init__(self, dataset: Dataset, store: LabelStore) -> None:
        super().__init__(dataset)
        self.store = store

    def load(self, index: int) -> Sample:
        sample = self.base.load(index)
        if not self.store.has_labels(sample.id):
            return sample
        return with_store_labels(sample, self.store)


def with_store_labels(sample: Sample, store: LabelStore) -> Sample:
    snap = store.snapshot(sample.id)
    meta = dict(sample.meta)
    meta["labels_version"] = snap.version
    meta["review"] = {"reviewed": snap.state.reviewed, "flagged": snap.state.flagged,
                      "comment": snap.state.comment}
    # Unparsable-line warnings as the store sees them now: a line fixed in the editor is no
    # longer reported, though the file the sample was read from still has it (overlay mode).
    lp = sample.sources.get("labels")
    warnings = [w for w in sample.warnings if not (BAD_LINE_MARK in w and lp is not None and w.startswith(f"{lp}:"))]
    warnings = [bad_line_warning(f.path, f.line, f.message, f.entry) for _, f in store.findings(sample.id)] + warnings
    return replace(sample, grasps=snap.state.grasps(), meta=meta, warnings=warnings)


def target_preview(grasps: npt.ArrayLike, image_shape: tuple[int, int], max_side: int = 256,
                   color: tuple[int, int, int] = (255, 230, 0), alpha: int = 150) -> npt.NDArray[np.uint8]:
    """RGBA image of the quality target the labels train (middle third of each rectangle along
    its jaw axis, full jaw size across), at most ``max_side`` pixels, to lay over the image."""
    h, w = int(image_shape[0]), int(image_shape[1])
    s = min(1.0, max_side / max(h, w))
    mh, mw = max(1, round(h * s)), max(1, round(w * s))
    g = as_grasp_array(grasps).copy()
    if len(g):
        # Pixel centres map as (x + 0.5) * s - 0.5 under a resize by s.
        g[:, 0:2] = (g[:, 0:2] + 0.5) * s - 0.5
        g[:, 3:5] *= s
    pos = encode_maps(g, (mh, mw))["pos"]
    rgba = np.zeros((mh, mw, 4), dtype=np.uint8)
    rgba[..., :3] = color
    rgba[..., 3] = (pos * alpha).astype(np.uint8)
    return rgba
