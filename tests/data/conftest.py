"""Small generated datasets in every format (real file formats, tiny images)."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path
from types import ModuleType

import numpy as np
import pytest
from datagen import H, W, depth_fixture, grasps_fixture, organised_grid, rgb_fixture

from cmacf_viz.core.camera import Intrinsics


@pytest.fixture(scope="session")
def real_stats() -> ModuleType:
    """bench/real_stats.py, imported from its file (bench/ is scripts, not a package)."""
    path = Path(__file__).resolve().parents[2] / "bench" / "real_stats.py"
    spec = importlib.util.spec_from_file_location("real_stats", path)
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    sys.modules["real_stats"] = mod
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture
def intrinsics() -> Intrinsics:
    return Intrinsics(60.0, 60.0, (W - 1) / 2, (H - 1) / 2, W, H)


@pytest.fixture
def cornell_root(tmp_path: Path) -> Path:
    """Two Cornell scenes in 01/: one with d.tiff, one with only the point-cloud .txt."""
    from cmacf_viz.data.cornell import write_cornell_scene

    root = tmp_path / "cornell"
    h, w = 480, 640
    rng = np.random.default_rng(1)
    write_cornell_scene(root / "01", 100, rgb=rgb_fixture(1, h, w), depth=depth_fixture(1, h, w) + 0.5,
                        positives=grasps_fixture(3, 1) * 4, negatives=grasps_fixture(2, 2) * 4)
    index = np.sort(rng.choice(h * w, 5000, replace=False))
    xyz = rng.normal([1200, -500, -100], [100, 100, 20], (5000, 3))
    write_cornell_scene(root / "01", 101, rgb=rgb_fixture(2, h, w), points=(xyz, index),
                        positives=grasps_fixture(4, 3) * 4)
    return root


@pytest.fixture
def frames_root(tmp_path: Path, intrinsics: Intrinsics) -> Path:
    """Three frames (depth as png mm, tiff m, npy m) with folder-wide intrinsics."""
    from cmacf_viz.data.frames import write_frame, write_intrinsics

    root = tmp_path / "frames"
    write_intrinsics(root / "intrinsics.json", intrinsics)
    write_frame(root, "f1", rgb=rgb_fixture(1), depth=depth_fixture(1), grasps=grasps_fixture(2, 1))
    write_frame(root, "f2", rgb=rgb_fixture(2), depth=depth_fixture(2), depth_format="tiff")
    write_frame(root, "f10", rgb=rgb_fixture(3), depth=depth_fixture(3), depth_format="npy", grasps=np.zeros((0, 5)))
    return root


@pytest.fixture
def cloud_root(tmp_path: Path, intrinsics: Intrinsics) -> Path:
    """An organised .pcd (a pinhole deprojection), an unorganised .ply and an unorganised
    ascii .pcd of the same frame."""
    from cmacf_viz.data.pointcloud import write_pcd, write_ply

    root = tmp_path / "clouds"
    grid = organised_grid(intrinsics)
    colours = rgb_fixture(4).reshape(-1, 3)
    write_pcd(root / "organised.pcd", grid.reshape(-1, 3), colours, W, H)
    ok = np.isfinite(grid[..., 2]).reshape(-1)
    write_ply(root / "scan.ply", grid.reshape(-1, 3)[ok], colours[ok])
    write_pcd(root / "loose.pcd", grid.reshape(-1, 3)[ok], height=1, binary=False)
    return root
