"""The order a tab walks the dataset in: filter by split, sort, step past broken samples (pure)."""

from __future__ import annotations

import itertools
from collections.abc import Callable, Iterator, Mapping, Sequence

import numpy as np
import numpy.typing as npt

TABLE_ORDER = "samples table"  # the Samples folder's table: its filters and sort (app/table_gui.py)
SORTS = ("index", "worst first", TABLE_ORDER)


class IndexOrder(Sequence[int]):
    """Dataset indices in a fixed order with O(1) ``index``/``in`` (a position array built once
    with the order): stepping through a 55,000-sample order costs the same as through 10."""

    def __init__(self, indices: Sequence[int] | npt.NDArray[np.integer], n: int | None = None) -> None:
        self._a = np.asarray(indices, dtype=np.int64).reshape(-1)
        size = max(n or 0, int(self._a.max()) + 1 if len(self._a) else 0)
        self._pos = np.full(size, -1, dtype=np.int64)
        self._pos[self._a] = np.arange(len(self._a))

    def __len__(self) -> int:
        return len(self._a)

    def __getitem__(self, k):  # type: ignore[override]
        if isinstance(k, slice):
            return [int(i) for i in self._a[k]]
        return int(self._a[k])

    def __iter__(self) -> Iterator[int]:
        return iter(self._a.tolist())

    def __contains__(self, i: object) -> bool:
        return isinstance(i, (int, np.integer)) and 0 <= int(i) < len(self._pos) and self._pos[int(i)] >= 0

    def index(self, i: object, start: int = 0, stop: int | None = None) -> int:  # noqa: ARG002
        if i not in self:
            raise ValueError(f"{i} is not in the order")
        return int(self._pos[int(i)])  # type: ignore[arg-type]

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Sequence) and len(other) == len(self) and list(other) == self._a.tolist()

    def __repr__(self) -> str:
        return f"IndexOrder({len(self)} indices)"


def browse_order(n: int, ids: Sequence[str], *, allowed: set[int] | Sequence[int] | npt.NDArray | None = None,
                 sort: str = "index", models: Sequence[str] = (),
                 best_iou: Mapping[tuple[str, str], float] | None = None) -> Sequence[int]:
    """Dataset indices in browsing order. ``allowed`` restricts to a split (sorted indices or a
    set); ``worst first`` sorts by the lowest best-IoU over ``models`` (samples not yet computed
    go last, by index); ``samples table`` is the caller's to apply (the table's own order), here
    the index order.

    Why not a list: a tab asks for its order on connect and looks its position up on every step;
    the plain order is a ``range`` (no work at all), a split an :class:`IndexOrder`, so neither
    costs time in proportion to the dataset size after it is made."""
    worst = sort == "worst first" and best_iou is not None and models
    if sort not in SORTS:
        raise ValueError(f"unknown sort {sort!r}; use one of {SORTS}")
    if allowed is None and not worst:
        return range(n)
    if allowed is None:
        base = np.arange(n)
    elif isinstance(allowed, (set, frozenset)):
        base = np.array(sorted(i for i in allowed if 0 <= i < n), dtype=np.int64)
    else:
        base = np.asarray(allowed, dtype=np.int64)
        base = base[(base >= 0) & (base < n)]
    if worst:
        assert best_iou is not None
        # Only the computed samples need a key: group the verdicts by sample id once.
        lowest: dict[str, float] = {}
        chosen = set(models)
        for (sid, m), v in best_iou.items():
            if m in chosen:
                lowest[sid] = min(v, lowest.get(sid, v))
        if lowest:
            done = np.array([ids[i] in lowest for i in base.tolist()], dtype=bool)
            key = np.array([lowest[ids[i]] for i in base[done].tolist()], dtype=np.float64)
            # Computed first by (best IoU, index), then the rest by index (a stable sort keeps index order).
            base = np.concatenate([base[done][np.argsort(key, kind="stable")], base[~done]])
    return IndexOrder(base, n)


def position(order: Sequence[int], current: int) -> int | None:
    """Where ``current`` is in ``order`` (None when it is not in it); O(1) for a ``range`` or an
    :class:`IndexOrder`."""
    if isinstance(order, (range, IndexOrder)):
        return order.index(current) if current in order else None
    try:
        return list(order).index(current)
    except ValueError:
        return None


def step(order: Sequence[int], current: int, delta: int) -> int:
    """The index ``delta`` places from ``current`` in ``order`` (clamped; from the start if
    ``current`` is not in the order)."""
    if not order:
        return current
    pos = position(order, current)
    if pos is None:
        return order[0] if delta >= 0 else order[-1]
    return order[max(0, min(len(order) - 1, pos + delta))]


def next_loadable(order: Sequence[int], start: int, direction: int,
                  loads: Callable[[int], bool]) -> int | None:
    """From ``start`` (an index in ``order``) walk ``direction`` until ``loads(i)``; if the end
    is reached, walk the other way. None when no sample in the order loads."""
    if not order:
        return None
    pos = position(order, start)
    pos = 0 if pos is None else pos
    d = 1 if direction >= 0 else -1
    for p in itertools.chain(range(pos, len(order) if d > 0 else -1, d), range(pos - d, -1 if d > 0 else len(order), -d)):
        if loads(order[p]):
            return order[p]
    return None


def find_id(ids: Sequence[str], query: str) -> int | None:
    """Index of the sample ``query`` names: the id equal to it, else (a number) that index,
    else the first id containing it; None when nothing matches. An id that is itself a number
    wins over the index (the table's ``TableModel.find`` follows the same rule)."""
    q = query.strip()
    if not q:
        return None
    for i, s in enumerate(ids):
        if s == q:
            return i
    if q.isdigit() and int(q) < len(ids):
        return int(q)
    for i, s in enumerate(ids):
        if q in s:
            return i
    return None
