"""Zoom-dependent sizes in a real ViewerApp on a real viser server (in-process clients):
edit handles keep their screen size, textures follow the zoom, the display cache is shared."""

from __future__ import annotations

import dataclasses
import shutil
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))
from labels_frames import write_scene_frames  # noqa: E402
from viser_testing import synthetic_client  # noqa: E402

from cmacf_viz.app import navigation, textures  # noqa: E402
from cmacf_viz.app.editing import HANDLE_RADIUS, make_editor_factory  # noqa: E402
from cmacf_viz.app.viewer import ViewerApp  # noqa: E402
from cmacf_viz.data.open import open_dataset  # noqa: E402


@pytest.fixture()
def app_tab(tmp_path: Path, server):
    root = tmp_path / "frames"
    write_scene_frames(root, n=3, height=300, width=400)
    ds = open_dataset(root)
    editing = make_editor_factory(ds, overlay=tmp_path / "overlay")
    app = ViewerApp(server, ds, [], editor_factory=editing)
    sc = synthetic_client(server)
    app._connect(sc.client)
    yield app, app.sessions[sc.client.client_id], sc
    app.stop()
    editing.close()
    shutil.rmtree(root, ignore_errors=True)


def test_handles_stay_fixed_screen_size_at_any_zoom(app_tab) -> None:
    app, session, tab = app_tab
    editor = session.editor
    editor.select(0)
    assert editor._handles is not None
    for distance in (0.05, 0.5, 2.0, 8.0):  # from zoomed far in to far out
        wpp = navigation.world_per_pixel(distance, 1.0, 720)
        session.zoom_changed(wpp, session.tex_side)
        scales = np.asarray(editor._handles.batched_scales)
        across_px = 2 * HANDLE_RADIUS * scales / wpp
        np.testing.assert_allclose(across_px, navigation.HANDLE_SCREEN_PX, rtol=0.03)
        assert (across_px >= 10).all()


def test_textures_follow_the_zoom_and_are_cached_per_sample(app_tab) -> None:
    app, session, tab = app_tab
    gt = session.images["gt"]
    side0 = session.tex_side
    assert max(gt.image.shape[:2]) <= side0  # sent at display size, not 400 px
    # Zoom in until a panel covers ~900 screen px: the image is resent at full size (400 px).
    session.zoom_changed(1.0 / 900, 1024)
    assert session.tex_side == 1024
    assert max(session.images["gt"].image.shape[:2]) == 400  # never upsampled past the image
    # Back out: the small texture again, from the cache (the same array object).
    session.zoom_changed(1.0 / 200, side0)
    small = session.images["gt"].image
    assert max(small.shape[:2]) <= side0
    hits = app.textures.hits
    session.zoom_changed(1.0 / 900, 1024)
    session.zoom_changed(1.0 / 200, side0)
    assert app.textures.hits > hits and session.images["gt"].image is small


def test_a_second_tab_reuses_the_first_tabs_textures(app_tab, server) -> None:
    app, session, _ = app_tab
    misses = app.textures.misses
    other = synthetic_client(server)
    app._connect(other.client)
    second = app.sessions[other.client.client_id]
    assert second.images["gt"].image is session.images["gt"].image
    assert app.textures.misses == misses


def test_display_cache_is_bounded() -> None:
    from cmacf_viz.data.sample import Sample

    cache = textures.DisplayCache(capacity=5)
    rgb = np.zeros((64, 64, 3), np.uint8)
    for i in range(20):
        cache.rgb(Sample(f"s{i}", rgb, None), 32)
    assert len(cache) == 5


def test_heatmaps_are_encoded_once_per_prediction_and_look(server) -> None:
    """A step back to a sample, or the same heatmap drawn again, reuses the PNG; what reaches
    the scene decodes to the colourised map."""
    import cv2

    from cmacf_viz.app import colormaps, layout, render
    from cmacf_viz.core.prediction import MapWindow, Prediction
    from cmacf_viz.data.sample import Sample

    rng = np.random.default_rng(0)
    sample = Sample(id="s", rgb=rng.integers(0, 255, (60, 80, 3), dtype=np.uint8), depth=None,
                    grasps=np.zeros((0, 5)))
    maps = {"quality": rng.random((32, 32), dtype=np.float32), "angle": rng.random((32, 32), dtype=np.float32),
            "width": 40 * rng.random((32, 32), dtype=np.float32)}
    pred = Prediction(model="m", sample_id="s", grasps=np.zeros((0, 5)), scores=np.zeros(0), maps=maps,
                      window=MapWindow(0.0, 10.0, 60.0, 60.0, 32))
    cache = textures.DisplayCache()
    rgba, png = textures.heatmap_texture(cache, sample, "m", pred, "angle", 0.6, {"cmap": "twilight"})
    np.testing.assert_array_equal(rgba, colormaps.heatmap_rgba(maps, "angle", opacity=0.6, cmap="twilight"))
    again = textures.heatmap_texture(cache, sample, "m", pred, "angle", 0.6, {"cmap": "twilight"})
    assert again[1] is png and cache.hits == 1
    other_look = textures.heatmap_texture(cache, sample, "m", pred, "width", 0.6, {"cmap": "viridis", "width_max": 50.0})
    assert other_look[1] != png
    rerun = dataclasses.replace(pred)  # a new prediction of the same sample: not the cached one
    assert textures.heatmap_texture(cache, sample, "m", rerun, "angle", 0.6, {"cmap": "twilight"})[1] is not png

    plane = layout.ImagePlane(centre=(0.0, 0.0, 0.0), width=1.0, image_width=80, image_height=60)
    handle = render.draw_heatmap(server.scene, "/heat", rgba, plane, pred, png=png)
    assert handle._format == "png" and handle._data is png
    decoded = cv2.imdecode(np.frombuffer(handle._data, np.uint8), cv2.IMREAD_UNCHANGED)
    np.testing.assert_array_equal(decoded[..., [2, 1, 0, 3]], rgba)
    plain = render.draw_heatmap(server.scene, "/heat2", rgba, plane, pred)  # viser's own encoding
    assert (plain.render_width, plain.render_height, tuple(plain.position)) == \
        (handle.render_width, handle.render_height, tuple(handle.position))
