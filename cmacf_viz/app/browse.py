"""The order a tab walks the dataset in: filter by split, sort, step past broken samples (pure)."""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence

SORTS = ("index", "worst first")


def browse_order(n: int, ids: Sequence[str], *, allowed: set[int] | None = None, sort: str = "index",
                 models: Sequence[str] = (), best_iou: Mapping[tuple[str, str], float] | None = None) -> list[int]:
    """Dataset indices in browsing order. ``allowed`` restricts to a split; ``worst first``
    sorts by the lowest best-IoU over ``models`` (samples not yet computed go last, by index)."""
    order = [i for i in range(n) if allowed is None or i in allowed]
    if sort == "worst first" and best_iou is not None and models:
        def key(i: int) -> tuple[int, float, int]:
            vals = [best_iou[(ids[i], m)] for m in models if (ids[i], m) in best_iou]
            return (0, min(vals), i) if vals else (1, 0.0, i)
        order.sort(key=key)
    elif sort not in SORTS:
        raise ValueError(f"unknown sort {sort!r}; use one of {SORTS}")
    return order


def step(order: Sequence[int], current: int, delta: int) -> int:
    """The index ``delta`` places from ``current`` in ``order`` (clamped; from the start if
    ``current`` is not in the order)."""
    if not order:
        return current
    try:
        pos = list(order).index(current)
    except ValueError:
        return order[0] if delta >= 0 else order[-1]
    return order[max(0, min(len(order) - 1, pos + delta))]


def next_loadable(order: Sequence[int], start: int, direction: int,
                  loads: Callable[[int], bool]) -> int | None:
    """From ``start`` (an index in ``order``) walk ``direction`` until ``loads(i)``; if the end
    is reached, walk the other way. None when no sample in the order loads."""
    if not order:
        return None
    seq = list(order)
    pos = seq.index(start) if start in seq else 0
    d = 1 if direction >= 0 else -1
    for p in list(range(pos, len(seq) if d > 0 else -1, d)) + list(range(pos - d, -1 if d > 0 else len(seq), -d)):
        if loads(seq[p]):
            return seq[p]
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
