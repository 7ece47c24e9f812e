"""``record --results DIR``: the batch comparison recording from stored results, no inference,
with the stored verdicts and grasps (read back with Rerun's own reader)."""

from __future__ import annotations

import numpy as np
import pytest
from record_utils import read_rrd, rows_by_sample
from typer.testing import CliRunner

from cmacf_viz.cli import app
from cmacf_viz.record import layout as L
from cmacf_viz.results import PASS_COLUMNS, PASS_THRESHOLDS, read_results

runner = CliRunner()


def test_record_from_stored_results_on_real_jacquard(jacquard_samples, tmp_path, monkeypatch):
    monkeypatch.setenv("XDG_DATA_HOME", str(tmp_path / "xdg"))
    res_dir = tmp_path / "eval"
    r = runner.invoke(app, ["eval", "-m", "ggcnn", "-m", "ggcnn@again", "-d", str(jacquard_samples),
                            "-o", str(res_dir), "--limit", "3", "--no-progress"])
    assert r.exit_code == 0, r.output
    res = read_results(res_dir)
    out = tmp_path / "from_results.rrd"
    r = runner.invoke(app, ["record", str(out), "--data", str(jacquard_samples), "--results", str(res_dir),
                            "--no-progress"])
    assert r.exit_code == 0, r.output
    assert "no inference" in r.output and "3 samples from stored results" in r.output
    _, tables = read_rrd(out)
    for label in ("ggcnn", "again"):
        rows = res.rows_of(label)
        idx = res.columns["index"][rows].tolist()
        iou = rows_by_sample(tables[L.model_metric(label, "best_iou")], "Scalars:scalars")
        assert sorted(iou) == idx == [0, 1, 2]
        for row, i in zip(rows, idx, strict=True):
            assert iou[i] == [pytest.approx(float(res.columns["best_iou"][row]))]
            for t, col in zip(PASS_THRESHOLDS, PASS_COLUMNS, strict=True):
                got = rows_by_sample(tables[L.model_success(label, t)], "Scalars:scalars")[i]
                assert got == [float(res.columns[col][row])]
        strips = rows_by_sample(tables[L.model_grasps(label)], "LineStrips2D:strips")
        assert sorted(strips) == [0, 1, 2]
        # the stored top-k, corners of the first rectangle as recorded
        from cmacf_viz.core.grasp import grasps_to_corners

        first = np.asarray(strips[0][0], dtype=np.float64)[:4]
        g = res.grasps(int(rows[0]))[:1, :5].astype(np.float64)
        np.testing.assert_allclose(first, grasps_to_corners(g)[0], atol=1e-3)
        acc = res.summary["models"][label]["accuracy"]
        final = rows_by_sample(tables[L.summary_accuracy(label, 0.25)], "Scalars:scalars")[2]
        assert final == [pytest.approx(acc["0.25"])]
    # a results folder that is not one: a clear error naming it
    r = runner.invoke(app, ["record", str(tmp_path / "x.rrd"), "--data", str(jacquard_samples),
                            "--results", str(tmp_path)])
    assert r.exit_code != 0 and "no results table" in r.output
