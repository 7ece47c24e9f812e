"""Session recordings read back with Rerun's own reader: ids, paths, rows per sample, values."""

from __future__ import annotations

import threading

import numpy as np
import pytest
from record_utils import MODELS, column, read_rrd, rows_by_sample

from cmacf_viz.core.grasp import grasps_to_corners
from cmacf_viz.core.metric import evaluate_image
from cmacf_viz.record import blueprint
from cmacf_viz.record import layout as L
from cmacf_viz.record.session import SessionRecorder, closed_strips, default_path, verdict_metrics


def _record(tmp_path, sample_factory, prediction_factory, n=3, verdicts=True):
    path = tmp_path / "s.rrd"
    samples = [sample_factory(i) for i in range(n)]
    preds = [{m: prediction_factory(m, s) for m in MODELS} for s in samples]
    verd = [{m: evaluate_image(p[m].grasps, s.grasps) for m in MODELS} for s, p in zip(samples, preds, strict=True)]
    with SessionRecorder(path, MODELS) as rec:
        for i, (s, p, v) in enumerate(zip(samples, preds, verd, strict=True)):
            rec.log_sample(10 + i, s, p, v if verdicts else None)
    return path, samples, preds, verd


def test_application_id_paths_and_rows_per_sample(tmp_path, sample_factory, prediction_factory):
    path, samples, _, _ = _record(tmp_path, sample_factory, prediction_factory)
    recs, tables = read_rrd(path)
    assert [r.application_id for r in recs] == ["cmacf-viz"]
    for ent in [L.RGB, L.DEPTH, L.POINTS, L.PINHOLE, L.GT_GRASPS, L.GT_NEGATIVES]:
        assert ent in tables, ent
    for m in MODELS:
        for ent in [L.model_grasps(m), L.model_window(m), *[L.model_map(m, k) for k in L.MAP_KINDS],
                    L.model_metric(m, "best_iou"), L.model_success(m, 0.25), L.summary_accuracy(m, 0.40)]:
            assert ent in tables, ent
        # one row per sample on the sample timeline
        assert sorted(rows_by_sample(tables[L.model_grasps(m)], "LineStrips2D:strips")) == [10, 11, 12]
    assert sorted(rows_by_sample(tables[L.RGB], "EncodedImage:blob")) == [10, 11, 12]
    assert "log_time" in tables[L.RGB].column_names  # the wall-clock timeline


def test_rectangle_corners_equal_the_predictions(tmp_path, sample_factory, prediction_factory):
    path, samples, preds, _ = _record(tmp_path, sample_factory, prediction_factory)
    _, tables = read_rrd(path)
    for m in MODELS:
        strips = rows_by_sample(tables[L.model_grasps(m)], "LineStrips2D:strips")
        labels = rows_by_sample(tables[L.model_grasps(m)], "LineStrips2D:labels")
        for i, p in enumerate(preds):
            got = np.asarray(strips[10 + i], dtype=np.float64)
            want = grasps_to_corners(p[m].grasps)
            assert got.shape == (len(p[m].grasps), 5, 2)
            np.testing.assert_allclose(got[:, :4], want, atol=1e-3)  # float32 in the file
            np.testing.assert_allclose(got[:, 4], want[:, 0], atol=1e-3)  # closed loops
            assert labels[10 + i] == [f"{s:.2f}" for s in p[m].scores]
    gt = rows_by_sample(tables[L.GT_GRASPS], "LineStrips2D:strips")
    for i, s in enumerate(samples):
        np.testing.assert_allclose(np.asarray(gt[10 + i])[:, :4], grasps_to_corners(s.valid_grasps), atol=1e-3)
        assert len(gt[10 + i]) == 2  # the NaN row is not drawn


def test_scalars_equal_the_metric(tmp_path, sample_factory, prediction_factory):
    path, samples, preds, verd = _record(tmp_path, sample_factory, prediction_factory)
    _, tables = read_rrd(path)
    for m in MODELS:
        iou = rows_by_sample(tables[L.model_metric(m, "best_iou")], "Scalars:scalars")
        top = rows_by_sample(tables[L.model_metric(m, "top_score")], "Scalars:scalars")
        for i, v in enumerate(verd):
            assert iou[10 + i] == [pytest.approx(v[m].best_iou)]
            assert top[10 + i] == [pytest.approx(preds[i][m].scores[0])]
            for t in v[m].thresholds:
                got = rows_by_sample(tables[L.model_success(m, t)], "Scalars:scalars")[10 + i]
                assert got == [1.0 if v[m].success_at(t) else 0.0]
        # running accuracy ends at the mean success over the samples
        for j, t in enumerate(verd[0][m].thresholds):
            acc = rows_by_sample(tables[L.summary_accuracy(m, t)], "Scalars:scalars")
            assert acc[12] == [pytest.approx(np.mean([v[m].success[j] for v in verd]))]
    table = column(tables[L.SUMMARY_TABLE], "TextDocument:text")[-1][0]
    assert "acc@0.25" in table and all(m in table for m in MODELS)


def test_reasons_are_recorded_in_the_apps_words(tmp_path, sample_factory, prediction_factory):
    from cmacf_viz.core.metric import REASON_TEXT

    path, _, _, verd = _record(tmp_path, sample_factory, prediction_factory)
    _, tables = read_rrd(path)
    for m in MODELS:
        texts = rows_by_sample(tables[L.model_reason(m)], "TextLog:text")
        for i, v in enumerate(verd):
            assert texts[10 + i] == [f"{REASON_TEXT[v[m].reason]} ({v[m].reason})"]
    assert {v["ggcnn"].reason for v in verd} != {"ok"}  # the fixture has failures to word


def test_maps_are_placed_through_the_window(tmp_path, sample_factory, prediction_factory):
    path, samples, preds, _ = _record(tmp_path, sample_factory, prediction_factory, n=1, verdicts=False)
    _, tables = read_rrd(path)
    for m in MODELS:
        win = preds[0][m].window
        t = tables[L.model_window(m)]
        assert column(t, "Transform3D:translation")[0][0] == pytest.approx([win.left, win.top, 0.0])
        assert column(t, "Transform3D:scale")[0][0] == pytest.approx([win.width / win.map_size, win.height / win.map_size, 1.0])
        assert column(t, "Transform3D:parent_frame")[0][0] == L.IMAGE_FRAME
        assert column(t, "Transform3D:child_frame")[0][0] == L.map_frame(m)
        frames = [f for f in column(tables[L.model_map(m, "angle")], "CoordinateFrame:frame") if f]
        assert frames == [[L.map_frame(m)]]


def test_edit_is_in_the_recording(tmp_path, sample_factory, prediction_factory):
    path = tmp_path / "e.rrd"
    s = sample_factory(0)
    rec = SessionRecorder(path, MODELS)
    rec.log_sample(4, s, {m: prediction_factory(m, s) for m in MODELS})
    rec.log_edit("s0: moved grasp 2 by (+3, -1) px", sample_index=4)
    rec.log_edit("saved labels", sample_index=None)
    rec.close()
    rec.close()  # idempotent
    _, tables = read_rrd(path)
    t = tables[L.EDITS]
    texts = column(t, "TextLog:text")
    # Rows of one entity come back in chunk order, not log order: compare (text, sample) pairs.
    rows = {(tuple(text), idx) for text, idx in zip(texts, t.column("sample").to_pylist(), strict=True)}
    assert rows == {(("s0: moved grasp 2 by (+3, -1) px",), 4), (("saved labels",), None)}
    with pytest.raises(RuntimeError):
        rec.log_edit("after close")


def test_blueprint_is_sent_with_the_recording(tmp_path, sample_factory, prediction_factory):
    from rerun.chunk import RrdReader

    path, *_ = _record(tmp_path, sample_factory, prediction_factory, n=1)
    bps = RrdReader(str(path)).blueprints()
    assert len(bps) == 1 and bps[0].application_id == "cmacf-viz"
    assert blueprint.view_names(MODELS)[:4] == ["GT", *MODELS]


def test_threads_log_concurrently(tmp_path, sample_factory, prediction_factory):
    """The viewer's worker logs samples while GUI callbacks log edits: nothing is lost and
    every row keeps its own sample time."""
    path = tmp_path / "t.rrd"
    rec = SessionRecorder(path, MODELS[:1])
    samples = [sample_factory(i, 32, 48) for i in range(6)]

    def worker():
        for i, s in enumerate(samples):
            rec.log_sample(i, s, {MODELS[0]: prediction_factory(MODELS[0], s, size=16)})

    def editor():
        for i in range(6):
            rec.log_edit(f"edit {i}", sample_index=100 + i)

    threads = [threading.Thread(target=worker), threading.Thread(target=editor)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    rec.close()
    _, tables = read_rrd(path)
    assert sorted(rows_by_sample(tables[L.model_grasps(MODELS[0])], "LineStrips2D:strips")) == list(range(6))
    edits = rows_by_sample(tables[L.EDITS], "TextLog:text")
    assert edits == {100 + i: [f"edit {i}"] for i in range(6)}


def test_missing_prediction_and_depth_only_sample_clear_stale_data(tmp_path, sample_factory, prediction_factory):
    path = tmp_path / "c.rrd"
    s0, s1 = sample_factory(0), sample_factory(1)
    s1.rgb = None
    with SessionRecorder(path, MODELS[:2]) as rec:
        rec.log_sample(0, s0, {m: prediction_factory(m, s0) for m in MODELS[:2]})
        rec.log_sample(1, s1, {MODELS[0]: prediction_factory(MODELS[0], s1)})
    _, tables = read_rrd(path)
    cleared = [c for c in tables[L.RGB].column_names if "Clear" in c]
    assert cleared, tables[L.RGB].column_names
    grasps = tables[L.model_grasps(MODELS[1])]
    assert rows_by_sample(grasps, "LineStrips2D:strips").keys() == {0}
    assert 1 in grasps.column("sample").to_pylist()  # the clear row


def test_helpers(tmp_path):
    p = default_path(tmp_path)
    assert p.parent == tmp_path and p.suffix == ".rrd" and len(p.stem.split("-")) == 3
    assert closed_strips(np.full((2, 5), np.nan)).shape == (0, 5, 2)
    with pytest.raises(ValueError):
        SessionRecorder(tmp_path / "x.rrd", ["bad name/with slash"])

    class Row:  # the evaluator's SampleRow shape
        best_iou = 0.5
        angle_error_deg = 12.0
        success = {0.25: True, 0.3: False}

    assert verdict_metrics(Row(), (0.25, 0.30)) == {"best_iou": 0.5, "angle_error_deg": 12.0,
                                                   "success/0.25": 1.0, "success/0.30": 0.0}
