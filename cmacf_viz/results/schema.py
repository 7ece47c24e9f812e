"""The per-sample results table (``DIR/per_sample.parquet``) and the stale-result keys.

One row per (sample, model instance). Pure pyarrow + numpy, no torch: the viewer imports this to
triage from results computed elsewhere (a GPU node, a cluster) without running a model.

The columns are documented in ``docs/data.md`` ("Evaluation results"); :data:`SCHEMA` is the
single definition the writer enforces and the reader expects.
"""

from __future__ import annotations

import hashlib
from collections.abc import Iterable
from pathlib import Path

import pyarrow as pa

#: The Jaccard thresholds of the ``pass@t`` columns (the published metric's four).
PASS_THRESHOLDS: tuple[float, ...] = (0.25, 0.30, 0.35, 0.40)
PASS_COLUMNS: tuple[str, ...] = tuple(f"pass@{t:.2f}" for t in PASS_THRESHOLDS)
#: ``reason`` at 0.25: one vocabulary across eval, the app and the recordings.
REASONS: tuple[str, ...] = ("ok", "iou", "angle", "no_prediction", "no_gt", "background")
#: Fields of one stored grasp: image pixels, angle in radians (``core/grasp.py`` conventions);
#: ``width`` is the gripper opening (along the jaw axis), ``length`` the jaw size, ``quality``
#: the model's score.
GRASP_FIELDS: tuple[str, ...] = ("x", "y", "angle", "width", "length", "quality")

GRASP_TYPE = pa.struct([(f, pa.float32()) for f in GRASP_FIELDS])

SCHEMA = pa.schema([
    ("sample_id", pa.string()),
    ("index", pa.int32()),
    ("object_id", pa.string()),
    ("split", pa.string()),
    ("model_label", pa.string()),
    ("model_name", pa.string()),
    ("checkpoint", pa.string()),
    ("checkpoint_hash", pa.string()),
    ("best_iou", pa.float32()),
    ("delta_theta_deg", pa.float32()),
    *((c, pa.bool_()) for c in PASS_COLUMNS),
    ("reason", pa.string()),
    ("n_gt", pa.int32()),
    ("top_score", pa.float32()),
    ("top_k", pa.list_(GRASP_TYPE)),
], metadata={b"cmacf_viz.results": b"1"})

#: the file names inside a results folder
PER_SAMPLE = "per_sample.parquet"
SUMMARY = "summary.json"
#: the columns that identify a row (sorting by them gives a canonical order)
KEY_COLUMNS: tuple[str, ...] = ("model_label", "index", "sample_id")

HASH_LEN = 16


def ids_hash(ids: Iterable[str]) -> str:
    """Hash of a dataset's sample ids *in order*: results whose ``ids_hash`` differs from the
    open dataset's were computed on other data (or another ordering) and are stale."""
    # the same value as the data manifest's ``ids_sha256`` (pipeline/splitting.py)
    return hashlib.sha256("\n".join(str(i) for i in ids).encode("utf-8")).hexdigest()[:HASH_LEN]


def file_hash(path: str | Path) -> str:
    """Content hash of a checkpoint file (its bytes, not its name or date)."""
    from cmacf_viz.models.checkpoints import file_sha256

    return file_sha256(path)[:HASH_LEN]


def untrained_hash(model_name: str, seed: int | None = None) -> str:
    """The ``checkpoint_hash`` of a model run without weights (its seeded initialisation)."""
    return "untrained:" + hashlib.sha256(f"{model_name}:{seed}".encode()).hexdigest()[:HASH_LEN]
