"""The synthetic scene generator: determinism, label validity checked against the written files,
read-back by the Jacquard reader, user meshes, the CLI and the bundled demo set."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import trimesh
from typer.testing import CliRunner

from cmacf_viz.cli import app
from cmacf_viz.core.camera import Intrinsics
from cmacf_viz.core.metric import evaluate_batch
from cmacf_viz.data.imageio import read_depth
from cmacf_viz.data.jacquard import JacquardDataset
from cmacf_viz.data.synth import demo_path
from cmacf_viz.data.synth.generator import MANIFEST, generate_dataset, scene_hash
from cmacf_viz.data.synth.objects import FAMILIES, MeshFolderError, find_meshes, place_objects

SIZE = 160


@pytest.fixture(scope="module")
def small_set(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict]:
    out = tmp_path_factory.mktemp("synth") / "a"
    data = generate_dataset(out, scenes=4, seed=7, size=SIZE, clutter=2, progress=False)
    return out, data


def _files(root: Path) -> dict[str, bytes]:
    return {p.relative_to(root).as_posix(): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


def test_same_seed_same_bytes(small_set: tuple[Path, dict], tmp_path: Path) -> None:
    out, _ = small_set
    generate_dataset(tmp_path / "b", scenes=4, seed=7, size=SIZE, clutter=2, progress=False)
    a, b = _files(out), _files(tmp_path / "b")
    assert sorted(a) == sorted(b)
    assert any(k.endswith("_grasps.txt") for k in a) and any(k.endswith("_RGB.png") for k in a)
    for name in a:
        assert a[name] == b[name], name


def test_other_seed_other_scenes(small_set: tuple[Path, dict], tmp_path: Path) -> None:
    out, _ = small_set
    generate_dataset(tmp_path / "c", scenes=1, seed=8, size=SIZE, progress=False)
    assert scene_hash(8, 0) != scene_hash(7, 0)
    a = (out / scene_hash(7, 0) / f"0_{scene_hash(7, 0)}_RGB.png").read_bytes()
    c = (tmp_path / "c" / scene_hash(8, 0) / f"0_{scene_hash(8, 0)}_RGB.png").read_bytes()
    assert a != c


@pytest.mark.slow
def test_workers_give_identical_output(small_set: tuple[Path, dict], tmp_path: Path) -> None:
    out, _ = small_set
    generate_dataset(tmp_path / "w", scenes=2, seed=7, size=SIZE, clutter=2, workers=2, progress=False)
    mine = _files(tmp_path / "w")
    ref = _files(out)
    for name, content in mine.items():
        if name != MANIFEST:
            assert ref[name] == content, name


def test_reader_reads_every_scene_without_warnings(small_set: tuple[Path, dict]) -> None:
    out, data = small_set
    ds = JacquardDataset(out)
    assert len(ds) == 4 == data["scenes"]
    stereo = JacquardDataset(out, depth="stereo")
    for i in range(len(ds)):
        s = ds.load(i)
        assert s.warnings == [] and s.n_invalid == 0
        assert s.rgb.shape == (SIZE, SIZE, 3) and s.depth.shape == (SIZE, SIZE)
        assert np.isfinite(s.depth).all() and 0.1 < float(s.depth.min()) < float(s.depth.max()) < 1.2
        assert len(s.grasps) >= 1 and s.meta["mask"].any()
        st = stereo.load(i).depth
        valid = np.isfinite(st)
        assert 0.5 < valid.mean() < 1.0  # some dropout, mostly valid
        # disparity noise and 1/8 px quantisation: about 5 mm at 160 px and 0.8 m (1 mm at 1024 px)
        err = np.abs(st[valid] - s.depth[valid])
        assert 0.0 < np.median(err) < 0.012


def test_every_label_passes_the_metric_against_itself(small_set: tuple[Path, dict]) -> None:
    out, _ = small_set
    ds = JacquardDataset(out)
    for i in range(len(ds)):
        g = ds.load(i).grasps
        assert np.all(np.isfinite(g)) and np.all(g[:, 3] > 0) and np.all(g[:, 4] > 0)
        assert np.all((g[:, 2] >= -np.pi / 2) & (g[:, 2] < np.pi / 2 + 1e-9))
        each = [row[None] for row in g]
        for mode in ("exact", "raster"):
            res = evaluate_batch(each, each, mode=mode, shape=(SIZE, SIZE))
            assert res.success.all(), (i, mode)


def _world_heights(depth: np.ndarray, cam: dict) -> np.ndarray:
    """Height above the table of every pixel, from the written depth and the manifest camera."""
    k = Intrinsics.from_dict(cam["intrinsics"])
    rot, pos = np.asarray(cam["rotation"]), np.asarray(cam["position"])
    v, u = np.mgrid[0:k.height, 0:k.width]
    d_cam = np.stack([(u - k.cx) / k.fx, (v - k.cy) / k.fy, np.ones_like(u, dtype=float)], -1) * depth[..., None]
    return (d_cam @ rot.T + pos)[..., 2]


def _heights_at(heights: np.ndarray, grasp: np.ndarray, along: np.ndarray, across: np.ndarray) -> np.ndarray:
    """Heights at points given along / across the grasp axis (pixels), nearest pixel."""
    x, y, a = grasp[:3]
    px = np.clip(np.rint(x + along * np.cos(a) + across * np.sin(a)).astype(int), 0, heights.shape[1] - 1)
    py = np.clip(np.rint(y - along * np.sin(a) + across * np.cos(a)).astype(int), 0, heights.shape[0] - 1)
    return heights[py, px]


def test_jaws_lie_in_free_space_of_the_rendered_depth(small_set: tuple[Path, dict]) -> None:
    """Both finger ends of every rectangle sit lower than the object top inside it (read from the
    written perfect depth), and the rectangle covers some object."""
    out, data = small_set
    checked = squeezed_fail = 0
    for entry in data["scene_list"]:
        h = entry["hash"]
        depth = read_depth(out / h / f"0_{h}_perfect_depth.tiff")
        heights = _world_heights(depth, entry["views"][0]["camera"])
        g = JacquardDataset(out / h).load(0).grasps
        for row in g:
            x, y, a, o, j = row
            across = np.linspace(-0.4, 0.4, 5) * j
            inside = _heights_at(heights, row, *np.meshgrid(np.linspace(-0.3, 0.3, 9) * o, across))
            top = inside.max()
            assert top > 0.004  # an object is between the jaws
            for end in (-1, 1):
                ends = _heights_at(heights, row, np.full(5, end * (o / 2 - 0.5)), across)
                assert ends.max() <= top - 0.002, (h, x, y)
            checked += 1
            # negative control: jaws moved next to the centre stand on the object and must fail
            squeezed = _heights_at(heights, row, np.full(5, o / 20), across)
            squeezed_fail += int(squeezed.max() > top - 0.002)
    assert checked > 100
    assert squeezed_fail > 0.5 * checked


def test_label_counts_and_manifest(small_set: tuple[Path, dict]) -> None:
    out, data = small_set
    on_disk = json.loads((out / MANIFEST).read_text())
    assert on_disk["seed"] == 7 and on_disk["size"] == SIZE and on_disk["clutter"] == 2
    assert on_disk["families"] == list(FAMILIES) and on_disk["version"]
    assert "elapsed_s" not in on_disk  # the file is reproducible
    counts = [v["grasps"] for s in on_disk["scene_list"] for v in s["views"]]
    assert min(counts) >= 1 and on_disk["grasps_per_view"]["mean"] == pytest.approx(np.mean(counts), abs=0.01)
    # first objects cycle through the families
    assert [s["objects"][0]["family"] for s in on_disk["scene_list"]] == list(FAMILIES)[:4]


def test_objects_rest_on_the_table_without_overlap() -> None:
    rng = np.random.default_rng(0)
    for fam in FAMILIES:
        objs = place_objects([fam] * 3, rng)
        assert objs, fam
        for o in objs:
            assert abs(o.mesh.bounds[0, 2]) < 1e-6 and 0.02 < o.mesh.extents.max() < 0.3, fam
        feet = [o.footprint for o in objs]
        for i in range(len(feet)):
            for k in range(i + 1, len(feet)):
                assert feet[i].distance(feet[k]) >= 0.0099


def test_user_mesh_folder(tmp_path: Path) -> None:
    meshes = tmp_path / "meshes"
    (meshes / "sub").mkdir(parents=True)
    trimesh.creation.box(extents=[0.08, 0.04, 0.03]).export(meshes / "brick.stl")
    trimesh.creation.cylinder(radius=0.02, height=0.1).export(meshes / "sub" / "can.ply")
    trimesh.creation.icosphere(2, radius=0.5).export(meshes / "ball.obj")  # rescaled to tabletop size
    (meshes / "notes.txt").write_text("not a mesh")
    assert [p.name for p in find_meshes(meshes)] == ["ball.obj", "brick.stl", "can.ply"]
    data = generate_dataset(tmp_path / "out", scenes=3, seed=1, size=SIZE, meshes=meshes, progress=False)
    assert data["families"] == ["user"]
    names = {o["name"] for s in data["scene_list"] for o in s["objects"]}
    assert names <= {"ball", "brick", "can"} and names
    for s in data["scene_list"]:
        assert max(s["objects"][0]["extents_m"]) <= 0.25 + 1e-6
    assert len(JacquardDataset(tmp_path / "out")) == 3


def test_meshes_mixed_with_families_weighted_and_recorded(tmp_path: Path) -> None:
    """User meshes added to procedural families: a family listed twice is drawn twice as often,
    and the recorded command reproduces the mix."""
    meshes = tmp_path / "meshes"
    meshes.mkdir()
    trimesh.creation.box(extents=[0.08, 0.04, 0.03]).export(meshes / "brick.stl")
    fams = ["box", "user", "user"]
    data = generate_dataset(tmp_path / "out", scenes=6, seed=2, size=SIZE, meshes=meshes, families=fams,
                            progress=False)
    assert data["families"] == fams and "--families box,user,user" in data["command"]
    firsts = [s["objects"][0]["name"] for s in data["scene_list"]]
    assert firsts == ["box", "brick", "brick"] * 2  # the first object cycles through the list


def test_bad_mesh_folder_is_a_typed_error(tmp_path: Path) -> None:
    (tmp_path / "empty").mkdir()
    with pytest.raises(MeshFolderError, match="empty"):
        generate_dataset(tmp_path / "o", scenes=1, seed=0, size=SIZE, meshes=tmp_path / "empty", progress=False)
    bad = tmp_path / "bad"
    bad.mkdir()
    (bad / "broken.stl").write_bytes(b"solid nothing\nthis is not stl\n")
    with pytest.raises(MeshFolderError, match="broken.stl"):
        generate_dataset(tmp_path / "o2", scenes=1, seed=0, size=SIZE, meshes=bad, families=["user"], progress=False)


def test_cli(tmp_path: Path) -> None:
    runner = CliRunner()
    res = runner.invoke(app, ["synth", str(tmp_path / "cli"), "--scenes", "1", "--seed", "5", "--size", "96",
                              "--families", "mug,torus", "--clutter", "1-2", "--views", "2", "--quiet"])
    assert res.exit_code == 0, res.output
    assert "wrote 1 scenes x 2 views" in res.output
    manifest = json.loads((tmp_path / "cli" / MANIFEST).read_text())
    assert manifest["families"] == ["mug", "torus"] and manifest["clutter"] == "1-2"
    assert manifest["scene_list"][0]["objects"][0]["family"] == "mug"
    ds = JacquardDataset(tmp_path / "cli")
    assert [ds.load(i).meta["view"] for i in range(len(ds))] == [0, 1]
    assert ds.object_id(0) == ds.object_id(1)  # views of one scene share the object hash
    bad = runner.invoke(app, ["synth", str(tmp_path / "x"), "--scenes", "1", "--families", "banana"])
    assert bad.exit_code != 0 and "banana" in bad.output


def test_bundled_demo_reads_without_warnings() -> None:
    root = demo_path()
    manifest = json.loads((root / MANIFEST).read_text())
    ds = JacquardDataset(root)
    assert len(ds) == manifest["scenes"] * manifest["views"] >= 30
    families = {o["family"] for s in manifest["scene_list"] for o in s["objects"]}
    assert families == set(FAMILIES)
    for i in range(len(ds)):
        s = ds.load(i)
        assert s.warnings == [] and len(s.grasps) > 0 and s.n_invalid == 0
    total = sum(p.stat().st_size for p in root.rglob("*") if p.is_file())
    assert total < 6.0e6  # the brief: a few MB, at most about 6
