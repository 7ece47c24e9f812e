"""Jacquard: the real samples, the scene writer (lossless depth, byte-identical grasps), and
bad scenes."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest
from datagen import depth_fixture, grasps_fixture, rgb_fixture
from PIL import Image

from cmacf_viz.data.imageio import read_depth
from cmacf_viz.data.jacquard import JacquardDataset, write_jacquard_scene
from cmacf_viz.data.sample import CorruptImageError, LabelParseError, MissingFileError


def test_real_samples(jacquard_samples: Path) -> None:
    ds = JacquardDataset(jacquard_samples)
    assert len(ds) == 13 and ds.format == "jacquard"
    assert len(set(ds.object_ids())) == 3
    first = ds.ids[0]
    view, obj = first.split("_")
    assert ds.object_id(0) == obj and view == "0"
    s = ds.load(0)
    assert s.rgb.shape == (1024, 1024, 3) and s.depth.shape == (1024, 1024) and s.depth.dtype == np.float32
    assert s.meta["mask"].dtype == bool and s.meta["mask"].any()
    assert s.grasps.shape[0] == len(ds.load_labels(0)) and s.n_invalid == 0
    assert ds.scan() == []
    stereo = JacquardDataset(jacquard_samples, depth="stereo").load(0)
    raw = np.asarray(Image.open(stereo.sources["depth"]))
    assert np.isnan(stereo.depth).sum() == (raw == -1).sum() > 0


def test_writer_round_trip_is_lossless(tmp_path: Path) -> None:
    rgb, depth = rgb_fixture(1), depth_fixture(1)
    stereo = depth + 0.01
    stereo[5, 5:9] = np.nan
    mask = depth > 1.0
    g = grasps_fixture(3)
    out = write_jacquard_scene(tmp_path, "abc123", 2, rgb=rgb, perfect_depth=depth, stereo_depth=stereo,
                               mask=mask, grasps=g)
    assert out["rgb"].name == "2_abc123_RGB.png" and out["labels"].name == "2_abc123_grasps.txt"
    assert Image.open(out["perfect_depth"]).info.get("compression") == "tiff_lzw"
    raw_stereo = np.asarray(Image.open(out["stereo_depth"]))
    assert raw_stereo.dtype == np.float32 and (raw_stereo[5, 5:9] == -1).all()
    assert b"\r\n" in out["labels"].read_bytes()
    s = JacquardDataset(tmp_path).load(0)
    assert s.id == "2_abc123" and s.object_id == "abc123"
    assert np.array_equal(s.rgb, rgb) and np.array_equal(s.depth, depth, equal_nan=True)
    assert np.array_equal(s.meta["mask"], mask)
    assert np.allclose(s.grasps, g, atol=1e-4)
    s2 = JacquardDataset(tmp_path, depth="stereo").load(0)
    assert np.array_equal(s2.depth, stereo, equal_nan=True)
    assert "labels" not in write_jacquard_scene(tmp_path, "empty", 0, rgb=rgb, perfect_depth=depth, grasps=None)


def test_rewriting_a_real_scene_reproduces_its_files(jacquard_samples: Path, tmp_path: Path) -> None:
    s = JacquardDataset(jacquard_samples).load(0)
    out = write_jacquard_scene(tmp_path, s.object_id, s.meta["view"], rgb=s.rgb, perfect_depth=s.depth,
                               mask=s.meta["mask"], grasps=s.grasps)
    assert out["labels"].read_bytes() == s.sources["labels"].read_bytes()
    assert np.array_equal(read_depth(out["perfect_depth"]), s.depth, equal_nan=True)


@pytest.mark.parametrize("breakage", ["no_depth", "wrong_size", "corrupt_rgb", "binary_grasps", "empty_grasps"])
def test_bad_scene_is_listed_and_others_load(jacquard_samples: Path, tmp_path: Path, breakage: str) -> None:
    obj = sorted(p for p in jacquard_samples.iterdir() if p.is_dir())[0]
    root = tmp_path / "jq"
    shutil.copytree(obj, root / obj.name)
    prefix = root / obj.name / f"1_{obj.name}"
    if breakage == "no_depth":
        target = Path(f"{prefix}_perfect_depth.tiff")
        target.unlink()
        error: type[Exception] = MissingFileError
    elif breakage == "wrong_size":
        target = Path(f"{prefix}_perfect_depth.tiff")
        from cmacf_viz.data.imageio import write_depth_tiff

        write_depth_tiff(target, np.ones((10, 10), np.float32))
        error = CorruptImageError
    elif breakage == "corrupt_rgb":
        target = Path(f"{prefix}_RGB.png")
        target.write_bytes(b"\x89PNG\r\n\x1a\n" + b"junk" * 100)
        error = CorruptImageError
    else:
        target = Path(f"{prefix}_grasps.txt")
        # A malformed line is a finding, not a bad scene (tests/data/test_bad_lines.py); a file
        # that is not text at all, or empty, still is.
        target.write_bytes(b"1;2;3;4;5\r\nnot\x00a;grasp\r\n" if breakage == "binary_grasps" else b"")
        error = LabelParseError
    ds = JacquardDataset(root)
    bad = ds.scan()
    assert [b.id for b in bad] == [f"1_{obj.name}"] and bad[0].path == target
    with pytest.raises(error, match=str(target.name)):
        ds.load(ds.ids.index(bad[0].id))
    if breakage == "binary_grasps":
        with pytest.raises(LabelParseError) as info:
            ds.load_labels(ds.ids.index(bad[0].id))
        assert info.value.line == 2
    assert ds.load(0).rgb is not None
