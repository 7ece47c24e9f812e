"""Folders reached through symlinks are datasets too (a dataset assembled from several disks),
with a guard against links that loop back."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
from datagen import depth_fixture, grasps_fixture, rgb_fixture

from cmacf_viz.data.open import detect_format, open_dataset
from cmacf_viz.data.walk import walk_files


def test_jacquard_with_linked_object_folders_reads_every_sample(jacquard_samples: Path, tmp_path: Path) -> None:
    """The real samples' three object folders linked in from "two disks", plus a loop."""
    direct = open_dataset(jacquard_samples)
    root = tmp_path / "assembled"
    (root / "part1").mkdir(parents=True)
    objects = sorted(p for p in jacquard_samples.iterdir() if p.is_dir())
    os.symlink(objects[0], root / objects[0].name, target_is_directory=True)
    for obj in objects[1:]:
        os.symlink(obj, root / "part1" / obj.name, target_is_directory=True)
    os.symlink(root, root / "part1" / "loop", target_is_directory=True)  # back to the top
    os.symlink(objects[1], root / "part1" / "again", target_is_directory=True)  # the same folder twice
    assert detect_format(root) == "jacquard"
    ds = open_dataset(root)
    assert len(ds) == len(direct) == 13
    assert sorted(ds.ids) == sorted(direct.ids)
    sample = ds.load(ds.index_of(direct.ids[-1]))
    assert sample.rgb is not None and len(sample.grasps) > 100
    assert str(sample.sources["rgb"]).startswith(str(root)), "paths stay inside the assembled tree"


def test_label_store_keeps_the_linked_layout(jacquard_samples: Path, tmp_path: Path) -> None:
    from cmacf_viz.labels.store import LabelStore

    root = tmp_path / "assembled"
    root.mkdir()
    obj = sorted(p for p in jacquard_samples.iterdir() if p.is_dir())[0]
    os.symlink(obj, root / obj.name, target_is_directory=True)
    ds = open_dataset(root)
    store = LabelStore(ds, tmp_path / "overlay")
    try:
        for i, sid in enumerate(ds.ids):
            assert store.original_path(sid) == ds.label_path(i)
            assert store.target_path(sid) == tmp_path / "overlay" / obj.name / ds.label_path(i).name
            assert len(store.grasps(sid)) == len(ds.load_labels(i).grasps())
    finally:
        store.close()


def test_cornell_points_and_frames_through_links(tmp_path: Path) -> None:
    from cmacf_viz.data.cornell import write_cornell_scene
    from cmacf_viz.data.frames import write_frame
    from cmacf_viz.data.pointcloud import write_ply

    disk = tmp_path / "disk"
    write_cornell_scene(disk / "c01", 100, rgb=rgb_fixture(1, 480, 640), depth=depth_fixture(1, 480, 640) + 0.5,
                        positives=grasps_fixture(2, 1) * 4)
    cornell = tmp_path / "cornell"
    cornell.mkdir()
    os.symlink(disk / "c01", cornell / "01", target_is_directory=True)
    ds = open_dataset(cornell)
    assert (ds.format, ds.ids) == ("cornell", ["01/pcd0100"])
    assert len(ds.load(0).grasps) == 2

    pts = np.random.default_rng(0).normal(0, 1, (50, 3)) + [0, 0, 2]
    write_ply(disk / "scans" / "a.ply", pts)
    clouds = tmp_path / "clouds"
    clouds.mkdir()
    os.symlink(disk / "scans", clouds / "scans", target_is_directory=True)
    assert open_dataset(clouds, format="pointcloud").ids == ["scans/a"]

    write_frame(disk / "frames", "f1", rgb=rgb_fixture(1), depth=depth_fixture(1))
    frames = tmp_path / "frames"
    os.symlink(disk / "frames", frames, target_is_directory=True)  # the folder itself a link
    assert open_dataset(frames).ids == ["f1"]


def test_walk_visits_each_real_folder_once(tmp_path: Path) -> None:
    (tmp_path / "a" / "b").mkdir(parents=True)
    (tmp_path / "a" / "b" / "x.txt").write_text("x")
    os.symlink(tmp_path, tmp_path / "a" / "b" / "up", target_is_directory=True)
    os.symlink(tmp_path / "a", tmp_path / "z", target_is_directory=True)
    os.symlink(tmp_path / "gone", tmp_path / "dangling")
    seen = [(f.relative_to(tmp_path).as_posix(), names) for f, names in walk_files(tmp_path)]
    assert seen == [(".", []), ("a", []), ("a/b", ["x.txt"])]
