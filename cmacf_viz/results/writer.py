"""Write results tables and summaries atomically (tmp file in the same folder, then rename), so
a process that dies mid-write leaves either the old file or nothing, never half a file that a
later read or merge would trust."""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from cmacf_viz.results.schema import GRASP_FIELDS, PASS_COLUMNS, REASONS, SCHEMA, SUMMARY


class ResultsError(ValueError):
    """A results table or folder that does not follow the schema (names the file)."""


def _atomic(path: Path, write: Any) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    try:
        write(Path(tmp))
        os.chmod(tmp, 0o644)  # mkstemp makes 0600; results are meant to be shared
        with open(tmp, "rb") as fh:
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def top_k_structs(grasps: np.ndarray, scores: np.ndarray) -> list[dict[str, float]]:
    """``(N, 5)`` grasps ``(x, y, angle, opening, jaw)`` + ``(N,)`` scores -> the ``top_k``
    column's list of structs (float32 fields)."""
    g = np.asarray(grasps, dtype=np.float32).reshape(-1, 5)
    s = np.asarray(scores, dtype=np.float32).reshape(-1)
    cols = np.concatenate([g, s[:, None]], axis=1)
    return [dict(zip(GRASP_FIELDS, (float(v) for v in row), strict=True)) for row in cols]


def rows_table(rows: Sequence[Mapping[str, Any]]) -> pa.Table:
    """Rows as dicts with the schema's keys -> a table in :data:`SCHEMA` (unknown reasons and
    missing keys are errors, not silently dropped)."""
    names = set(SCHEMA.names)
    for k, r in enumerate(rows):
        missing = names - set(r)
        if missing:
            raise ResultsError(f"row {k}: missing {sorted(missing)}")
        if r["reason"] not in REASONS:
            raise ResultsError(f"row {k} ({r['sample_id']}): unknown reason {r['reason']!r}; one of {REASONS}")
    return pa.Table.from_pylist([{n: r[n] for n in SCHEMA.names} for r in rows], schema=SCHEMA)


def columns_table(columns: Mapping[str, Any], top_k_offsets: Any, top_k: Any) -> pa.Table:
    """The table from whole columns (fast: no per-row Python objects for the numbers).

    ``columns``: every scalar column of :data:`SCHEMA` (lists or arrays; None for null strings);
    ``top_k``: ``(total, 6)`` float array of every row's grasps (x, y, angle, width, length,
    quality) one after another; ``top_k_offsets``: ``rows + 1`` int offsets into it.
    """
    missing = [n for n in SCHEMA.names if n != "top_k" and n not in columns]
    if missing:
        raise ResultsError(f"missing columns {missing}")
    bad = set(columns["reason"]) - set(REASONS)
    if bad:
        raise ResultsError(f"unknown reasons {sorted(bad)}; one of {REASONS}")
    tk = np.asarray(top_k, dtype=np.float32).reshape(-1, len(GRASP_FIELDS))
    values = pa.StructArray.from_arrays([pa.array(tk[:, j]) for j in range(len(GRASP_FIELDS))],
                                        fields=list(SCHEMA.field("top_k").type.value_type))
    lists = pa.ListArray.from_arrays(pa.array(np.asarray(top_k_offsets, dtype=np.int32)), values)
    arrays = []
    for f in SCHEMA:
        if f.name == "top_k":
            arrays.append(lists.cast(f.type))
        else:
            arrays.append(pa.array(columns[f.name], type=f.type, from_pandas=False))
    return pa.Table.from_arrays(arrays, schema=SCHEMA)


def check_table(table: pa.Table, where: str = "table") -> pa.Table:
    """The table cast to :data:`SCHEMA` (same column names required)."""
    if table.schema.names != SCHEMA.names:
        raise ResultsError(f"{where}: columns {table.schema.names} are not the results schema {SCHEMA.names}")
    return table.cast(SCHEMA) if not table.schema.equals(SCHEMA) else table


def sort_table(table: pa.Table, labels: Sequence[str] | None = None) -> pa.Table:
    """Canonical row order: model instances in ``labels`` order (default: first seen), samples
    by dataset index within each. A sharded run merged and a single-process run give the same
    table in this order."""
    lab = np.asarray(table.column("model_label").to_pylist(), dtype=object)
    order = list(labels) if labels is not None else list(dict.fromkeys(lab.tolist()))
    rank = {k: i for i, k in enumerate(order)}
    unknown = set(lab.tolist()) - set(rank)
    if unknown:
        raise ResultsError(f"rows for model labels {sorted(unknown)} not in {order}")
    lab_rank = np.array([rank[v] for v in lab], dtype=np.int64)
    index = table.column("index").to_numpy()
    perm = np.lexsort((index, lab_rank))
    return table.take(pa.array(perm))


def duplicate_keys(table: pa.Table) -> list[tuple[str, int]]:
    """``(model_label, index)`` pairs that occur more than once."""
    lab = table.column("model_label").to_pylist()
    idx = table.column("index").to_pylist()
    seen: set[tuple[str, int]] = set()
    dup = []
    for key in zip(lab, idx, strict=True):
        if key in seen:
            dup.append(key)
        seen.add(key)
    return dup


def write_table(table: pa.Table, path: str | Path) -> Path:
    """Write ``table`` (cast to :data:`SCHEMA`) to ``path`` atomically."""
    path = Path(path)
    table = check_table(table, str(path))
    return _atomic(path, lambda tmp: pq.write_table(table, tmp, compression="zstd"))


def write_summary(summary: Mapping[str, Any], out_dir: str | Path, name: str = SUMMARY) -> Path:
    """``summary.json`` written atomically (sorted keys are *not* forced: the order is today's)."""
    text = json.dumps(summary, indent=2, default=str) + "\n"
    return _atomic(Path(out_dir) / name, lambda tmp: tmp.write_text(text))


def concat_tables(tables: Iterable[pa.Table]) -> pa.Table:
    ts = [check_table(t) for t in tables]
    if not ts:
        return SCHEMA.empty_table()
    return pa.concat_tables(ts).combine_chunks()


__all__ = ["PASS_COLUMNS", "ResultsError", "check_table", "columns_table", "concat_tables", "duplicate_keys",
           "rows_table", "sort_table", "top_k_structs", "write_summary", "write_table"]
