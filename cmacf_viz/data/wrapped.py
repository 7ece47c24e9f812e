"""A dataset that wraps another and changes only what ``load`` returns (its GT, its meta).

The label store's :class:`~cmacf_viz.labels.overlay.LabeledDataset` and the journal's
:class:`~cmacf_viz.labels.source.OverlayDataset` are both such wrappers; this is what they share:
the reader's ids, length, object ids and label paths pass through, and reader-specific extras
(splits, intrinsics, …) stay reachable through the wrapper.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, ClassVar

from cmacf_viz.data.sample import Dataset


class WrappedDataset:
    """``base`` with every attribute but ``load`` passed through; subclasses define ``load``."""

    # Attributes the wrapper sets itself: never looked up on ``base`` (so a half-built wrapper,
    # e.g. during unpickling, raises AttributeError instead of recursing).
    OWN: ClassVar[tuple[str, ...]] = ("base",)

    def __init__(self, dataset: Dataset) -> None:
        self.base = dataset
        self.format = dataset.format
        self.root = dataset.root

    @property
    def ids(self) -> list[str]:
        return self.base.ids

    def __len__(self) -> int:
        return len(self.base)

    def object_id(self, index: int) -> str | None:
        return self.base.object_id(index)

    def label_path(self, index: int) -> Path | None:
        return self.base.label_path(index)

    def __getattr__(self, name: str) -> Any:
        if name in self.OWN or name.startswith("__"):
            raise AttributeError(name)
        return getattr(self.base, name)
