"""``serve --results``: results folders (real Parquet + summary) fill the triage and the samples
table at once, stored grasps are drawn without inference, stale results are flagged."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))
from labels_frames import write_scene_frames  # noqa: E402
from results_fixture import write_results  # noqa: E402
from viser_testing import synthetic_client  # noqa: E402

from cmacf_viz.app import stored  # noqa: E402
from cmacf_viz.app.editing import make_editor_factory  # noqa: E402
from cmacf_viz.app.layout import model_color  # noqa: E402
from cmacf_viz.app.viewer import ViewerApp  # noqa: E402
from cmacf_viz.data.open import open_dataset  # noqa: E402
from cmacf_viz.results import ResultsError, file_hash  # noqa: E402

IDS = ["frame000", "frame001", "frame002"]
IOU = np.array([[0.8, 0.7], [0.1, 0.4], [0.02, 0.01]])  # frame002 worst, frame001 disagreement


@pytest.fixture
def frames(tmp_path: Path) -> Path:
    root = tmp_path / "frames"
    write_scene_frames(root, n=3)
    return root


def test_results_align_and_flag_stale(tmp_path: Path, frames: Path) -> None:
    ds = open_dataset(frames)
    good = write_results(tmp_path / "good", IDS, ["ggcnn", "grconvnet3"], best_iou=IOU)
    res = stored.load_results([good], ds.ids)
    assert [m.label for m in res.models] == ["ggcnn", "grconvnet3"] and not res.notes
    g = res.models[0].columns
    assert g.has.all() and g.success.tolist() == [True, False, False]
    assert np.allclose(g.best_iou, IOU[:, 0]) and g.reason.tolist() == ["ok", "iou", "iou"]
    assert res.stale_count() == 0
    assert res.models[1].grasps(2).shape == (5, 6)
    # Rows in another order or for another dataset listing: matched by id, flagged "dataset".
    other = write_results(tmp_path / "other", IDS[::-1] + ["elsewhere"], ["ggcnn"],
                          best_iou=np.array([[0.3], [0.2], [0.1], [0.9]]))
    res = stored.load_results([other], ds.ids)
    c = res.models[0].columns
    assert np.allclose(c.best_iou, [0.1, 0.2, 0.3]) and set(c.stale.tolist()) == {"dataset"}
    assert any("another dataset" in n for n in res.notes) and any("1 rows" in n for n in res.notes)
    # The loaded checkpoint differs from the one the results were computed with.
    ckpt = tmp_path / "w.safetensors"
    ckpt.write_bytes(b"weights")
    res = stored.load_results([good], ds.ids, loaded={"ggcnn": (str(ckpt), False)})
    assert set(res.models[0].columns.stale.tolist()) == {"checkpoint"} and res.models[1].columns.stale.tolist() \
        == ["", "", ""]
    same = write_results(tmp_path / "same", IDS, ["ggcnn"], checkpoint_hash={"ggcnn": file_hash(ckpt)})
    assert stored.load_results([same], ds.ids, loaded={"ggcnn": (str(ckpt), False)}).stale_count() == 0
    # Labels edited after (or on other labels than) the results: those samples only.
    res = stored.load_results([good], ds.ids)
    assert stored.flag_edited(res, ds.ids, {"frame001": 0.0}, None) == 2
    assert res.models[0].columns.stale.tolist() == ["", "labels", ""]
    with pytest.raises(ResultsError, match="no results table"):
        stored.load_results([tmp_path / "nowhere"], ds.ids)


class Counting:
    """Counts calls to a real predictor (the live network behind stored results)."""

    def __init__(self, inner) -> None:
        self.inner, self.calls = inner, 0
        self.name, self.checkpoint = inner.name, inner.checkpoint

    def predict(self, sample, top_k: int = 5):
        self.calls += 1
        return self.inner.predict(sample, top_k)


def test_viewer_triages_from_results_without_inference(tmp_path: Path, frames: Path, server,
                                                        small_predictors) -> None:
    ds = open_dataset(frames)
    rdir = write_results(tmp_path / "res", IDS, ["ggcnn", "grconvnet3"], best_iou=IOU)
    entries, loaded = stored.results_for_serve([rdir], ds, [], model_color)
    editing = make_editor_factory(ds, overlay=tmp_path / "overlay", announce=False)
    app = ViewerApp(server, ds, entries, editor_factory=editing, results=loaded)
    try:
        sc = synthetic_client(server)
        app._connect(sc.client)
        s = app.sessions[sc.client.client_id]
        ed = s.editor
        assert s.view.heatmap == "none"  # stored grasps first: no maps asked for
        assert app.wait_idle(30)
        # The triage is filled from the results before anything else happened.
        assert ed.queue == ["frame002", "frame001"]  # "worst first": failures, worst first
        rows = [b for b in ed.triage_table.w_rows if b.visible]
        assert len(rows) == 2 and rows[0].label.startswith("2 · frame002 · ✗✗ 0.02 0.01")
        hint = ed.triage_table._hints[0]
        assert "ggcnn ✗ IoU 0.02" in hint and "label suspect: gt-unreached" in hint
        assert "2 samples in triage" in ed.triage_table.w_head.content
        ed.triage_table.w_dis.value = True  # filter: models disagree
        assert ed.queue == ["frame001"]
        ed.triage_table.click(0)  # one click on a row opens that sample
        assert s.sample.id == "frame001"
        assert "| grconvnet3 | ✓ | 0.40 |" in ed.triage_table.w_detail.content  # the open row in full
        assert app.wait_idle(30)
        # Its stored top-k are drawn, marked as from the results file; no network ran.
        pred = app.prediction("frame001", "ggcnn")
        g = loaded.models[0].grasps(1)
        assert stored.is_stored(pred) and np.allclose(pred.grasps, g[:, :5], atol=1e-4)
        mark = sc.last("LabelMessage", "/panels/model/ggcnn/source")
        assert mark is not None and "from results" in mark.props.text
        assert all(e.predictor.live is None and e.predictor.calls >= 1 for e in entries)
        # The samples table lists every sample with the results' columns, sortable by any.
        st = s.samples_table
        st.w_sort.value = "IoU grconvnet3"
        st.w_desc.value = True
        assert [sid for _, sid in st._shown] == ["frame000", "frame001", "frame002"]
        st.w_sort.value = "reason ggcnn"
        st.w_desc.value = False
        assert [sid for _, sid in st._shown] == ["frame001", "frame002", "frame000"]  # iou < ok
        # prev/next can walk the samples table as sorted and filtered.
        s.sort_dd.value = "samples table"
        st.w_reason.value = "iou"  # ggcnn misses frame001 and frame002; sorted by reason ggcnn
        s.show(1)
        s.go(+1)
        assert s.sample.id == "frame002" and s.order == [1, 2]
        st.w_reason.value = "(any)"
        assert s.order == [1, 2, 0]
        # A saved view (filter + sort) comes back.
        tt = ed.triage_table
        tt.w_sort.value = "IoU ggcnn"
        tt.w_desc.value = True
        tt.w_name.value = "by iou"
        assert tt.save_view() == "by iou"
        v = editing.views.get("by iou")
        assert (v.column, v.descending, v.disagreement_only) == ("iou:ggcnn", True, True)
        tt.w_view.value = "worst first"
        assert ed.queue == ["frame002", "frame001"]
        tt.w_view.value = "by iou"
        assert ed.queue == ["frame001"] and tt.w_dis.value is False  # the view carries the filter
        # Heatmaps asked for: the real network loads (once) and predicts live, with maps.
        live = Counting(small_predictors[0])
        started = stored.request_live(app, ["ggcnn"], load=lambda _s: live)
        assert started == ["ggcnn"]
        deadline = __import__("time").monotonic() + 60
        while live.calls == 0 and __import__("time").monotonic() < deadline:
            __import__("time").sleep(0.05)
        assert app.wait_idle(60)
        p = app.prediction(s.sample.id, "ggcnn")
        assert live.calls >= 1 and p is not None and not stored.is_stored(p) and p.maps
    finally:
        app.stop()
        editing.close()


def test_serve_results_bad_folder_is_one_clear_error(tmp_path: Path, frames: Path) -> None:
    from typer.testing import CliRunner

    from cmacf_viz.cli import app

    result = CliRunner().invoke(app, ["serve", "--data", str(frames), "--no-record", "--port", "0",
                                      "--results", str(tmp_path / "nowhere")])
    assert result.exit_code == 2
    assert "nowhere/per_sample.parquet: no results table" in result.output
