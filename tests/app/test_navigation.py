"""Navigation geometry (pure) and the per-tab navigator against a real viser server."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cmacf_viz.app import layout, navigation, textures


def test_world_per_pixel_and_handles_keep_their_screen_size() -> None:
    wpp = navigation.world_per_pixel(2.0, 1.0, 720)
    assert wpp == pytest.approx(2 * 2.0 * math.tan(0.5) / 720)
    for zoom in (0.01, 0.1, 1.0, 10.0, 100.0):  # camera distances from very close to far
        w = navigation.world_per_pixel(zoom, 1.0, 720)
        s = navigation.handle_scale(w, radius=0.012)
        assert 2 * 0.012 * s / w == pytest.approx(navigation.HANDLE_SCREEN_PX)
    assert navigation.HANDLE_SCREEN_PX >= 10


@settings(max_examples=100, deadline=None)
@given(pos=st.tuples(st.floats(-5, 5), st.floats(-5, 5), st.floats(-5, -0.05)),
       look=st.tuples(st.floats(-5, 5), st.floats(-5, 5), st.floats(-0.5, 0.5)))
def test_face_on_keeps_the_distance_and_looks_straight_down(pos, look) -> None:
    p, t = navigation.face_on(pos, look)
    assert navigation.face_on_error(p, t) == pytest.approx(0.0, abs=1e-9)
    assert t[2] == 0.0 and p[:2] == t[:2]
    d = math.dist(pos, look)
    assert math.dist(p, t) == pytest.approx(d if d >= navigation.MIN_DISTANCE else 1.0)


def test_panel_at_and_fit_frame_one_panel() -> None:
    panels = layout.grid_layout(["a", "b", "c"], (480, 640))
    for p in panels:
        assert navigation.panel_at(panels, p.plane.centre[:2]) is p
    far = navigation.panel_at(panels, (100.0, 100.0))
    assert far is panels[-1]  # the nearest centre
    pos, look = navigation.fit_camera([panels[2]], 1.0, 16 / 9, 0.0)
    assert look[:2] == pytest.approx(panels[2].plane.centre[:2])
    # framed: the panel's height fills the view (with the 6 % margin) at that distance
    visible_h = 2 * abs(pos[2]) * math.tan(0.5)
    assert panels[2].plane.height * 1.06 == pytest.approx(visible_h, rel=1e-6)


def test_orbit_camera_looks_at_the_cloud_from_off_axis() -> None:
    cloud = layout.grid_layout(["a"], (1024, 1024))[-1]
    pos, look = navigation.orbit_camera(cloud, 1.0)
    assert look == pytest.approx(cloud.plane.centre)
    assert navigation.face_on_error(pos, look) == pytest.approx(navigation.ORBIT_TILT_RAD)


def test_controls_script_names_the_mode_and_refuses_others() -> None:
    assert '"2d"' in navigation.controls_script("2d") and "dollyToCursor" in navigation.controls_script("3d")
    with pytest.raises(ValueError):
        navigation.controls_script("orbit")


def test_display_side_buckets() -> None:
    assert textures.display_side(10) == 256
    assert textures.display_side(300) == 384
    assert textures.display_side(300, device_pixel_ratio=2) == 768
    assert textures.display_side(10_000) == textures.SIDE_BUCKETS[-1]


def test_depth_display_keeps_holes_black_and_matches_the_full_colouring() -> None:
    from cmacf_viz.app import colormaps

    yy, xx = np.mgrid[0:512, 0:512]
    depth = (0.5 + xx / 1024).astype(np.float32)
    depth[100:300, 100:300] = np.nan  # a hole larger than a display pixel
    small = textures.depth_display(depth, 128)
    assert small.shape == (128, 128, 3)
    assert (small[40:70, 40:70] == 0).all()  # inside the hole: missing, not an averaged depth
    full = textures.downscale(colormaps.depth_to_rgb(depth), 128)
    ok = np.ones((128, 128), bool)
    ok[20:80, 20:80] = False  # away from the hole's edge
    assert np.abs(small.astype(int) - full.astype(int))[ok].max() <= 40  # same colours up to the LUT step
