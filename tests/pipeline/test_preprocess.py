"""Windows, normalisation and the image <-> map mapping; augmentation keeps inputs and targets
in step."""

from __future__ import annotations

import numpy as np
import pytest

from cmacf_viz.core.grasp import grasps_to_corners
from cmacf_viz.data.sample import Sample
from cmacf_viz.pipeline.augment import AugmentConfig, make_example
from cmacf_viz.pipeline.preprocess import (
    PreprocessConfig,
    grasps_to_image,
    grasps_to_map,
    network_input,
    window_for,
)

G = np.array([[320.0, 200.0, 0.4, 50.0, 20.0], [100.0, 400.0, -1.2, 30.0, 15.0]])


def frame(h: int = 480, w: int = 640, seed: int = 0) -> Sample:
    rng = np.random.default_rng(seed)
    depth = (1.0 + 0.1 * rng.random((h, w))).astype(np.float32)
    rgb = rng.integers(0, 256, (h, w, 3), dtype=np.uint8)
    return Sample("f", rgb, depth, G.copy())


def test_windows_per_policy() -> None:
    shape = (480, 640)
    w = window_for(shape, PreprocessConfig(policy="resize"))
    assert (w.top, w.left, w.height, w.width, w.map_size) == (0, 0, 480, 640, 224)
    w = window_for(shape, PreprocessConfig(policy="center-crop"))
    assert (w.top, w.left, w.height, w.width) == (0, 80, 480, 480)
    w = window_for(shape, PreprocessConfig(policy="center-crop", crop=300))
    assert (w.top, w.left, w.height, w.width) == (90, 170, 300, 300)
    # a field-of-view share: Cornell's 300 of 480 rows on a Cornell frame and on a 1024-px frame
    frac = PreprocessConfig(policy="center-crop", crop_fraction=300 / 480)
    assert window_for(shape, frac) == window_for(shape, PreprocessConfig(policy="center-crop", crop=300))
    w = window_for((1024, 1024), frac)
    assert (w.top, w.left, w.height, w.width) == (192, 192, 640, 640)
    with pytest.raises(ValueError, match="fraction"):
        PreprocessConfig(policy="center-crop", crop_fraction=1.5)
    # label-crop: around the mean of the GT corners, kept inside the image
    w = window_for(shape, PreprocessConfig(policy="label-crop"), G)
    cx, cy = grasps_to_corners(G).reshape(-1, 2).mean(axis=0)
    assert (w.height, w.width) == (224, 224)
    assert w.left == round(cx - 112) and w.top == min(round(cy - 112), 480 - 224)
    w = window_for(shape, PreprocessConfig(policy="label-crop"), [[630.0, 470.0, 0.0, 20.0, 10.0]])
    assert (w.top, w.left) == (480 - 224, 640 - 224)
    with pytest.raises(ValueError):
        PreprocessConfig(policy="squash")


@pytest.mark.parametrize("policy", ["resize", "center-crop", "label-crop"])
def test_map_image_roundtrip(policy: str) -> None:
    cfg = PreprocessConfig(policy=policy, size=96)
    w = window_for((480, 640), cfg, G)
    back = grasps_to_image(grasps_to_map(G, w), w)
    np.testing.assert_allclose(back[:, [0, 1, 3]], G[:, [0, 1, 3]], atol=1e-9)
    # an anisotropic resize (640x480 -> square) bends rectangles: the jaw size is refitted
    np.testing.assert_allclose(back[:, 4], G[:, 4], rtol=1e-9 if policy != "resize" else 0.1)
    np.testing.assert_allclose(np.cos(2 * back[:, 2]), np.cos(2 * G[:, 2]), atol=1e-9)
    if policy != "resize":  # square windows: sizes scale uniformly
        m = grasps_to_map(G, w)
        np.testing.assert_allclose(m[:, 3], G[:, 3] * 96 / w.width)


def test_normalisation_and_channels() -> None:
    s = frame()
    s.depth[:100] = np.nan
    x, w = network_input(s, PreprocessConfig(size=64))
    assert x.shape == (4, 64, 64) and x.dtype == np.float32 and np.isfinite(x).all()
    assert abs(float(x[1:].mean())) < 1e-5  # RGB mean removed
    assert x[0].min() >= -1 and x[0].max() <= 1
    assert np.allclose(x[0, :8], 0.0, atol=1e-6)  # missing depth -> the window's mean -> 0
    # depth first: a nearer object shows as negative depth in channel 0
    s2 = frame()
    s2.depth[:] = 1.0
    s2.depth[200:280, 280:360] = 0.8
    x2, _ = network_input(s2, PreprocessConfig(size=64))
    assert x2[0, 32, 32] < -0.1 < x2[0, 2, 2]
    xd, _ = network_input(s2, PreprocessConfig(size=64, modality="depth"))
    np.testing.assert_array_equal(xd[0], x2[0])
    xi, _ = network_input(s, PreprocessConfig(size=64, depth_fill="inpaint"))
    assert np.isfinite(xi).all()
    with pytest.raises(ValueError, match="needs RGB"):
        network_input(Sample("d", None, s.depth), PreprocessConfig(size=64))


def test_center_crop_pads_outside_the_image() -> None:
    s = frame(100, 60)
    x, w = network_input(s, PreprocessConfig(policy="center-crop", crop=100, size=50))
    assert (w.top, w.left, w.width) == (0, -20, 100)
    assert np.isfinite(x).all()


def test_rotation_moves_inputs_and_targets_together() -> None:
    s = frame(96, 96)
    s.grasps = np.array([[40.0, 52.0, 0.3, 30.0, 12.0]])
    cfg = PreprocessConfig(size=96)
    plain = AugmentConfig(enabled=False)
    rot_only = AugmentConfig(enabled=True, rotate=True, zoom_min=1.0)
    x0, y0 = make_example(s, cfg, plain, np.random.default_rng(0))
    seen = set()
    for seed in range(12):
        rng = np.random.default_rng(seed)
        k = int(np.random.default_rng(seed).integers(0, 4))
        seen.add(k)
        x, y = make_example(s, cfg, rot_only, rng)
        np.testing.assert_array_equal(x, np.rot90(x0, k, axes=(1, 2)))
        pos_ref = np.rot90(y0[0], k)
        assert (y[0] == pos_ref).mean() > 0.995  # identical but for edge pixels of the raster
        inside = (y[0] > 0) & (pos_ref > 0)
        sign = -1 if k % 2 else 1  # a quarter turn flips cos 2a and sin 2a
        np.testing.assert_allclose(y[1][inside], sign * np.rot90(y0[1], k)[inside], atol=1e-5)
    assert seen == {0, 1, 2, 3}


def test_zoom_and_crop_stay_inside_the_base_window() -> None:
    s = frame(200, 200)
    cfg = PreprocessConfig(size=64)
    from cmacf_viz.pipeline.augment import augmented_window

    base = window_for(s.shape, cfg)
    for seed in range(20):
        w = augmented_window(base, np.random.default_rng(seed), AugmentConfig())
        assert 100 <= w.width <= 200 and w.width == w.height
        assert 0 <= w.left <= 200 - w.width and 0 <= w.top <= 200 - w.height
