"""Batch recordings of real (random-init) models on real Jacquard samples, read back."""

from __future__ import annotations

import pytest
from record_utils import column, read_rrd, rows_by_sample
from typer.testing import CliRunner

from cmacf_viz.record import layout as L
from cmacf_viz.record.batch import record_batch, split_indices

MODELS = ["ggcnn", "grconvnet3"]


@pytest.fixture(scope="module")
def predictors():
    import torch

    from cmacf_viz.pipeline.predictor import Predictor

    torch.manual_seed(0)
    return [Predictor.load(m, init="random", threads=1) for m in MODELS]


def test_batch_scalars_equal_the_evaluator(tmp_path, jacquard_samples, predictors):
    from cmacf_viz.data.open import open_dataset
    from cmacf_viz.pipeline.evaluate import evaluate

    ds = open_dataset(jacquard_samples)
    idx = [0, 5]
    out = tmp_path / "b.rrd"
    res = record_batch(ds, predictors, out, indices=idx, progress=False)
    recs, tables = read_rrd(out)
    assert [r.application_id for r in recs] == ["cmacf-viz"]
    assert res.timing_s["inference"] > 0 and res.timing_s["logging"] > 0
    for p in predictors:
        ref = evaluate(p, ds, idx)  # the evaluator's own run over the same samples
        iou = rows_by_sample(tables[L.model_metric(p.name, "best_iou")], "Scalars:scalars")
        assert sorted(iou) == idx
        for row in ref.rows:
            assert iou[row.index] == [pytest.approx(row.best_iou)]
            for t in ref.thresholds:
                got = rows_by_sample(tables[L.model_success(p.name, t)], "Scalars:scalars")[row.index]
                assert got == [float(row.success[t])]
        for t, acc in ref.accuracy.items():
            assert res.accuracy(p.name)[t] == pytest.approx(acc)
            final = rows_by_sample(tables[L.summary_accuracy(p.name, t)], "Scalars:scalars")[idx[-1]]
            assert final == [pytest.approx(acc)]
        strips = rows_by_sample(tables[L.model_grasps(p.name)], "LineStrips2D:strips")
        assert sorted(strips) == idx
    # one subtree per model, and nothing else under /models
    models_seen = {e.split("/")[2] for e in tables if e.startswith("/models/")}
    assert models_seen == set(MODELS)
    h = rows_by_sample(tables[L.PINHOLE], "Pinhole:resolution")
    assert h[0] == [[1024.0, 1024.0]]


def test_cli_record_end_to_end(tmp_path, jacquard_samples):
    from cmacf_viz.cli import app

    out = tmp_path / "run.rrd"
    r = CliRunner().invoke(app, ["record", "--data", str(jacquard_samples), "--model", "ggcnn", "--model",
                                 "grconvnet3", "--random-init", "--limit", "2", "--no-progress", str(out)])
    assert r.exit_code == 0, r.output
    assert "ggcnn: @0.25:" in r.output and "grconvnet3: @0.25:" in r.output
    _, tables = read_rrd(out)
    for m in MODELS:
        assert sorted(rows_by_sample(tables[L.model_grasps(m)], "LineStrips2D:strips")) == [0, 1]
        assert L.summary_accuracy(m, 0.25) in tables
    texts = column(tables[L.INFO], "TextDocument:text")
    assert any("jacquard" in t[0] for t in texts if t)


def test_cli_rejects_bad_input(tmp_path, jacquard_samples):
    from cmacf_viz.cli import app

    runner = CliRunner()
    r = runner.invoke(app, ["record", "--data", str(jacquard_samples), "--model", "nonesuch", str(tmp_path / "x.rrd")])
    assert r.exit_code != 0 and "nonesuch" in r.output
    r = runner.invoke(app, ["record", "--data", str(tmp_path / "missing"), "--model", "ggcnn", "--random-init",
                            str(tmp_path / "x.rrd")])
    assert r.exit_code != 0 and "missing" in r.output
    r = runner.invoke(app, ["record", "--data", str(jacquard_samples), "--model", "ggcnn", str(tmp_path / "x.txt")])
    assert r.exit_code != 0 and ".rrd" in r.output


def test_splits(jacquard_samples):
    from cmacf_viz.data.open import open_dataset

    ds = open_dataset(jacquard_samples)
    train, test = split_indices(ds, "train"), split_indices(ds, "test")
    assert set(train).isdisjoint(test) and sorted(train + test) == list(range(len(ds)))
    assert split_indices(ds, "all", limit=3) == [0, 1, 2]
    with pytest.raises(ValueError):
        split_indices(ds, "val")


def test_duplicate_models_are_refused(tmp_path, predictors):
    with pytest.raises(ValueError, match="once"):
        record_batch([], [predictors[0], predictors[0]], tmp_path / "d.rrd", progress=False)
    empty = record_batch([], predictors[:1], tmp_path / "e.rrd", progress=False)
    assert empty.indices == [] and empty.inference_share == 0.0  # only closing the file took time
