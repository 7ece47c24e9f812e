"""Map class images and their colour tables; layout names."""

from __future__ import annotations

import numpy as np
import pytest

from cmacf_viz.record import images as im
from cmacf_viz.record import layout as L


def _maps(s=16):
    yy, xx = np.mgrid[0:s, 0:s]
    return {"quality": (xx / (s - 1)).astype(np.float32),
            "angle": (-np.pi / 2 + yy / s * np.pi).astype(np.float32),
            "width": (yy * 10.0).astype(np.float32)}


def test_classes_cover_the_tables():
    maps = _maps()
    classes = im.map_classes(maps)
    assert set(classes) == set(L.MAP_KINDS)
    for kind in L.MAP_KINDS:
        ids = {i for i, _, _ in im.map_annotations(kind)}
        c = classes[kind]
        assert c.dtype == np.uint8 and c.shape == (16, 16)
        assert set(np.unique(c)) <= ids
    q = classes["quality"]
    assert q[0, 0] == 0 and q[0, -1] == 255
    assert set(im.map_classes({"quality": maps["quality"]})) == {"quality"}


def test_alpha_is_quality_and_angle_is_cyclic():
    table = {i: (lab, c) for i, lab, c in im.map_annotations("angle")}
    a = im.ALPHA_BINS
    first, last = table[0 * a + a - 1][1], table[(im.VALUE_BINS - 1) * a + a - 1][1]
    assert np.abs(np.subtract(first[:3], last[:3])).max() <= 12  # -90 deg and +90 deg meet
    mid = table[(im.VALUE_BINS // 2) * a + a - 1][1]
    assert np.abs(np.subtract(first[:3], mid[:3])).max() > 60  # ... and 0 deg differs
    assert table[5 * a][1][3] == 0 and table[5 * a + a - 1][1][3] == 255  # alpha follows quality
    assert "quality 1.00" in table[a - 1][0] and "deg" in table[a - 1][0]
    maps = _maps()
    maps["angle"][:] = np.pi / 2 - 1e-4  # just below +90 deg wraps next to -90 deg
    assert (im.map_classes(maps)["angle"] // a).max() == im.VALUE_BINS - 1
    maps["angle"][:] = np.pi / 2  # +90 deg is -90 deg
    assert (im.map_classes(maps)["angle"] // a).max() == 0
    assert {c[3] for _, _, c in im.map_annotations("quality")} == set(range(256))


def test_nan_and_out_of_range_are_clipped():
    maps = _maps()
    maps["quality"][0, 0] = np.nan
    maps["angle"][0, 1] = np.nan
    maps["width"][:] = 1e6
    c = im.map_classes(maps, width_max=100.0)
    assert (c["width"] // im.ALPHA_BINS).max() == im.VALUE_BINS - 1
    assert c["quality"][0, 0] == 0 and (c["angle"] % im.ALPHA_BINS)[0, 0] == 0
    assert c["angle"][0, 1] // im.ALPHA_BINS == 0


def test_depth_and_points_helpers():
    d = np.arange(36, dtype=np.float32).reshape(6, 6)
    assert im.depth_step(1024, 1024, 384) == 3 and im.depth_step(1024, 1024, 256) == 4
    assert im.subsample(d, 3).tolist() == [[7.0, 10.0], [25.0, 28.0]]  # block centres
    assert im.subsample(d, 1) is d
    assert im.point_stride(1024, 1024, 20_000) == 8
    assert im.depth_for_log(np.array([np.nan, -1.0, 0.5], np.float32)).tolist() == [0.0, 0.0, 0.5]
    assert im.jpeg(np.zeros((8, 8, 3), np.uint8))[:2] == b"\xff\xd8"


def test_layout_names():
    assert L.model_success("cmacf", 0.3) == "/models/cmacf/metrics/success/0.30"
    assert L.summary_accuracy("tf-grasp", 0.25) == "/summary/accuracy/tf-grasp/0.25"
    assert L.model_map("se-resunet", "angle") == "/models/se-resunet/angle"
    # any other label is escaped as one path part (two labels never share a path) ...
    assert L.model_root("a b") == "/models/a\\ b"
    for bad in (" a", "a/b"):  # ... but edge spaces and slashes are never valid in a label
        with pytest.raises(ValueError):
            L.model_root(bad)
    with pytest.raises(ValueError):
        L.model_metric("cmacf", "nope")
