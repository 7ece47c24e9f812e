"""A results folder read for the viewer: the columns the triage needs, without a Python object
per row (string columns stay arrow arrays or become small dictionaries).

:func:`cmacf_viz.results.read_results` turns every string column into a list of Python strings
(eight columns × 275,000 rows for five models over Jacquard, seconds on a busy machine); the
viewer needs the strings of a few rows only (the one it draws) and the rest as codes. The table
is still validated by the results package's own ``read_table`` (schema, clear error naming the
file), so there is one definition of the format.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import pyarrow as pa
import pyarrow.compute as pc

from cmacf_viz.results.reader import (
    flat_top_k,
    open_table,
    read_summary,
    row_grasps,
    summary_checkpoint_hash,
)


def _codes(col: pa.ChunkedArray) -> tuple[list[str | None], npt.NDArray[np.int64]]:
    """A string column as (distinct values, per-row code); null is its own value."""
    enc = pc.dictionary_encode(col.combine_chunks(), null_encoding="encode")
    values = enc.dictionary.to_pylist()
    return values, enc.indices.to_numpy(zero_copy_only=False).astype(np.int64)


@dataclass(slots=True)
class ResultsColumns:
    """One results folder: per-row numpy columns, string columns as codes, ``top_k`` flattened."""

    path: Path
    summary: dict[str, Any]
    sample_ids: pa.Array
    index: npt.NDArray[np.int64]
    label_values: list[str | None]
    label_code: npt.NDArray[np.int64]
    reason: npt.NDArray[np.str_]
    numbers: dict[str, npt.NDArray[Any]]
    strings: dict[str, pa.Array]
    top_k_offsets: npt.NDArray[np.int64]
    top_k: dict[str, npt.NDArray[np.float32]] = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.index)

    @property
    def labels(self) -> list[str]:
        """Model labels in the order of the summary, else first seen in the table."""
        present = [v for v in self.label_values if v is not None]
        models = self.summary.get("models")
        if isinstance(models, dict) and models:
            return [m for m in models if m in present] + [m for m in present if m not in models]
        first = {v: int(np.argmax(self.label_code == k)) for k, v in enumerate(self.label_values) if v is not None}
        return sorted(first, key=first.__getitem__)

    def rows_of(self, label: str) -> npt.NDArray[np.int64]:
        return np.flatnonzero(self.label_code == self.label_values.index(label))

    def string(self, name: str, row: int) -> str | None:
        return self.strings[name][row].as_py()

    def sample_id(self, row: int) -> str:
        return str(self.sample_ids[row].as_py())

    def grasps(self, row: int) -> npt.NDArray[np.float32]:
        """Row ``row``'s stored top-k as (k, 6): x, y, angle, width, length, quality."""
        return row_grasps(self.top_k_offsets, self.top_k, row)

    def checkpoint_hash(self, label: str) -> str | None:
        return summary_checkpoint_hash(self.summary, label)


def read_columns(path: str | Path) -> ResultsColumns:
    """A results folder (or its ``per_sample.parquet``) for the viewer; ``ResultsError`` names
    the file when it is missing or not in the schema."""
    folder, table = open_table(path)
    labels, code = _codes(table.column("model_label"))
    reasons, rcode = _codes(table.column("reason"))
    reason = np.asarray(["" if r is None else r for r in reasons], dtype=str)[rcode] if len(rcode) \
        else np.zeros(0, dtype=str)
    numbers = {n: table.column(n).combine_chunks().to_numpy(zero_copy_only=False)
               for n in ("best_iou", "delta_theta_deg", "pass@0.25", "top_score", "n_gt")}
    numbers["pass@0.25"] = numbers["pass@0.25"].astype(bool)
    strings = {n: table.column(n).combine_chunks() for n in ("model_name", "checkpoint", "checkpoint_hash")}
    offsets, top_k = flat_top_k(table)
    summary = read_summary(folder)
    return ResultsColumns(folder, summary, table.column("sample_id").combine_chunks(),
                          table.column("index").combine_chunks().to_numpy(zero_copy_only=False).astype(np.int64),
                          labels, code, reason, numbers, strings, offsets, top_k)


def matches(ids: pa.Array, index: npt.NDArray[np.int64], sample_ids: pa.Array) -> npt.NDArray[np.bool_]:
    """Per row: does the dataset's id at ``index`` equal the row's ``sample_id``? (in arrow)"""
    n = len(ids)
    ok = (index >= 0) & (index < n)
    if not len(index) or not n:
        return np.zeros(len(index), bool)
    taken = pc.take(ids, pa.array(np.where(ok, index, 0)))
    eq = pc.equal(taken, sample_ids).to_numpy(zero_copy_only=False)
    return ok & np.asarray(eq, dtype=bool)
