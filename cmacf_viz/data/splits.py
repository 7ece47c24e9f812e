"""Train/test splits as sorted index arrays, reproducible for a seed.

* :func:`image_split` shuffles with ``numpy.random.RandomState(seed)`` exactly as GR-ConvNet
  does (``np.random.seed(123); np.random.shuffle(indices)``, first ``floor(fraction * n)`` for
  training), so seed 123 reproduces its Cornell image-wise split.
* :func:`object_split` keeps all samples of one object on the same side. Samples whose object
  id is None (Cornell without an object map) are grouped by GR-ConvNet's approximation: the
  unshuffled order, i.e. the first ``floor(fraction * n)`` samples train.
* :func:`kfold` gives ``k`` disjoint test folds covering every sample once, image-wise or
  object-wise.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import numpy.typing as npt

IndexArray = npt.NDArray[np.intp]


def _sorted(a: Sequence[int] | npt.NDArray) -> IndexArray:
    return np.sort(np.asarray(a, dtype=np.intp))


def image_split(n: int, fraction: float = 0.9, seed: int = 123, shuffle: bool = True) -> tuple[IndexArray, IndexArray]:
    """``(train, test)`` sample indices: a seeded shuffle, first ``floor(fraction * n)`` train."""
    _check_fraction(fraction)
    order = np.arange(n)
    if shuffle:
        np.random.RandomState(seed).shuffle(order)  # noqa: NPY002 - GR-ConvNet's exact generator
    cut = int(np.floor(fraction * n))
    return _sorted(order[:cut]), _sorted(order[cut:])


def object_split(object_ids: Sequence[str | None], fraction: float = 0.9, seed: int = 123,
                 shuffle: bool = True) -> tuple[IndexArray, IndexArray]:
    """``(train, test)`` with no object on both sides; objects are shuffled (seeded) and taken
    until ``fraction`` of the objects are in training. Without any object ids: unshuffled order."""
    _check_fraction(fraction)
    n = len(object_ids)
    if all(o is None for o in object_ids):
        cut = int(np.floor(fraction * n))
        return np.arange(cut, dtype=np.intp), np.arange(cut, n, dtype=np.intp)
    groups = _groups(object_ids)
    order = np.arange(len(groups))
    if shuffle:
        np.random.RandomState(seed).shuffle(order)  # noqa: NPY002
    cut = int(np.floor(fraction * len(groups)))
    train = [i for g in order[:cut] for i in groups[g]]
    test = [i for g in order[cut:] for i in groups[g]]
    return _sorted(train), _sorted(test)


def kfold(n: int, k: int = 5, seed: int = 123, object_ids: Sequence[str | None] | None = None,
          shuffle: bool = True) -> list[tuple[IndexArray, IndexArray]]:
    """``k`` ``(train, test)`` pairs; test folds are disjoint and cover all samples. With
    ``object_ids`` whole objects go to one fold (after a seeded shuffle, each object, largest
    first, joins the currently smallest fold; samples without an id are their own object)."""
    if k < 2:
        raise ValueError(f"k-fold needs k >= 2, got {k}")
    if object_ids is not None and len(object_ids) != n:
        raise ValueError(f"{len(object_ids)} object ids for {n} samples")
    groups = _groups(object_ids) if object_ids is not None else [[i] for i in range(n)]
    if len(groups) < k:
        raise ValueError(f"cannot make {k} folds from {len(groups)} {'objects' if object_ids is not None else 'samples'}")
    order = np.arange(len(groups))
    if shuffle:
        np.random.RandomState(seed).shuffle(order)  # noqa: NPY002
    folds: list[list[int]] = [[] for _ in range(k)]
    if object_ids is None:
        for f, chunk in enumerate(np.array_split(order, k)):
            folds[f] = [int(i) for i in chunk]
    else:
        # Largest objects first onto the currently smallest fold keeps folds balanced.
        for g in sorted(order, key=lambda g: -len(groups[g])):
            smallest = min(range(k), key=lambda f: (len(folds[f]), f))
            folds[smallest].extend(groups[g])
    everything = np.arange(n, dtype=np.intp)
    out = []
    for f in range(k):
        test = _sorted(folds[f])
        out.append((np.setdiff1d(everything, test).astype(np.intp), test))
    return out


def _groups(object_ids: Sequence[str | None]) -> list[list[int]]:
    """Sample indices per object, objects in order of first appearance; None = own group."""
    index: dict[object, int] = {}
    groups: list[list[int]] = []
    for i, o in enumerate(object_ids):
        key: object = ("__none__", i) if o is None else o
        if key not in index:
            index[key] = len(groups)
            groups.append([])
        groups[index[key]].append(i)
    return groups


def _check_fraction(fraction: float) -> None:
    if not 0.0 <= fraction <= 1.0:
        raise ValueError(f"fraction must be in [0, 1], got {fraction}")


def viewer_splits(dataset: object, fraction: float = 0.9, seed: int = 123) -> dict[str, list[int]]:
    """``{"train": [...], "test": [...]}`` for browsing: object-wise where the dataset knows its
    objects, image-wise otherwise (GR-ConvNet's 90 %, seed 123)."""
    n = len(dataset)  # type: ignore[arg-type]
    listed = getattr(dataset, "object_ids", None)  # readers list them at once (no call per sample)
    get = getattr(dataset, "object_id", None)
    if callable(listed):
        oids = list(listed())
    else:
        oids = [get(i) for i in range(n)] if callable(get) else [None] * n
    if any(o is not None for o in oids):
        train, test = object_split(oids, fraction, seed)
    else:
        train, test = image_split(n, fraction, seed)
    return {"train": train.tolist(), "test": test.tolist()}
