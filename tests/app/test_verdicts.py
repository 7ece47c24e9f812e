"""Verdicts you can see: pass/fail per drawn prediction, matched GT, legend and colour bar.

Pure parts (app/verdicts.py, app/legend.py) are called directly; the viewer's part runs against
a real viser server with in-process tabs (tests/app/viser_testing.py), on the known pass / known
fail scene of tests/app/verdict_fixture.py.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from verdict_fixture import GT, PRED, QUALITY_MAX, FixedPredictor, VerdictDataset
from viser_testing import synthetic_client

from cmacf_viz.app import colormaps, legend
from cmacf_viz.app.layout import GT_COLOR
from cmacf_viz.app.verdicts import (
    FAIL_COLOR,
    MATCHED_GT_COLOR,
    PASS_COLOR,
    dashed,
    gt_markdown,
    label_anchor,
    panel_verdicts,
    prediction_markdown,
)
from cmacf_viz.app.viewer import ClientSession, ViewerApp
from cmacf_viz.core.matches import match_grasps


def test_panel_verdicts_mark_and_label_each_drawn_prediction() -> None:
    m = match_grasps(PRED, GT)
    pv = panel_verdicts(m, 3, 0.25)
    assert pv.marks == ("✓", "✗", "✗")
    good, bad = pv.split(PRED)
    np.testing.assert_array_equal(good, PRED[[0]])
    np.testing.assert_array_equal(bad, PRED[[1, 2]])
    assert pv.matched_rows == (0,)  # ranks 1 and 3 both matched the one GT; rank 2 nothing
    ((row, text),) = pv.match_labels
    assert row == 0 and text == "#1 IoU 0.37 · Δθ 0° | #3 IoU 0.67 · Δθ 45°"
    one = panel_verdicts(m, 1, 0.25)
    assert one.match_labels == ((0, "IoU 0.37 · Δθ 0°"),)  # a single prediction: the bare pair
    assert panel_verdicts(m, 3, 0.40).marks == ("✗", "✗", "✗")
    # Colours: pass and fail apart from each other and from GT / matched GT.
    cols = [PASS_COLOR, FAIL_COLOR, MATCHED_GT_COLOR, GT_COLOR]
    assert len(set(cols)) == 4
    assert PASS_COLOR[2] > PASS_COLOR[0] + 100 and FAIL_COLOR[0] > FAIL_COLOR[2] + 100  # blue vs orange


def test_dashes_lie_on_the_edges() -> None:
    segs = np.array([[[0, 0, 0], [1, 0, 0]], [[0, 0, 0], [0, 2, 0]]], float)
    d = dashed(segs, dashes=4, duty=0.5)
    assert d.shape == (8, 2, 3)
    np.testing.assert_allclose(d[0], [[0, 0, 0], [0.125, 0, 0]])
    np.testing.assert_allclose(d[3], [[0.75, 0, 0], [0.875, 0, 0]])
    assert np.allclose(d[4:, :, 0], 0) and d[4:, :, 1].max() <= 2
    assert dashed(np.zeros((0, 2, 3))).shape == (0, 2, 3)
    # The matched GT's label goes below its rectangle.
    assert label_anchor(GT[0])[1] > GT[0, 1] + GT[0, 4] / 2


def test_click_texts_use_the_reason_words() -> None:
    m = match_grasps(PRED, GT)
    fail = prediction_markdown(m.pred(1, 0.25), 1)
    assert "✗ fail" in fail and "IoU too low" in fail and "no GT rectangle overlaps it" in fail
    angle = prediction_markdown(m.pred(2, 0.25), 1)
    assert "angle off" in angle and "matched GT #1 of 1 · IoU 0.67 · Δθ 45°" in angle
    table = gt_markdown(0, {"a": m.gt(0, 0.40), "b": None}, 0.40)
    assert "| a | #3 | IoU 0.67 · Δθ 45° | ✗ angle off |" in table and "| b | … |" in table


def test_colour_bar_reaches_the_real_maximum() -> None:
    maps = FixedPredictor().predict(VerdictDataset().load(0), 3).maps
    s = legend.heat_scale("quality", "viridis", [maps])
    assert s.vmin == 0.0 and s.vmax == pytest.approx(QUALITY_MAX, abs=1e-3)
    assert "linear" in s.note and "1.30" in s.note
    bar = legend.colorbar_html(s)
    assert "quality · viridis" in bar and "1.30" in bar and "0.00" in bar
    end = colormaps.lut("viridis", 16)[-1]
    assert f"rgb({end[0]},{end[1]},{end[2]})" in bar
    # The heatmap uses that range: the peak gets the top colour, 1.0 does not.
    rgba = colormaps.heatmap_rgba(maps, "quality", quality_span=(s.vmin, s.vmax), opacity=1.0)
    peak = np.unravel_index(np.argmax(maps["quality"]), maps["quality"].shape)
    assert tuple(rgba[peak][:3]) == tuple(colormaps.lut("viridis")[-1])
    near_one = np.unravel_index(np.argmin(np.abs(maps["quality"] - 1.0)), maps["quality"].shape)
    assert tuple(rgba[near_one][:3]) != tuple(rgba[peak][:3])
    # Within [0, 1] the scale is [0, 1] and says so.
    plain = legend.heat_scale("quality", "magma", [{"quality": np.array([[0.2, 0.7]], np.float32)}])
    assert (plain.vmin, plain.vmax) == (0.0, 1.0) and "linear" not in plain.note
    ang = legend.heat_scale("angle", "viridis", [maps])
    assert ang.cyclic and ang.cmap == "twilight" and (ang.vmin, ang.vmax) == (-90, 90)
    assert "+90°" in legend.colorbar_html(ang) and "(cyclic)" in legend.colorbar_html(ang)
    assert legend.heat_scale("width", "gray", [maps]).vmax == pytest.approx(40.0)
    assert legend.heat_scale("none", "viridis", [maps]) is None
    assert "no heatmap" in legend.colorbar_html(None)


def test_legend_names_every_colour() -> None:
    html = legend.legend_html([("grconvnet3", (255, 150, 20)), ("a<b", (40, 140, 255))], 0.30)
    for sent in (PASS_COLOR, FAIL_COLOR, MATCHED_GT_COLOR, GT_COLOR, (255, 150, 20)):
        c = legend.shown(sent)  # swatches in the shade the canvas shows, not the sent value
        assert c != sent and f"rgb({c[0]},{c[1]},{c[2]})" in html
    assert legend.shown((1, 2, 3)) == (1, 2, 3)
    assert "✓ pass" in html and "✗ fail" in html and "IoU &gt; 0.30" in html
    assert "dashed" in html and "a&lt;b" in html  # labels are escaped


# -- in the viewer ---------------------------------------------------------------------------
@pytest.fixture
def tab(server):
    app = ViewerApp(server, VerdictDataset(n=2), [FixedPredictor()], top_k=3)
    t = synthetic_client(server)
    s = ClientSession(app, t.client)
    app.sessions[t.client.client_id] = s
    s.start()
    assert app.wait_idle(30)
    yield t, s
    app.stop()


def _segments(tab, name: str):
    m = tab.last("LineSegmentsMessage", name)
    return None if m is None else m.props


def test_viewer_draws_pass_solid_and_fails_dashed(tab) -> None:
    t, s = tab
    prefix = "/panels/model/fixed"
    good, bad = _segments(t, f"{prefix}/pass"), _segments(t, f"{prefix}/fail")
    assert good.points.shape == (4, 2, 3) and tuple(good.colors[0, 0]) == PASS_COLOR
    assert bad.points.shape == (2 * 4 * 4, 2, 3) and tuple(bad.colors[0, 0]) == FAIL_COLOR  # 2 rects, dashed
    matched = _segments(t, f"{prefix}/matched")
    assert matched.points.shape == (4, 2, 3) and tuple(matched.colors[0, 0]) == MATCHED_GT_COLOR
    assert f"{prefix}/rects" not in t.names("LineSegmentsMessage")
    texts = {m.name: m.props.text for m in t.messages if type(m).__name__ == "LabelMessage"}
    assert texts[f"{prefix}/scores/0"] == "✓ 1: 0.90" and texts[f"{prefix}/scores/1"] == "✗ 2: 0.60"
    assert texts[f"{prefix}/match/0"] == "#1 IoU 0.37 · Δθ 0° | #3 IoU 0.67 · Δθ 45°"
    assert "| fixed | ✓ | ✓ | ✓ | ✗ | 0.37 | 0° | pass |" in s.metrics_md.content
    assert "✓ pass" in s.verdict_ui.legend_html.content and "fixed" in s.verdict_ui.legend_html.content
    assert "1.30" in s.verdict_ui.colorbar_html.content

    # The threshold selector flips rank 1 at 0.40; the table names the reason at that threshold.
    t.clear()
    s.verdict_ui.threshold_dd.value = "0.40"
    assert s.view.threshold == 0.40
    assert t.last("RemoveSceneNodeMessage", f"{prefix}/pass") is not None
    assert _segments(t, f"{prefix}/fail").points.shape == (3 * 16, 2, 3)
    assert s._score_labels["fixed"][f"{prefix}/scores/0"].text == "✗ 1: 0.90"
    assert "**@0.40**" in s.metrics_md.content and "| IoU too low |" in s.metrics_md.content
    assert "IoU &gt; 0.40" in s.verdict_ui.legend_html.content


def test_clicks_show_the_match_on_the_other_side(tab) -> None:
    t, s = tab
    panel = s.panel("model/fixed")
    assert s.pick(panel, PRED[1, :2]) == ("fixed", 1)
    md = s.selection_md.content
    assert "✗ fail" in md and "reason: **IoU too low**" in md and "no GT rectangle overlaps it" in md
    assert s.scene.get_handle_by_name("/highlight/match") is None  # nothing to point at
    s.pick(panel, PRED[2, :2] + [0, -14])  # inside the turned rectangle only
    assert s.view.selected == ("fixed", 2)
    md = s.selection_md.content
    assert "reason: **angle off**" in md and "IoU 0.67 · Δθ 45°" in md
    hl = _segments(t, "/highlight/match")
    assert hl is not None and hl.points.shape == (2 * 4 * 6, 2, 3)  # its GT on the model and GT panels
    # A GT click lists each model's match among the drawn predictions.
    s.pick(s.panel("gt"), GT[0, :2])
    assert s.view.selected == ("gt", 0)
    assert "| fixed | #1 | IoU 0.37 · Δθ 0° | ✓ pass |" in s.selection_md.content
    assert _segments(t, "/highlight/match").points.shape == (4 * 6, 2, 3)
    s.pick(s.panel("gt"), np.array([2.0, 2.0]))  # off everything: selection and match cleared
    assert s.view.selected is None and t.last("RemoveSceneNodeMessage", "/highlight/match") is not None
    assert s.scene.get_handle_by_name("/highlight/match") is None


def test_colormap_selector_names_what_is_drawn(tab) -> None:
    _, s = tab
    s.cmap_dd.value = "magma"
    s.heat_dd.value = "angle"
    assert s.cmap_dd.options == colormaps.CYCLIC and s.cmap_dd.value == "twilight"
    assert "angle · twilight (cyclic)" in s.verdict_ui.colorbar_html.content
    s.heat_dd.value = "quality"
    assert s.cmap_dd.value == "magma" and s.view.cmap == "magma"  # the sequential choice is back
    assert "quality · magma" in s.verdict_ui.colorbar_html.content
    s.heat_dd.value = "none"
    assert "no heatmap" in s.verdict_ui.colorbar_html.content


def test_label_edit_recomputes_the_per_grasp_verdicts(tab) -> None:
    t, s = tab
    app = s.app
    assert ("v000", "fixed") in app.matches
    sample = app.store.get(0)
    moved = replace(sample, grasps=PRED[[1]].copy())
    app.labels_changed(0, moved)  # the GT now sits where rank 2 is
    assert s._score_labels["fixed"]["/panels/model/fixed/scores/1"].text == "✓ 2: 0.60"
    assert app.grasp_matches(moved, "fixed").pred(1, 0.25).passed


def test_triage_rows_show_the_reason_words() -> None:
    """The results/triage table keeps codes as values (filters, sort) and shows the words."""
    from cmacf_viz.app.triage_table import _fmt_reason
    from cmacf_viz.core.metric import REASON_TEXT

    assert [_fmt_reason(c) for c in REASON_TEXT] == list(REASON_TEXT.values())
    assert _fmt_reason("") == ""
