"""Cornell: the real scene and NaN label file, generated scenes (d.tiff and point-cloud .txt),
the PCD parse, and bad input that names its file and line."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from cmacf_viz.data.cornell import CornellDataset, inpaint_depth, read_object_map
from cmacf_viz.data.imageio import read_depth
from cmacf_viz.data.pcd_ascii import (
    PointCloudParseError,
    parse_pcd_header,
    pcd_to_depth,
    write_cornell_pcd,
)
from cmacf_viz.data.sample import CorruptImageError, LabelParseError, MissingFileError


def test_real_scene_without_labels(shared_data: Path) -> None:
    ds = CornellDataset(shared_data / "cornell-images")
    assert ds.ids == ["01/pcd0100"] and ds.format == "cornell"
    s = ds.load(0)
    assert s.rgb.shape == (480, 640, 3) and s.rgb.dtype == np.uint8
    assert s.depth.shape == (480, 640) and s.depth.dtype == np.float32
    assert 0.03 < np.nanmin(s.depth) < 0.04 and 2.0 < np.nanmax(s.depth) < 2.1
    assert s.grasps.shape == (0, 5) and s.intrinsics is None and s.object_id is None
    assert ds.label_path(0) == shared_data / "cornell-images" / "01" / "pcd0100cpos.txt"
    assert ds.load_labels(0) is None and ds.scan() == []


def test_real_scene_with_the_nan_label_file(shared_data: Path, tmp_path: Path) -> None:
    scene = tmp_path / "cornell" / "01"
    shutil.copytree(shared_data / "cornell-images" / "01", scene)
    cpos = scene / "pcd0100cpos.txt"
    shutil.copyfile(shared_data / "cornell-format" / "pcd0132cpos.txt", cpos)
    s = CornellDataset(tmp_path / "cornell").load(0)
    assert s.grasps.shape == (5, 5) and s.n_invalid == 2 and len(s.valid_grasps) == 3
    assert np.isnan(s.grasps[2]).all()
    assert s.warnings[0].startswith(f"{cpos}:9: ") and s.warnings[1].startswith(f"{cpos}:13: ")
    assert s.sources["labels"] == cpos


def test_real_pcd_header_and_points(shared_data: Path, tmp_path: Path) -> None:
    real = shared_data / "cornell-format" / "pcd0100-header.txt"
    h = parse_pcd_header(real)
    assert h.fields == ("x", "y", "z", "rgb", "index") and h.points == 253674 and h.data == "ascii"
    with pytest.raises(PointCloudParseError, match="truncated") as info:
        pcd_to_depth(real)  # the excerpt holds 3 of the 253,674 points
    assert info.value.line == 14
    fixed = tmp_path / "pcd0100.txt"
    fixed.write_text(real.read_text().replace("253674", "3"))
    depth = pcd_to_depth(fixed)
    # index 25547 -> row 39, col 587 (0-based); depth = |(x, y, z)| / 1000
    assert np.isclose(depth[39, 587], np.linalg.norm([1924.064, -647.111, -119.4176]) / 1000, rtol=1e-6)
    assert np.isfinite(depth).sum() == 3 and np.isfinite(depth[39, 587:590]).all()


def test_point_cloud_txt_depth_matches_points(cornell_root: Path) -> None:
    ds = CornellDataset(cornell_root)
    assert ds.ids == ["01/pcd0100", "01/pcd0101"]
    s = ds.load(1)
    assert s.meta["depth_source"] == "txt" and s.sources["depth"].name == "pcd0101.txt"
    assert np.isfinite(s.depth).sum() == 5000
    tiff_scene = ds.load(0)
    assert tiff_scene.meta["depth_source"] == "tiff" and tiff_scene.negatives.shape == (2, 5)
    assert np.isnan(tiff_scene.depth[0, :5]).all()  # written as 0, read as missing
    filled = CornellDataset(cornell_root, inpaint=True).load(1).depth
    assert np.isfinite(filled).all()
    known = np.isfinite(s.depth)
    assert np.allclose(filled[known], s.depth[known], rtol=1e-5)


def test_txt_depth_equals_a_per_point_computation(tmp_path: Path) -> None:
    rng = np.random.default_rng(5)
    index = np.array([0, 1, 639, 640, 641, 307199])
    xyz = rng.normal(1000, 100, (len(index), 3))
    path = write_cornell_pcd(tmp_path / "pcd0500.txt", xyz, index)
    depth = pcd_to_depth(path)
    for (x, y, z), i in zip(xyz, index, strict=True):
        assert np.isclose(depth[i // 640, i % 640], np.sqrt(x * x + y * y + z * z) / 1000, rtol=1e-6)
    assert np.isfinite(depth).sum() == len(index)


def test_txt_depth_is_within_one_float32_ulp_of_a_float64_parse(tmp_path: Path) -> None:
    """Coordinates parse as float32 for speed; the depth must still match float64 to one ulp."""
    rng = np.random.default_rng(6)
    index = np.sort(rng.choice(480 * 640, 20_000, replace=False))
    path = write_cornell_pcd(tmp_path / "pcd0501.txt", rng.normal([1500, -600, -100], [300, 200, 50], (20_000, 3)), index)
    rows = np.array([line.split() for line in path.read_text().splitlines()[10:]], dtype=np.float64)
    reference = (np.linalg.norm(rows[:, :3], axis=1) / 1000).astype(np.float32)
    got = pcd_to_depth(path).reshape(-1)[index]
    assert np.all(np.abs(got - reference) <= np.spacing(reference))


def test_depth_source_option_and_inpaint(cornell_root: Path) -> None:
    with pytest.raises(MissingFileError, match="pcd0100.txt"):
        CornellDataset(cornell_root, depth_source="txt").load(0)
    with pytest.raises(MissingFileError, match="pcd0101d.tiff"):
        CornellDataset(cornell_root, depth_source="tiff").load(1)
    d = np.full((20, 20), 1.0, np.float32)
    d[5:8, 5:8] = np.nan
    assert np.allclose(inpaint_depth(d), 1.0, atol=1e-4)


def test_flat_folder_and_object_map(cornell_root: Path, tmp_path: Path) -> None:
    flat = tmp_path / "flat"
    shutil.copytree(cornell_root / "01", flat)
    mapping = tmp_path / "objects.txt"
    mapping.write_text("# scene object\n0100 7 mug\npcd0101 8\n")
    ds = CornellDataset(flat, object_map=mapping)
    assert ds.ids == ["pcd0100", "pcd0101"] and ds.object_ids() == ["7", "8"]
    assert read_object_map(mapping) == {100: "7", 101: "8"}
    mapping.write_text("0100\n")
    with pytest.raises(LabelParseError, match=r"objects.txt:1:"):
        read_object_map(mapping)


@pytest.mark.parametrize("breakage", ["missing_rgb", "truncated_rgb", "wrong_size", "garbage_labels",
                                      "bad_txt", "no_depth"])
def test_one_bad_scene_is_listed_and_the_other_loads(cornell_root: Path, breakage: str) -> None:
    scene = cornell_root / "01"
    target = {"missing_rgb": "pcd0101r.png", "truncated_rgb": "pcd0101r.png", "wrong_size": "pcd0100d.tiff",
              "garbage_labels": "pcd0101cpos.txt", "bad_txt": "pcd0101.txt", "no_depth": "pcd0101.txt"}[breakage]
    path = scene / target
    if breakage in ("missing_rgb", "no_depth"):
        path.unlink()
    elif breakage == "truncated_rgb":
        path.write_bytes(path.read_bytes()[:2000])
    elif breakage == "wrong_size":
        from cmacf_viz.data.imageio import write_depth_tiff

        write_depth_tiff(path, np.ones((100, 100), np.float32))
    elif breakage == "garbage_labels":
        path.write_bytes(b"12 13\nhello\x00world\n")  # binary; a bad line alone is a finding
    else:
        lines = path.read_text().splitlines()
        lines[20] = "1.0 2.0 nope 0 77"
        path.write_text("\n".join(lines) + "\n")
    ds = CornellDataset(cornell_root)
    bad = ds.scan()
    assert len(bad) == 1 and bad[0].path == path
    expected = {"missing_rgb": MissingFileError, "truncated_rgb": CorruptImageError, "wrong_size": CorruptImageError,
                "garbage_labels": LabelParseError, "bad_txt": PointCloudParseError, "no_depth": MissingFileError}
    index = ds.ids.index(bad[0].id)
    with pytest.raises(expected[breakage]) as info:
        ds.load(index)
    assert str(path) in str(info.value)
    if breakage == "bad_txt":
        assert info.value.line == 21  # lines[20] is line 21 of the file (10 of them header)
    if breakage == "garbage_labels":
        assert info.value.line == 2
    other = 1 - index
    assert ds.load(other).rgb is not None


def test_read_depth_reads_real_tiff(shared_data: Path) -> None:
    d = read_depth(shared_data / "cornell-images" / "01" / "pcd0100d.tiff")
    assert d.dtype == np.float32 and not np.isnan(d).any()
