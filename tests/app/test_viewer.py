"""The viewer's callbacks against a real viser server and real (untrained) torch models.

Tabs are in-process synthetic clients (tests/app/viser_testing.py) whose outgoing messages are
recorded, so each test checks what a browser would receive.
"""

from __future__ import annotations

import types

import numpy as np
import pytest
from scene_dataset import SceneDataset
from viser_testing import synthetic_client

from cmacf_viz.app.viewer import ClientSession, ViewerApp, intrinsics_of, model_entries
from cmacf_viz.core.camera import Intrinsics


def open_tab(app: ViewerApp, server):
    tab = synthetic_client(server)
    session = ClientSession(app, tab.client)
    app.sessions[tab.client.client_id] = session
    session.start()
    return tab, session


def settle(app: ViewerApp) -> None:
    assert app.wait_idle(120), "worker did not finish"


@pytest.fixture
def app(server, small_predictors):
    a = ViewerApp(server, SceneDataset(n=4, broken=(2,)), small_predictors, top_k=3)
    yield a
    a.stop()


def image_data(tab, name: str) -> bytes | None:
    """The latest bytes sent for an image node (created or updated)."""
    for m in reversed(tab.messages):
        if getattr(m, "name", None) != name:
            continue
        if type(m).__name__ == "ImageMessage":
            return m.props._data
        if type(m).__name__ == "SceneNodeUpdateMessage" and "_data" in m.updates:
            return m.updates["_data"]
    return None


def test_a_tab_gets_every_panel_and_each_models_overlays(app, server) -> None:
    tab, s = open_tab(app, server)
    settle(app)
    images = set(tab.names("ImageMessage"))
    for key in ("gt", "depth", "model/ggcnn", "model/grconvnet3"):
        assert f"/panels/{key}/image" in images
    assert {"/panels/model/ggcnn/heat", "/panels/model/grconvnet3/heat"} <= images
    assert "/cloud/points" in tab.names("PointCloudMessage")
    lines = set(tab.names("LineSegmentsMessage"))
    assert {"/panels/gt/rects", "/panels/gt/negatives", "/cloud/grippers/gt"} <= lines
    gt = tab.last("LineSegmentsMessage", "/panels/gt/rects")
    assert gt.props.points.shape == (8, 2, 3)  # 2 GT rectangles x 4 edges
    assert tuple(gt.props.colors[0, 0]) == (40, 220, 60)
    # Titles carry the instance labels and say the weights are untrained; the status says both
    # overlays are drawn.
    titles = {m.props.text for m in tab.messages if type(m).__name__ == "LabelMessage"}
    assert {"ggcnn · untrained", "grconvnet3 · untrained", "GT / RGB", "depth", "3D point cloud"} <= titles
    assert "`scene000` · overlays 2/2 ready" in s.status.content
    assert "| ggcnn |" in s.metrics_md.content and "| grconvnet3 |" in s.metrics_md.content
    assert "forward" in s.latency_md.content
    hotkeys = {m.props.hotkey for m in tab.messages if type(m).__name__ == "RegisterCommandMessage"}
    assert {"N", "P", "H"} <= hotkeys


def test_next_prev_change_the_sample_and_skip_broken_ones(app, server) -> None:
    tab, s = open_tab(app, server)
    settle(app)
    first = image_data(tab, "/panels/gt/image")
    s.go(+1)
    settle(app)
    assert s.view.index == 1 and "`scene001`" in s.status.content
    assert image_data(tab, "/panels/gt/image") != first
    s.go(+1)  # scene002 is broken: shown as an error, the browser moves on to scene003
    assert s.view.index == 3
    assert "scene002" in s.error_md.content and "truncated PNG" in s.error_md.content
    assert any(type(m).__name__ == "NotificationShowMessage" for m in tab.messages)
    s.go(-1)  # and back past it
    assert s.view.index == 1
    s.slider.value = 0
    assert s.view.index == 0
    s.jump("scene003")
    assert s.view.index == 3
    s.jump("nope")
    assert "no sample matches" in s.error_md.content
    settle(app)
    assert "⚠" in s.samples_md.content  # the broken sample is marked in the list


def test_heatmap_controls_redraw_the_overlay(app, server) -> None:
    tab, s = open_tab(app, server)
    settle(app)
    name = "/panels/model/ggcnn/heat"
    quality = tab.last("ImageMessage", name).props._data
    s.heat_dd.value = "width"
    width = tab.last("ImageMessage", name).props._data
    assert width != quality
    s.heat_dd.value = "quality"
    s.opacity.value = 0.2  # quality overlays carry the opacity as their alpha
    assert tab.last("ImageMessage", name).props._data != quality
    s.heat_dd.value = "width"
    s.cycle_heatmap()  # width -> none removes the overlay
    assert s.view.heatmap == "none"
    assert tab.last("RemoveSceneNodeMessage", name) is not None


def test_click_on_a_rectangle_highlights_its_gripper(app, server) -> None:
    tab, s = open_tab(app, server)
    settle(app)
    gt = s.panel("gt")
    g = s.sample.grasps[1]
    target = gt.plane.pixel_to_world(g[:2] + [0.0, 10.0])  # inside the vertical GT rectangle only
    origin = target + np.array([0.1, 0.05, -2.0])
    event = types.SimpleNamespace(ray_origin=origin, ray_direction=(target - origin) / np.linalg.norm(target - origin))
    s.on_image_click(gt, event)
    assert s.view.selected == ("gt", 1)
    assert tab.last("LineSegmentsMessage", "/highlight/rect") is not None
    grip = tab.last("LineSegmentsMessage", "/highlight/gripper")
    assert grip is not None and grip.props.points.shape == (7, 2, 3)
    assert "gt #2" in s.selection_md.content and "3D centre" in s.selection_md.content
    # A click far from everything clears the selection.
    s.pick(gt, np.array([2.0, 2.0]))
    assert s.view.selected is None
    assert tab.last("RemoveSceneNodeMessage", "/highlight/gripper") is not None


def test_cloud_can_be_coloured_by_a_models_map(app, server) -> None:
    tab, s = open_tab(app, server)
    settle(app)
    rgb = tab.last("PointCloudMessage", "/cloud/points").props.colors.copy()
    s.cloud_dd.value = "ggcnn:angle"
    angle = tab.last("PointCloudMessage", "/cloud/points").props.colors
    assert angle.shape == rgb.shape and not np.array_equal(angle, rgb)
    s.cloud_cb.value = False
    assert tab.last("SetSceneNodeVisibilityMessage", "/cloud/points").visible is False


def test_two_tabs_share_results_but_not_view_choices(app, server) -> None:
    tab_a, a = open_tab(app, server)
    tab_b, b = open_tab(app, server)
    settle(app)
    a.go(+1)
    settle(app)
    n_cached = len(app.cache)
    assert (a.view.index, b.view.index) == (1, 0)
    b.heat_dd.value = "angle"
    assert a.view.heatmap == "quality" and b.view.heatmap == "angle"
    b.go(+1)  # tab B reaches sample 1: served from the cache tab A filled
    settle(app)
    assert len(app.cache) == n_cached  # nothing was predicted again
    assert "`scene001` · overlays 2/2 ready" in b.status.content
    b.model_cbs["grconvnet3"].value = False  # one tab hides a model ...
    assert [p.model for p in b.panels if p.kind == "model"] == ["ggcnn"]
    assert [p.model for p in a.panels if p.kind == "model"] == ["ggcnn", "grconvnet3"]  # ... not the other
    app._disconnect(tab_b.client)
    assert tab_b.client.client_id not in app.sessions


def test_labels_changed_redraws_every_tab_on_that_sample(app, server) -> None:
    tab, s = open_tab(app, server)
    settle(app)
    sample = s.sample
    edited = type(sample)(sample.id, sample.rgb, sample.depth, sample.grasps[:1], sample.negatives)
    app.labels_changed(0, edited)
    assert tab.last("LineSegmentsMessage", "/panels/gt/rects").props.points.shape == (4, 2, 3)
    assert s.sample is edited


def test_recorder_gets_each_sample_once_with_all_models(server, small_predictors) -> None:
    calls = []

    class Recorder:
        def log_sample(self, index, sample, predictions, verdicts):
            calls.append((index, sample.id, sorted(predictions), sorted(verdicts)))

        def close(self):
            calls.append("closed")

    app = ViewerApp(server, SceneDataset(n=2), small_predictors, recorder=Recorder())
    tab, s = open_tab(app, server)
    settle(app)
    s.go(+1)
    s.go(-1)
    settle(app)
    app.stop()
    logged = [c for c in calls if c != "closed"]
    assert sorted(c[1] for c in logged) == ["scene000", "scene001"]
    assert all(c[2] == ["ggcnn", "grconvnet3"] == c[3] for c in logged)
    assert calls[-1] == "closed"


def test_watch_folder_shows_new_frames_live(server, small_predictors, tmp_path) -> None:
    from cmacf_viz.data.frames import write_frame
    from cmacf_viz.data.open import open_dataset

    src = SceneDataset(n=3)
    first = src.load(0)
    write_frame(tmp_path, "f000", rgb=first.rgb, depth=np.nan_to_num(first.depth), depth_format="tiff")

    def reopen():
        return open_dataset(tmp_path, format="frames")

    app = ViewerApp(server, reopen(), small_predictors[:1], watch_dir=tmp_path, reopen=reopen,
                    watch_interval=3600)  # polled by hand below
    try:
        tab, s = open_tab(app, server)
        settle(app)
        assert s.sample.id == "f000"
        assert app.watch.poll() is False and app.watch.poll() is False  # nothing new
        for i in (1, 2):
            f = src.load(i)
            write_frame(tmp_path, f"f{i:03d}", rgb=f.rgb, depth=np.nan_to_num(f.depth), depth_format="tiff")
        # f001 is complete (a later frame exists); the newest, f002, may still be mid-write,
        # so it waits until its files are unchanged for one polling interval.
        assert app.watch.poll() is True and len(app.store) == 2
        assert app.watch.poll() is True and len(app.store) == 3
        assert app.watch.poll() is False  # nothing new
        # The tab moves to the newest frame once its model has run on it (frames in between,
        # which fell behind, are skipped).
        settle(app)
        assert s.sample.id == "f002" and s.slider.max == 2
        assert "`f002` · overlays 1/1 ready" in s.status.content
        s.follow_cb.value = False  # stop following: new frames no longer move this tab
        s.go(-1)
        f = src.load(0)
        write_frame(tmp_path, "f003", rgb=f.rgb, depth=np.nan_to_num(f.depth), depth_format="tiff")
        app.watch.poll()
        assert app.watch.poll() is True
        assert s.sample.id == "f001" and s.slider.max == 3
    finally:
        app.stop()


def test_empty_watch_folder_waits_for_frames(server, small_predictors, tmp_path) -> None:
    from cmacf_viz.data.frames import write_frame
    from cmacf_viz.data.open import open_dataset

    def reopen():
        return open_dataset(tmp_path, format="frames")

    app = ViewerApp(server, reopen(), small_predictors[:1], watch_dir=tmp_path, reopen=reopen, watch_interval=3600)
    try:
        tab, s = open_tab(app, server)
        assert "waiting for frames" in s.status.content and s.sample is None
        f = SceneDataset(n=1).load(0)
        write_frame(tmp_path, "a0", rgb=f.rgb, depth=np.nan_to_num(f.depth), depth_format="tiff")
        app.watch.poll()
        assert app.watch.poll() is True
        settle(app)
        assert s.sample is not None and s.sample.id == "a0"
        assert "`a0` · overlays 1/1 ready" in s.status.content
    finally:
        app.stop()


def test_model_labels_must_be_unique_and_intrinsics_default(small_predictors) -> None:
    import copy

    with pytest.raises(ValueError, match="unique"):
        model_entries([small_predictors[0], small_predictors[0]])
    entries = model_entries(small_predictors)
    assert [e.name for e in entries] == ["ggcnn", "grconvnet3"] and all(e.untrained for e in entries)
    twin = copy.copy(small_predictors[0])  # a second instance of one network, under its own label
    twin.label = "ggcnn·b"
    entries = model_entries([small_predictors[0], twin])
    assert [(e.name, e.network) for e in entries] == [("ggcnn", "ggcnn"), ("ggcnn·b", "ggcnn")]
    assert entries[1].title == "ggcnn·b · untrained"
    s = SceneDataset().load(0)
    assert intrinsics_of(s) == Intrinsics.default_for(128, 96)
    s.intrinsics = Intrinsics(200, 200, 127.5, 95.5, 256, 192)  # given for twice the size
    assert intrinsics_of(s).fx == pytest.approx(100)


def test_real_jacquard_views(jacquard_samples, server, small_predictors) -> None:
    from cmacf_viz.data.open import open_dataset

    ds = open_dataset(jacquard_samples)
    app = ViewerApp(server, ds, small_predictors[:1])
    try:
        tab, s = open_tab(app, server)
        settle(app)
        assert s.sample.shape == (1024, 1024)
        gt = tab.last("LineSegmentsMessage", "/panels/gt/rects")
        # 127 lines, 39 jaw groups: by default (dense) one jaw axis + two plates per group, and
        # each group's jaw count in seven-segment strokes.
        from cmacf_viz.app.gtdisplay import gt_layers

        layers = gt_layers(s.sample.grasps)
        assert len(layers.segments) == 3 * 39 and len(layers.counts) == 36
        assert gt.props.points.shape[0] == len(layers.segments) + len(layers.count_segments)
        pts = tab.last("PointCloudMessage", "/cloud/points").props.points
        assert 10_000 < len(pts) <= 20_000
        assert "overlays 1/1 ready" in s.status.content
    finally:
        app.stop()


def test_watch_holds_back_a_frame_while_it_is_written(server, small_predictors, tmp_path) -> None:
    from cmacf_viz.data.frames import write_frame
    from cmacf_viz.data.imageio import write_depth, write_rgb
    from cmacf_viz.data.open import open_dataset

    f = SceneDataset(n=1).load(0)
    write_frame(tmp_path, "f000", rgb=f.rgb, depth=np.nan_to_num(f.depth), depth_format="tiff")

    def reopen():
        return open_dataset(tmp_path, format="frames")

    app = ViewerApp(server, reopen(), small_predictors[:1], watch_dir=tmp_path, reopen=reopen, watch_interval=3600)
    try:
        assert app.watch.poll() is False
        write_depth(tmp_path / "f001_depth.tiff", np.nan_to_num(f.depth))  # depth first, RGB not yet
        assert app.watch.poll() is False and len(app.store) == 1  # just appeared: may be mid-write
        write_rgb(tmp_path / "f001_rgb.png", f.rgb)
        assert app.watch.poll() is False and len(app.store) == 1  # changed again
        assert app.watch.poll() is True and len(app.store) == 2  # unchanged for one interval
        assert app.store.get(1).rgb is not None and app.store.get(1).depth is not None
    finally:
        app.stop()


def test_stepping_keeps_the_point_program_anchor(app, server) -> None:
    tab, s = open_tab(app, server)
    settle(app)
    anchor = tab.last("PointCloudMessage", "/panels/gt/program-anchor")
    # Two points, so the colours are per vertex: the same shader program as the real cloud's.
    assert anchor is not None and anchor.props.points.shape == (2, 3) and anchor.props.colors.shape == (2, 3)
    tab.clear()
    s.go(+1)
    settle(app)
    # A new sample re-sends the cloud but not the anchor, which keeps the program compiled.
    assert "/cloud/points" in tab.names("PointCloudMessage")
    assert "/panels/gt/program-anchor" not in tab.names("PointCloudMessage")
    # The depth panel carries no rectangle node: its GT is drawn into the image.
    assert "/panels/depth/rects" not in tab.names("LineSegmentsMessage")


def test_score_labels_are_updated_in_place_and_hidden_when_not_needed(server) -> None:
    from cmacf_viz.app import render
    from cmacf_viz.app.layout import ImagePlane
    from cmacf_viz.core.prediction import Prediction

    tab = synthetic_client(server)
    plane = ImagePlane((0.0, 0.0, 0.0), 1.0, 100, 100)
    three = Prediction("m", "a", [[30, 30, 0, 20, 10], [60, 60, 0.5, 20, 10], [50, 20, 1.0, 20, 10]], [0.9, 0.8, 0.7])
    handles = render.draw_score_labels(tab.client.scene, "/p/scores", three, plane, 3)
    assert sorted(tab.names("LabelMessage")) == ["/p/scores/0", "/p/scores/1", "/p/scores/2"]
    tab.clear()
    one = Prediction("m", "b", [[10, 10, 0, 20, 10]], [0.5])
    again = render.draw_score_labels(tab.client.scene, "/p/scores", one, plane, 3, handles=handles)
    assert again is handles and tab.names("LabelMessage") == []  # nothing re-created
    assert handles["/p/scores/0"].text == "1: 0.50" and handles["/p/scores/0"].visible
    assert not handles["/p/scores/1"].visible and not handles["/p/scores/2"].visible
    sent = {m.name for m in tab.messages if type(m).__name__ == "SceneNodeUpdateMessage"}
    assert "/p/scores/0" in sent


def test_gt_is_drawn_into_the_depth_image_at_display_scale() -> None:
    from cmacf_viz.app import render

    img = np.zeros((48, 64, 3), np.uint8)
    g = np.array([[64.0, 48.0, 0.0, 40.0, 20.0], [np.nan] * 5])  # in a 128 x 96 original; a NaN row
    out = render.burn_rects(img, g, (0, 255, 0), full_width=128)
    assert not img.any(), "the input is not modified"
    green = out[..., 1] > 100
    # Axis-aligned 40 x 20 at (64, 48) in the original = 20 x 10 at (32, 24) here: edges at
    # x = 32 +- 10 and y = 24 +- 5 (pixel centres), nothing in the middle or far outside.
    assert green[24, 22] and green[24, 41] and green[19, 32] and green[28, 32]
    assert not green[24, 32] and not green[5, 5] and green.sum() < 2 * (20 + 10) * 3
