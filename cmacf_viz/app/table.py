"""A table as column arrays: sort, filter, page and find over tens of thousands of rows (pure numpy).

viser 1.1 has no table widget, so the app draws one page of rows at a time
(:mod:`cmacf_viz.app.table_gui`); everything that depends on the number of rows happens here,
on numpy arrays: a sort is one ``np.lexsort`` over a column (cached per column and direction, so
a filter over a sorted table is a boolean mask taken in that order), a filter is a boolean mask,
a page formats only its own rows. At 55,000 rows a sort takes milliseconds
(``bench/bench_table.py``).

Columns are numeric (float; NaN is "no value" and always sorts last, either direction) or text
(strings; sorted by their rank among the column's distinct values, computed once).
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

Formatter = Callable[[object], str]


def fmt_float(digits: int = 2, suffix: str = "") -> Formatter:
    def f(v: object) -> str:
        x = float(v)  # type: ignore[arg-type]
        return "–" if not math.isfinite(x) else f"{x:.{digits}f}{suffix}"
    return f


def fmt_int(v: object) -> str:
    x = float(v)  # type: ignore[arg-type]
    return "–" if not math.isfinite(x) else str(int(x))


def fmt_text(v: object) -> str:
    return str(v) if v is not None else ""


@dataclass(slots=True)
class Column:
    """One column: ``values`` has one entry per row (float array, or strings)."""

    key: str
    title: str
    values: npt.NDArray
    fmt: Formatter = fmt_text
    _rank: npt.NDArray[np.int64] | None = field(default=None, repr=False)

    def __post_init__(self) -> None:
        v = np.asarray(self.values)
        if v.dtype.kind in "biuf":
            self.values = v.astype(np.float64, copy=False)
        else:
            self.values = np.array(["" if x is None else str(x) for x in v.tolist()], dtype=str) \
                if v.dtype.kind == "O" else v.astype(str)
        if self.fmt is fmt_text and self.numeric:
            self.fmt = fmt_float(2)

    @property
    def numeric(self) -> bool:
        return self.values.dtype.kind == "f"

    def sort_key(self) -> npt.NDArray[np.float64]:
        """Numbers as they are; text as its rank among the column's distinct values."""
        if self.numeric:
            return self.values
        if self._rank is None:
            _, inv = np.unique(self.values, return_inverse=True)
            self._rank = inv.astype(np.int64)
        return self._rank.astype(np.float64)

    def set(self, rows: npt.ArrayLike, value: object) -> None:
        self.values[np.asarray(rows)] = value
        self._rank = None


@dataclass(frozen=True, slots=True)
class Page:
    """What the renderer draws: the rows of one page, already formatted."""

    number: int  # 0-based
    count: int  # pages in the current order (>= 1)
    total: int  # rows in the current order
    start: int  # position in the order of the first row shown
    rows: tuple[int, ...]  # table row numbers on this page
    cells: tuple[tuple[str, ...], ...]  # formatted cells, one tuple per row, in ``columns`` order
    columns: tuple[str, ...]  # keys of the columns formatted


class TableModel:
    """Rows identified by ``ids`` (unique strings), described by ``columns``."""

    def __init__(self, ids: Sequence[str] | npt.NDArray, columns: Iterable[Column]) -> None:
        self.ids = np.asarray(ids, dtype=str)
        self.columns: dict[str, Column] = {}
        for c in columns:
            if len(c.values) != len(self.ids):
                raise ValueError(f"column {c.key!r} has {len(c.values)} values for {len(self.ids)} rows")
            self.columns[c.key] = c
        self._orders: dict[tuple[str, bool], npt.NDArray[np.int64]] = {}
        self._by_id: dict[str, int] | None = None

    def __len__(self) -> int:
        return len(self.ids)

    def column(self, key: str) -> Column:
        try:
            return self.columns[key]
        except KeyError:
            raise KeyError(f"no column {key!r}; columns: {list(self.columns)}") from None

    def add(self, column: Column) -> None:
        if len(column.values) != len(self.ids):
            raise ValueError(f"column {column.key!r} has {len(column.values)} values for {len(self.ids)} rows")
        self.columns[column.key] = column
        self._forget(column.key)

    def set_value(self, key: str, rows: npt.ArrayLike, value: object) -> None:
        """Change cells in place (a live result arrived); only that column's sort is redone."""
        self.column(key).set(rows, value)
        self._forget(key)

    def _forget(self, key: str) -> None:
        for k in [k for k in self._orders if k[0] == key]:
            del self._orders[k]

    # -- sort and filter ---------------------------------------------------------------------
    def sorted_rows(self, key: str | None, descending: bool = False) -> npt.NDArray[np.int64]:
        """All rows ordered by column ``key`` (None: row order). Stable: ties keep row order;
        empty values (NaN, "") go last in both directions. Cached until the column changes."""
        if key is None:
            return np.arange(len(self.ids), dtype=np.int64)
        ck = (key, bool(descending))
        if ck not in self._orders:
            col = self.column(key)
            k = col.sort_key()
            empty = ~np.isfinite(k) if col.numeric else (col.values == "")
            k = np.where(empty, 0.0, k)
            self._orders[ck] = np.lexsort((np.arange(len(k)), -k if descending else k, empty)).astype(np.int64)
        return self._orders[ck]

    def order(self, key: str | None = None, descending: bool = False,
              mask: npt.NDArray[np.bool_] | None = None) -> npt.NDArray[np.int64]:
        """Rows selected by ``mask`` (None: all), ordered by ``key``."""
        rows = self.sorted_rows(key, descending)
        if mask is None:
            return rows
        mask = np.asarray(mask, dtype=bool)
        if mask.shape != (len(self.ids),):
            raise ValueError(f"mask of shape {mask.shape} for {len(self.ids)} rows")
        return rows[mask[rows]]

    def equals(self, key: str, value: object) -> npt.NDArray[np.bool_]:
        col = self.column(key)
        if col.numeric:
            return col.values == float(value)  # type: ignore[arg-type]
        return col.values == str(value)

    def isin(self, key: str, values: Iterable[object]) -> npt.NDArray[np.bool_]:
        col = self.column(key)
        vals = list(values)
        return np.isin(col.values, np.asarray(vals, dtype=col.values.dtype if not col.numeric else float))

    def contains(self, key: str, text: str) -> npt.NDArray[np.bool_]:
        """Case-insensitive substring match on a text column."""
        col = self.column(key)
        if not text:
            return np.ones(len(self.ids), dtype=bool)
        vals = col.values if not col.numeric else np.array([col.fmt(v) for v in col.values], dtype=str)
        return np.char.find(np.char.lower(vals), text.lower()) >= 0

    # -- pages and lookup --------------------------------------------------------------------
    def page(self, order: npt.NDArray[np.int64], number: int, size: int, columns: Sequence[str]) -> Page:
        """Page ``number`` (clamped) of ``order``, ``size`` rows, cells of ``columns`` formatted."""
        if size < 1:
            raise ValueError("page size must be >= 1")
        total = len(order)
        count = max(1, -(-total // size))
        number = max(0, min(int(number), count - 1))
        start = number * size
        rows = tuple(int(r) for r in order[start:start + size])
        cols = [self.column(k) for k in columns]
        cells = tuple(tuple(c.fmt(c.values[r]) for c in cols) for r in rows)
        return Page(number, count, total, start, rows, cells, tuple(columns))

    def page_of(self, order: npt.NDArray[np.int64], row: int, size: int) -> int | None:
        """The page of ``order`` that holds ``row`` (None when it is filtered out)."""
        hit = np.flatnonzero(order == row)
        return int(hit[0]) // size if len(hit) else None

    def row_of_id(self, sample_id: str) -> int | None:
        if self._by_id is None:
            self._by_id = {s: i for i, s in enumerate(self.ids.tolist())}
        return self._by_id.get(sample_id)

    def find(self, query: str, index_key: str | None = "index") -> int | None:
        """The row ``query`` names: an exact id, else (a number) the row whose ``index_key``
        column equals it, else the first id containing it (case-sensitive first, then not)."""
        q = query.strip()
        if not q:
            return None
        row = self.row_of_id(q)
        if row is not None:
            return row
        if re.fullmatch(r"\d+", q) and index_key is not None and index_key in self.columns:
            hit = np.flatnonzero(self.equals(index_key, int(q)))
            if len(hit):
                return int(hit[0])
        hit = np.flatnonzero(np.char.find(self.ids, q) >= 0)
        if len(hit):
            return int(hit[0])
        hit = np.flatnonzero(self.contains_id(q))
        return int(hit[0]) if len(hit) else None

    def contains_id(self, text: str) -> npt.NDArray[np.bool_]:
        return np.char.find(np.char.lower(self.ids), text.lower()) >= 0
