"""A results folder in the real format (``per_sample.parquet`` in ``cmacf_viz.results.SCHEMA`` +
``summary.json``) with chosen verdicts, for the viewer's ``--results`` tests and bench
(written column-wise with pyarrow, so 55,000 rows take a fraction of a second)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pyarrow as pa

from cmacf_viz.results import (
    GRASP_FIELDS,
    PASS_COLUMNS,
    SCHEMA,
    ids_hash,
    write_summary,
    write_table,
)


def write_results(out: Path, ids: Sequence[str], models: Sequence[str], *, best_iou: np.ndarray | None = None,
                  top_k: int = 5, seed: int = 0, label_source: str = "original",
                  checkpoint_hash: dict[str, str] | None = None, shape: tuple[int, int] = (96, 128),
                  object_ids: Sequence[str | None] | None = None, summary_ids: Sequence[str] | None = None,
                  grasps: dict[str, np.ndarray] | None = None) -> Path:
    """Write ``out/per_sample.parquet`` + ``out/summary.json``: one row per (sample, model).

    ``best_iou`` (n_samples, n_models) picks the verdicts (random when None; ``pass@t`` is
    ``best_iou >= t``, reason ``ok`` / ``iou``); ``grasps[model]`` (n_samples, top_k, 6) the
    stored top-k (random inside ``shape`` when None)."""
    rng = np.random.default_rng(seed)
    n, k = len(ids), len(models)
    iou = rng.random((n, k)).astype(np.float32) if best_iou is None else np.asarray(best_iou, np.float32)
    cols: dict[str, list] = {c: [] for c in SCHEMA.names}
    flat: dict[str, list[np.ndarray]] = {f: [] for f in GRASP_FIELDS}
    offsets = [0]
    hashes = checkpoint_hash or {m: f"{j:016x}" for j, m in enumerate(models)}
    h, w = shape
    for j, m in enumerate(models):
        cols["sample_id"].append(np.asarray(ids, dtype=object))
        cols["index"].append(np.arange(n, dtype=np.int32))
        cols["object_id"].append(np.asarray(object_ids if object_ids is not None else [None] * n, dtype=object))
        cols["split"].append(np.full(n, None, dtype=object))
        cols["model_label"].append(np.full(n, m, dtype=object))
        cols["model_name"].append(np.full(n, m.split("·")[0], dtype=object))
        cols["checkpoint"].append(np.full(n, None, dtype=object))
        cols["checkpoint_hash"].append(np.full(n, hashes[m], dtype=object))
        cols["best_iou"].append(iou[:, j])
        cols["delta_theta_deg"].append(rng.uniform(0, 60, n).astype(np.float32))
        for t, c in zip((0.25, 0.30, 0.35, 0.40), PASS_COLUMNS, strict=True):
            cols[c].append(iou[:, j] >= t)
        cols["reason"].append(np.where(iou[:, j] >= 0.25, "ok", "iou").astype(object))
        cols["n_gt"].append(np.full(n, 4, dtype=np.int32))
        g = grasps[m] if grasps and m in grasps else np.concatenate([
            rng.uniform(0.2, 0.8, (n, top_k, 1)) * w, rng.uniform(0.2, 0.8, (n, top_k, 1)) * h,
            rng.uniform(-1.5, 1.5, (n, top_k, 1)), rng.uniform(10, 30, (n, top_k, 1)),
            rng.uniform(5, 15, (n, top_k, 1)), np.sort(rng.random((n, top_k, 1)), axis=1)[:, ::-1]], axis=2)
        g = np.asarray(g, dtype=np.float32)
        cols["top_score"].append(g[:, 0, 5])
        for f_i, f in enumerate(GRASP_FIELDS):
            flat[f].append(g[:, :, f_i].reshape(-1))
        offsets.extend((offsets[-1] + top_k * np.arange(1, n + 1)).tolist())
    arrays = []
    for name in SCHEMA.names:
        typ = SCHEMA.field(name).type
        if name == "top_k":
            structs = pa.StructArray.from_arrays([pa.array(np.concatenate(flat[f]), pa.float32())
                                                  for f in GRASP_FIELDS], fields=list(typ.value_type))
            arrays.append(pa.ListArray.from_arrays(pa.array(offsets, pa.int32()), structs, type=typ))
        else:
            arrays.append(pa.array(np.concatenate(cols[name]), type=typ))
    table = pa.Table.from_arrays(arrays, schema=SCHEMA)
    out.mkdir(parents=True, exist_ok=True)
    write_table(table, out / "per_sample.parquet")
    write_summary({"ids_hash": ids_hash(summary_ids if summary_ids is not None else ids),
                   "label_source": label_source,
                   "models": {m: {"model": m.split("·")[0], "checkpoint": None, "checkpoint_hash": hashes[m]}
                              for m in models}}, out)
    return out
