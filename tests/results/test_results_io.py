"""The results table: written in the schema, read back with plain pyarrow and with read_results."""

from __future__ import annotations

import json

import numpy as np
import pyarrow.parquet as pq
import pytest

from cmacf_viz.results import (
    PASS_COLUMNS,
    SCHEMA,
    ResultsError,
    duplicate_keys,
    ids_hash,
    read_results,
    rows_table,
    sort_table,
    top_k_structs,
    write_summary,
    write_table,
)


def _row(i: int, label: str = "m", k: int = 3) -> dict:
    g = np.array([[10 + i, 20, 0.5, 30, 15]] * k, dtype=np.float64)
    return {"sample_id": f"s{i}", "index": i, "object_id": f"o{i // 2}", "split": None,
            "model_label": label, "model_name": "ggcnn", "checkpoint": None, "checkpoint_hash": "abc",
            "best_iou": 0.1 * (i % 10), "delta_theta_deg": float("nan") if i == 3 else 5.0 + i,
            **{c: bool(i % (j + 2)) for j, c in enumerate(PASS_COLUMNS)},
            "reason": "ok" if i % 2 else "iou", "n_gt": i, "top_score": 0.9 - 0.01 * i,
            "top_k": top_k_structs(g, np.linspace(1, 0.5, k))}


def test_written_table_reads_back_with_pyarrow(tmp_path):
    rows = [_row(i) for i in range(6)] + [_row(i, "m2", k=0) for i in range(6)]
    write_table(rows_table(rows), tmp_path / "per_sample.parquet")
    write_summary({"ids_hash": ids_hash([f"s{i}" for i in range(6)]), "label_source": "original",
                   "models": {"m": {"checkpoint_hash": "abc"}, "m2": {"checkpoint_hash": "def"}}}, tmp_path)
    t = pq.read_table(tmp_path / "per_sample.parquet")
    assert t.schema.equals(SCHEMA, check_metadata=False)
    assert t.num_rows == 12
    assert t.column("sample_id").to_pylist()[:2] == ["s0", "s1"]
    assert t.column("split").to_pylist()[0] is None
    assert t.column("pass@0.25").to_pylist()[:3] == [False, True, False]
    tk = t.column("top_k").to_pylist()
    assert len(tk[0]) == 3 and tk[0][0]["x"] == 10.0 and tk[0][0]["quality"] == 1.0
    assert tk[6] == []
    r = read_results(tmp_path)
    assert len(r) == 12 and r.labels == ["m", "m2"]
    assert r.columns["best_iou"].dtype == np.float32 and r.columns["pass@0.40"].dtype == bool
    assert np.isnan(r.columns["delta_theta_deg"][3])
    np.testing.assert_allclose(r.grasps(1)[:, 0], [11, 11, 11])
    assert r.grasps(7).shape == (0, 6)
    assert list(r.rows_of("m2")) == list(range(6, 12))
    assert r.checkpoint_hash("m2") == "def"
    assert json.loads((tmp_path / "summary.json").read_text())["label_source"] == "original"
    assert not list(tmp_path.glob(".*tmp"))


def test_sort_and_duplicates_and_bad_rows(tmp_path):
    rows = [_row(i, lab) for i in (4, 1, 3) for lab in ("b", "a")]
    t = sort_table(rows_table(rows), ["a", "b"])
    assert t.column("model_label").to_pylist() == ["a"] * 3 + ["b"] * 3
    assert t.column("index").to_pylist() == [1, 3, 4, 1, 3, 4]
    assert duplicate_keys(rows_table(rows + [_row(1, "a")])) == [("a", 1)]
    bad = _row(0)
    bad["reason"] = "weird"
    with pytest.raises(ResultsError, match="unknown reason"):
        rows_table([bad])
    (tmp_path / "per_sample.parquet").write_text("not parquet")
    with pytest.raises(ResultsError, match="per_sample.parquet"):
        read_results(tmp_path)


def test_reader_reads_a_whole_dataset_sized_table(tmp_path):
    n = 55_000
    rng = np.random.default_rng(0)
    import pyarrow as pa

    k = 5
    structs = pa.StructArray.from_arrays([pa.array(rng.random(n * k, dtype=np.float32)) for _ in range(6)],
                                         names=[f.name for f in SCHEMA.field("top_k").type.value_type])
    tk = pa.ListArray.from_arrays(pa.array(np.arange(0, n * k + 1, k, dtype=np.int32)), structs)
    cols = {"sample_id": pa.array([f"id{i}" for i in range(n)]), "index": pa.array(np.arange(n, dtype=np.int32)),
            "object_id": pa.array([f"o{i // 5}" for i in range(n)]), "split": pa.nulls(n, pa.string()),
            "model_label": pa.array(["m"] * n), "model_name": pa.array(["m"] * n),
            "checkpoint": pa.nulls(n, pa.string()), "checkpoint_hash": pa.array(["h"] * n),
            "best_iou": pa.array(rng.random(n, dtype=np.float32)),
            "delta_theta_deg": pa.array(rng.random(n, dtype=np.float32)),
            **{c: pa.array(rng.random(n) > 0.5) for c in PASS_COLUMNS},
            "reason": pa.array(["ok"] * n), "n_gt": pa.array(np.ones(n, dtype=np.int32)),
            "top_score": pa.array(rng.random(n, dtype=np.float32)), "top_k": tk}
    write_table(pa.table(cols, schema=SCHEMA), tmp_path / "per_sample.parquet")
    r = read_results(tmp_path)
    assert len(r) == n and r.grasps(n - 1).shape == (5, 6)
    assert r.columns["sample_id"][n - 1] == f"id{n - 1}" and r.columns["split"][0] is None


def test_columns_table_equals_rows_table(tmp_path):
    from cmacf_viz.results import GRASP_FIELDS
    from cmacf_viz.results.writer import columns_table

    rows = [_row(i, k=i % 3) for i in range(7)]
    cols = {n: [r[n] for r in rows] for n in SCHEMA.names if n != "top_k"}
    counts = [len(r["top_k"]) for r in rows]
    offsets = np.concatenate([[0], np.cumsum(counts)])
    flat = np.array([[g[f] for f in GRASP_FIELDS] for r in rows for g in r["top_k"]]).reshape(-1, 6)
    a, b = tmp_path / "a.parquet", tmp_path / "b.parquet"
    write_table(columns_table(cols, offsets, flat), a)
    write_table(rows_table(rows), b)
    assert a.read_bytes() == b.read_bytes()  # (Table.equals says NaN != NaN)
    cols["reason"][0] = "nope"
    with pytest.raises(ResultsError, match="unknown reasons"):
        columns_table(cols, offsets, flat)
