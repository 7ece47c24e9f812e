"""The per-dataset train/test splits the sample browser offers, computed once per dataset and
shared by every tab (one lock: the app builds them in the background at start, and a tab that
connects meanwhile waits for that build rather than running a second one).
"""

from __future__ import annotations

import threading

import numpy as np

from cmacf_viz.data.sample import Dataset

_SPLIT_CACHE: dict[tuple[int, int], tuple[object, dict[str, list[int]], dict[str, np.ndarray]]] = {}
_SPLIT_LOCK = threading.Lock()


def split_options(dataset: Dataset) -> list[str]:
    """Splits the browser offers for ``dataset``: ``all``, ``train`` and ``test``."""
    return ["all", *sorted(_splits(dataset))]


def split_indices(dataset: Dataset, split: str) -> np.ndarray | None:
    """The sorted indices of ``split`` (None for ``all``): one shared array per dataset, so a
    tab that connects or changes split costs no time in proportion to the dataset size."""
    if split == "all":
        return None
    _splits(dataset)
    return _SPLIT_CACHE[_split_key(dataset)][2].get(split, np.zeros(0, np.int64))


def _split_key(dataset: Dataset) -> tuple[int, int]:
    # The label store's wrapper (LabeledDataset.base) has the objects of what it wraps: one
    # computation for both, not a second one when the first tab installs the wrapper.
    while (base := getattr(dataset, "base", None)) is not None and len(base) == len(dataset):
        dataset = base
    return (id(dataset), len(dataset))


def _splits(dataset: Dataset) -> dict[str, list[int]]:
    """train/test indices by the data layer's rules (object-wise where objects are known,
    else GR-ConvNet's image-wise 90 %), computed once per dataset object and length."""
    from cmacf_viz.data.splits import viewer_splits

    key = _split_key(dataset)
    with _SPLIT_LOCK:  # the app computes it in the background at start; a tab waits for that
        if key in _SPLIT_CACHE:
            return _SPLIT_CACHE[key][1]
        if len(_SPLIT_CACHE) >= 8:  # a few datasets at a time (tests make many); the oldest go
            _SPLIT_CACHE.pop(next(iter(_SPLIT_CACHE)))
        lists = viewer_splits(dataset)
        # The dataset is kept with its entry so that its id cannot be reused by another one.
        _SPLIT_CACHE[key] = (dataset, lists, {k: np.asarray(v, dtype=np.int64) for k, v in lists.items()})
        return lists
