"""No panel overlaps another at any model count and image shape (issue 15), as properties.

The grid (``layout.grid_layout``) and the cloud's placement in its cell
(``space3d.fit_cloud``) are pure functions, so hypothesis drives them over model counts 1..8,
aspect ratios from 1:4 to 4:1, depth maps with far backgrounds and holes and shifted principal
points; a real Cornell frame (640 x 480, the case that spilled) checks the same on real data.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cmacf_viz.app import layout, space3d
from cmacf_viz.core.camera import Intrinsics

shapes = st.tuples(st.integers(16, 2048), st.integers(16, 2048)).filter(lambda s: 0.25 <= s[0] / s[1] <= 4)


def rect(p: layout.Panel) -> tuple[float, float, float, float]:
    cx, cy, _ = p.plane.centre
    return cx - p.plane.width / 2, cy - p.plane.height / 2, cx + p.plane.width / 2, cy + p.plane.height / 2


def overlap(a, b) -> bool:
    return a[0] < b[2] and b[0] < a[2] and a[1] < b[3] and b[1] < a[3]


@settings(max_examples=200, deadline=None)
@given(n_models=st.integers(1, 8), shape=shapes, with_depth=st.booleans(), with_cloud=st.booleans(),
       max_columns=st.integers(1, 6))
def test_panels_never_overlap_and_titles_sit_in_their_own_gap(n_models, shape, with_depth, with_cloud,
                                                               max_columns) -> None:
    models = [f"m{i}" for i in range(n_models)]
    panels = layout.grid_layout(models, shape, with_depth=with_depth, with_cloud=with_cloud,
                                max_columns=max_columns)
    assert len(panels) == 1 + with_depth + n_models + with_cloud
    assert len({p.key for p in panels}) == len(panels)
    rects = [rect(p) for p in panels]
    for i in range(len(rects)):
        for j in range(i + 1, len(rects)):
            assert not overlap(rects[i], rects[j]), (panels[i].key, panels[j].key)
    for p, r in zip(panels, rects, strict=True):
        # The plane keeps the image's aspect ratio, and its title sits above it, inside the gap.
        assert p.plane.height / p.plane.width == pytest.approx(shape[0] / shape[1])
        tx, ty, _ = p.title_position
        assert tx == pytest.approx(r[0]) and r[1] - layout.PANEL_GAP < ty < r[1]
        assert not any(o[0] <= tx <= o[2] and o[1] <= ty <= o[3] for o in rects)


depth_cases = st.fixed_dictionaries({
    "shape": shapes.map(lambda s: (min(s[0], 160), min(s[1], 160))),
    "near": st.floats(0.2, 2.0),
    "far_factor": st.floats(1.0, 6.0),  # a background up to 6x further than the object
    "hole_fraction": st.floats(0.0, 0.6),
    "fov_deg": st.floats(30.0, 100.0),
    "pp_shift": st.tuples(st.floats(-0.3, 0.3), st.floats(-0.3, 0.3)),
    "seed": st.integers(0, 2**16),
})


@settings(max_examples=120, deadline=None)
@given(case=depth_cases, n_models=st.integers(1, 8))
def test_the_cloud_stays_inside_its_own_panel(case, n_models) -> None:
    h, w = case["shape"]
    rng = np.random.default_rng(case["seed"])
    depth = np.full((h, w), case["near"] * case["far_factor"], np.float32)
    depth[h // 4: 3 * h // 4, w // 4: 3 * w // 4] = case["near"]  # an object in front
    depth[rng.random((h, w)) < case["hole_fraction"]] = np.nan
    K0 = Intrinsics.default_for(w, h, case["fov_deg"])
    K = Intrinsics(K0.fx, K0.fy, K0.cx + case["pp_shift"][0] * w, K0.cy + case["pp_shift"][1] * h, w, h)
    panels = layout.grid_layout([f"m{i}" for i in range(n_models)], (h, w))
    cell = next(p for p in panels if p.kind == "cloud")
    cloud = space3d.make_cloud(depth, K)
    placement = space3d.fit_cloud(cell.plane, K, cloud)
    xy = placement.apply(cloud.points)[:, :2]
    x0, y0, x1, y1 = rect(cell)
    eps = 1e-9
    assert (xy[:, 0] >= x0 - eps).all() and (xy[:, 0] <= x1 + eps).all()
    assert (xy[:, 1] >= y0 - eps).all() and (xy[:, 1] <= y1 + eps).all()
    others = [rect(p) for p in panels if p.kind != "cloud"]
    for o in others:
        inside = (xy[:, 0] > o[0]) & (xy[:, 0] < o[2]) & (xy[:, 1] > o[1]) & (xy[:, 1] < o[3])
        assert not inside.any()


def test_fit_keeps_a_cloud_that_already_fits_and_its_grippers_on_it() -> None:
    """A flat frontal scene fills the panel at the reference depth: the fit only shrinks it by
    the margin, and a gripper placed with the same transform stays over its pixel."""
    depth = np.full((48, 64), 0.8, np.float32)
    K = Intrinsics.default_for(64, 48)
    cell = layout.grid_layout(["m"], (48, 64))[-1]
    cloud = space3d.make_cloud(depth, K)
    plain, fit = space3d.place_cloud(cell.plane, K, cloud.z_ref), space3d.fit_cloud(cell.plane, K, cloud)
    assert fit.scale == pytest.approx(plain.scale * 0.94 * 64 / 63, rel=0.02)
    poses = space3d.grasp_poses(np.array([[32.0, 24.0, 0.0, 10.0, 5.0]]), depth, K)
    centre = fit.apply(poses.centres)[0]
    np.testing.assert_allclose(centre[:2], cell.plane.centre[:2], atol=0.02)


def test_real_cornell_frame_no_longer_spills_over_a_model_panel(shared_data) -> None:
    """The real 640 x 480 Cornell frame (community float32 depth, no intrinsics): with the old
    placement its far points crossed into the neighbouring panel; fitted, none do."""
    from cmacf_viz.data.imageio import read_depth

    path = shared_data / "cornell-images" / "01" / "pcd0100d.tiff"  # listed in shared/data/README
    depth = read_depth(path)
    h, w = depth.shape
    assert (h, w) == (480, 640)
    K = Intrinsics.default_for(w, h)
    panels = layout.grid_layout(["cmacf", "grconvnet3", "ggcnn", "se-resunet", "tf-grasp"], (h, w))
    cell = next(p for p in panels if p.kind == "cloud")
    cloud = space3d.make_cloud(depth, K)
    x0, y0, x1, y1 = rect(cell)

    def outside(placement) -> int:
        xy = placement.apply(cloud.points)[:, :2]
        return int(((xy[:, 0] < x0) | (xy[:, 0] > x1) | (xy[:, 1] < y0) | (xy[:, 1] > y1)).sum())

    assert outside(space3d.place_cloud(cell.plane, K, cloud.z_ref)) > 0  # the bug this fixes
    assert outside(space3d.fit_cloud(cell.plane, K, cloud)) == 0
