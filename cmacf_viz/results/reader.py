"""Read a results folder back as numpy columns + the summary, fast enough for a whole dataset
(55,000 rows in well under a second): no per-row Python objects except the string columns."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import pyarrow as pa
import pyarrow.parquet as pq

from cmacf_viz.results.schema import GRASP_FIELDS, PER_SAMPLE, SCHEMA, SUMMARY
from cmacf_viz.results.writer import ResultsError


@dataclass(slots=True)
class Results:
    """A results folder in memory.

    ``columns``: every scalar column of :data:`~cmacf_viz.results.schema.SCHEMA` as a numpy array
    (strings as object arrays, null as None). ``top_k_offsets`` (``rows + 1``) and ``top_k``
    (``{field: float32 array}``) hold the list column flattened: row *i*'s grasps are
    ``top_k_offsets[i]:top_k_offsets[i+1]``. ``summary`` is ``summary.json`` ({} when absent).
    """

    path: Path
    columns: dict[str, npt.NDArray[Any]]
    top_k_offsets: npt.NDArray[np.int64]
    top_k: dict[str, npt.NDArray[np.float32]]
    summary: dict[str, Any] = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.top_k_offsets) - 1

    @property
    def labels(self) -> list[str]:
        """Model labels in the order of the summary (else first seen in the table)."""
        models = self.summary.get("models")
        if isinstance(models, dict) and models:
            return list(models)
        return list(dict.fromkeys(self.columns["model_label"].tolist()))

    def rows_of(self, label: str) -> npt.NDArray[np.int64]:
        """Row numbers of one model instance."""
        return np.flatnonzero(self.columns["model_label"] == label)

    def grasps(self, row: int) -> npt.NDArray[np.float32]:
        """Row ``row``'s stored top-k as ``(k, 6)``: x, y, angle, width, length, quality."""
        return row_grasps(self.top_k_offsets, self.top_k, row)

    def checkpoint_hash(self, label: str) -> str | None:
        return summary_checkpoint_hash(self.summary, label)


def row_grasps(offsets: npt.NDArray[np.int64], top_k: dict[str, npt.NDArray[np.float32]],
               row: int) -> npt.NDArray[np.float32]:
    """Row ``row`` of a flattened ``top_k`` (see :func:`flat_top_k`) as ``(k, 6)``."""
    a, b = int(offsets[row]), int(offsets[row + 1])
    return np.stack([top_k[f][a:b] for f in GRASP_FIELDS], axis=1)


def summary_checkpoint_hash(summary: dict[str, Any], label: str) -> str | None:
    """The checkpoint hash ``summary.json`` gives model instance ``label`` (None when absent)."""
    m = summary.get("models", {}).get(label)
    return m.get("checkpoint_hash") if isinstance(m, dict) else None


def _column(col: pa.ChunkedArray) -> npt.NDArray[Any]:
    arr = col.combine_chunks()
    if pa.types.is_string(arr.type) or pa.types.is_large_string(arr.type):
        return np.asarray(arr.to_pylist(), dtype=object)
    if pa.types.is_boolean(arr.type):
        return arr.to_numpy(zero_copy_only=False).astype(bool)
    return arr.to_numpy(zero_copy_only=False)


def read_table(path: str | Path) -> pa.Table:
    """``per_sample.parquet`` as an arrow table in the schema (a clear error naming the file)."""
    path = Path(path)
    try:
        table = pq.read_table(path)
    except (OSError, pa.ArrowInvalid) as e:
        raise ResultsError(f"{path}: not a readable results table ({e})") from None
    if table.schema.names != SCHEMA.names:
        raise ResultsError(f"{path}: columns {table.schema.names} are not the results schema")
    return table.cast(SCHEMA)


def open_table(path: str | Path) -> tuple[Path, pa.Table]:
    """A results folder (or its ``per_sample.parquet``) -> (the folder, its table in the schema)."""
    path = Path(path)
    folder = path.parent if path.suffix == ".parquet" else path
    table_path = path if path.suffix == ".parquet" else path / PER_SAMPLE
    if not table_path.is_file():
        raise ResultsError(f"{table_path}: no results table (run `cmacf-viz eval --out {folder}`)")
    return folder, read_table(table_path)


def flat_top_k(table: pa.Table) -> tuple[npt.NDArray[np.int64], dict[str, npt.NDArray[np.float32]]]:
    """The ``top_k`` list column flattened: (offsets, ``rows + 1``, from 0; ``{field: float32 array}``)."""
    tk = table.column("top_k").combine_chunks()
    offsets = tk.offsets.to_numpy().astype(np.int64)
    offsets -= offsets[0]  # a sliced list array's offsets need not start at 0
    fields = tk.flatten().flatten()  # struct fields, respecting any slice offset
    top_k = {f: a.to_numpy(zero_copy_only=False).astype(np.float32, copy=False)
             for f, a in zip(GRASP_FIELDS, fields, strict=True)}
    return offsets, top_k


def read_summary(folder: Path) -> dict[str, Any]:
    """``summary.json`` of a results folder ({} when absent; a clear error naming the file and line)."""
    sp = folder / SUMMARY
    if not sp.is_file():
        return {}
    try:
        return json.loads(sp.read_text())
    except json.JSONDecodeError as e:
        raise ResultsError(f"{sp}: line {e.lineno}: {e.msg}") from None


def read_results(path: str | Path) -> Results:
    """A results folder (or its ``per_sample.parquet``) -> :class:`Results`."""
    folder, table = open_table(path)
    columns = {n: _column(table.column(n)) for n in SCHEMA.names if n != "top_k"}
    offsets, top_k = flat_top_k(table)
    return Results(folder, columns, offsets, top_k, read_summary(folder))
