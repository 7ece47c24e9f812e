"""The optional levers of the synthetic recipe (data/synth/recipe.py): each is off by default
(the bundled demo set's bytes come out unchanged), and each does what docs/data.md says."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from types import ModuleType

import cv2
import numpy as np
import pytest
from shapely.geometry import MultiPoint
from typer.testing import CliRunner

from cmacf_viz.core.jawgroups import jaw_groups
from cmacf_viz.data.jacquard import JacquardDataset
from cmacf_viz.data.synth.clutter import _height_under, place_touching
from cmacf_viz.data.synth.generator import (
    SynthConfig,
    _scene_families,
    generate_dataset,
    generate_scene,
)
from cmacf_viz.data.synth.recipe import (
    JACQUARD_HFOV_DEG,
    JACQUARD_JAW_STEP_FRAC,
    JACQUARD_TABLE_DEPTH_M,
    Recipe,
)


def _files(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir()) if p.is_file()}


#: sha256 (16 hex digits) of a 2-scene, 64 px set (seed 2024, clutter 1-3) and of every file of
#: scenes 0 and 1 at 96 px, written by the generator *before* the levers existed (commit fef69ae,
#: `git archive` of it run on this machine); floats depend on the numpy/open3d build, so the
#: pin is checked only with the versions it was made with.
PINNED_VERSIONS = ("2.4.6", "0.20.0")
PINNED_MANIFEST = "9371f05fa9adce9f"
PINNED_FILES = {
    "0_022e21e5ac5f0b73ec44cbb9d821903d_RGB.png": "8952fc14ee1904dc",
    "0_022e21e5ac5f0b73ec44cbb9d821903d_grasps.txt": "7d0767be4807d312",
    "0_022e21e5ac5f0b73ec44cbb9d821903d_mask.png": "15780b92a565555a",
    "0_022e21e5ac5f0b73ec44cbb9d821903d_perfect_depth.tiff": "7f7488f2f560588a",
    "0_022e21e5ac5f0b73ec44cbb9d821903d_stereo_depth.tiff": "704be0a06d4a1453",
    "0_f95e79b151403acc7648d216e549845b_RGB.png": "a81409d1bec6af93",
    "0_f95e79b151403acc7648d216e549845b_grasps.txt": "150d19c6511d6a4f",
    "0_f95e79b151403acc7648d216e549845b_mask.png": "39f91c3b9477f495",
    "0_f95e79b151403acc7648d216e549845b_perfect_depth.tiff": "bc2c379d1bfcbe3c",
    "0_f95e79b151403acc7648d216e549845b_stereo_depth.tiff": "46ce3c1908f63c29",
}


def _sha(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()[:16]


def test_default_recipe_is_the_original_bit_for_bit(tmp_path: Path) -> None:
    """With every lever off, scenes and synth.json are the bytes the pre-lever generator wrote."""
    import open3d

    if (np.__version__, open3d.__version__) != PINNED_VERSIONS:
        pytest.skip(f"pinned with numpy/open3d {PINNED_VERSIONS}, running {np.__version__}/{open3d.__version__}")
    generate_dataset(tmp_path / "m", scenes=2, seed=2024, size=64, clutter="1-3", progress=False)
    assert _sha((tmp_path / "m" / "synth.json").read_bytes()) == PINNED_MANIFEST
    cfg = SynthConfig(seed=2024, size=96, clutter=3, clutter_min=1)
    got = {}
    for i in (0, 1):
        entry = generate_scene(tmp_path / "s", cfg, i)
        got.update({n: _sha(b) for n, b in _files(tmp_path / "s" / str(entry["hash"])).items()})
    assert got == PINNED_FILES


def test_recipe_rejects_unknown_values_and_cli_says_which() -> None:
    with pytest.raises(ValueError, match="camera"):
        Recipe(camera="kinect")
    from cmacf_viz.cli import app

    res = CliRunner().invoke(app, ["synth", "/tmp/never-written", "--scenes", "1", "--placement", "pile"])
    assert res.exit_code == 2
    assert "placement" in res.output


@pytest.fixture(scope="module")
def jacquard_labels(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict]:
    out = tmp_path_factory.mktemp("jl")
    data = generate_dataset(out, scenes=2, seed=5, size=128, clutter=1, progress=False, recipe=Recipe(labels="jacquard"))
    return out, data


def test_jacquard_labels_share_geometry_across_jaws(jacquard_labels: tuple[Path, dict]) -> None:
    """Rows of one grasp position share x, y, angle, opening (so core.jawgroups groups them),
    most positions carry several jaws, and jaws are 1, 2, 3, 4 or 6 times the group's step."""
    out, data = jacquard_labels
    assert data["recipe"]["labels"] == "jacquard" and "--label-rule jacquard" in data["command"]
    assert tuple(data["gripper"]["clearance"]) == (0.009, 0.012)
    ds = JacquardDataset(out)
    multi = rows = 0
    for i in range(len(ds)):
        g = ds.load(i).grasps
        groups = jaw_groups(g)
        assert len(groups) < len(g)
        for members in groups.members:
            rows += len(members)
            if len(members) < 2:
                continue
            multi += len(members)
            jaws = g[members, 4]
            # jaws are k x (1 cm at this centre), k in Jacquard's 1, 2, 3, 4, 6: some k for the
            # largest jaw makes every jaw an allowed multiple
            allowed = np.array([1, 2, 3, 4, 6])
            assert any(np.all(np.abs(jaws[:, None] / jaws.max() * k - allowed).min(axis=1) < 2e-3)
                       for k in allowed), jaws  # the file prints 4 decimals
            assert len(np.unique(g[members, :4], axis=0)) == 1
    assert multi / rows > 0.5


def test_contact_rule_writes_narrower_openings_for_the_same_grasps(jacquard_labels: tuple[Path, dict],
                                                                    tmp_path: Path) -> None:
    """``jacquard-contact`` checks the same candidates with the same gripper (same rows, centres,
    angles, jaws) but writes the opening as contact width + 2 mm per side: narrower."""
    out, _ = jacquard_labels
    generate_dataset(tmp_path, scenes=2, seed=5, size=128, clutter=1, progress=False,
                     recipe=Recipe(labels="jacquard-contact"))
    a, b = JacquardDataset(out), JacquardDataset(tmp_path)
    for i in range(len(a)):
        ga, gb = a.load(i).grasps, b.load(i).grasps
        assert ga.shape == gb.shape and len(ga) > 0
        # same 3D centre and jaw; the projected rectangle's centre moves a little with its size
        # under perspective (tilted camera)
        assert np.allclose(ga[:, [0, 1, 2, 4]], gb[:, [0, 1, 2, 4]], rtol=0.01, atol=0.1)
        assert np.all(gb[:, 3] < ga[:, 3] - 0.5)
        assert len(jaw_groups(gb)) == len(jaw_groups(ga))


def test_jacquard_camera_matches_the_measured_real_statistics(tmp_path: Path) -> None:
    """Straight down onto a table at 1.5 m (every off-object pixel at 1.5 m, as in the real
    samples), the field of view of recipe.py, and 1 cm at the grasp ~1.26 % of the side."""
    data = generate_dataset(tmp_path, scenes=2, seed=2, size=160, clutter=1, progress=False,
                            recipe=Recipe(camera="jacquard"))
    assert data["camera"]["table_depth_m"] == JACQUARD_TABLE_DEPTH_M
    ds = JacquardDataset(tmp_path)
    for i in range(len(ds)):
        s = ds.load(i)
        mask = np.asarray(s.meta["mask"], bool)
        assert np.allclose(s.depth[~mask], JACQUARD_TABLE_DEPTH_M, atol=1e-3)
        cam = data["scene_list"][i]["views"][0]["camera"]
        fx = cam["intrinsics"]["fx"]
        assert fx == pytest.approx(80 / np.tan(np.deg2rad(JACQUARD_HFOV_DEG) / 2))
        # a 1 cm jaw step at the object's depth, relative to the side, is the measured one (+-15 %)
        near = float(np.percentile(s.depth[mask], 1))
        step = fx * 0.01 / ((near + JACQUARD_TABLE_DEPTH_M) / 2) / 160
        assert step == pytest.approx(JACQUARD_JAW_STEP_FRAC, rel=0.15)
        ext = data["scene_list"][i]["objects"][0]["extents_m"]
        assert max(ext) >= 0.12 * 0.99


def test_touching_placement_merges_or_stacks_without_intersection() -> None:
    """Every object after the first touches (0-3.5 mm) or rests on an earlier one; a stacked
    object's lowest point is above everything under its footprint."""
    cfg = SynthConfig(seed=11, clutter=3)
    touching = stacked = 0
    for index in range(4):
        rng = np.random.default_rng(np.random.SeedSequence([11, index, 0]))
        objs = place_touching(_scene_families(cfg, index, rng), rng)
        assert len(objs) >= 2
        feet = [MultiPoint(o.mesh.vertices[:, :2]).convex_hull for o in objs]
        for k in range(1, len(objs)):
            zmin = float(objs[k].mesh.bounds[0, 2])
            if zmin > 1e-6:
                stacked += 1
                assert zmin >= _height_under(objs[:k], feet[k]) - 1e-6
            else:
                touching += 1
                assert min(feet[k].distance(f) for f in feet[:k]) <= 0.0035
                assert all(feet[k].distance(f) > 0 for f, o in zip(feet[:k], objs[:k], strict=True) if o.mesh.bounds[0, 2] < 1e-6)
    assert touching > 0


def test_touching_scene_generates_with_labels(tmp_path: Path) -> None:
    data = generate_dataset(tmp_path, scenes=2, seed=4, size=96, clutter=3, progress=False,
                            recipe=Recipe(placement="touching"))
    assert data["recipe"]["placement"] == "touching"
    assert all(v["grasps"] > 0 for s in data["scene_list"] for v in s["views"])
    assert all(len(s["objects"]) >= 2 for s in data["scene_list"])


def test_cli_levers_are_recorded(tmp_path: Path) -> None:
    from cmacf_viz.cli import app

    out = tmp_path / "set"
    res = CliRunner().invoke(app, ["synth", str(out), "--scenes", "1", "--seed", "3", "--size", "64", "--clutter", "2",
                                   "--quiet", "--label-rule", "jacquard", "--camera", "jacquard", "--placement", "touching"])
    assert res.exit_code == 0, res.output
    doc = json.loads((out / "synth.json").read_text())
    assert doc["recipe"] == {"labels": "jacquard", "camera": "jacquard", "placement": "touching"}
    assert doc["command"].endswith("--label-rule jacquard --camera jacquard --placement touching")
    assert len(JacquardDataset(out)) == 1


def test_lighting_changes_only_the_light(tmp_path: Path, real_stats: ModuleType, shots_dir: Path) -> None:
    """--lighting jacquard draws as the default does, so depth, stereo, mask and labels keep their
    bytes; only RGB.png differs, with softer shadows (the darkest tenth of the ring around the
    objects closer to the table's brightness). Saves the two looks side by side for docs/data.md."""
    plain, soft = tmp_path / "plain", tmp_path / "soft"
    generate_dataset(plain, scenes=4, seed=11, size=160, clutter="1-3", progress=False)
    data = generate_dataset(soft, scenes=4, seed=11, size=160, clutter="1-3", progress=False,
                            recipe=Recipe(lighting="jacquard"))
    assert data["recipe"] == {"labels": "default", "camera": "default", "placement": "apart", "lighting": "jacquard"}
    assert data["command"].endswith("--lighting jacquard") and data["camera"]["lighting"]["shadow_strength"] == 0.5
    rings: dict[str, list[float]] = {"plain": [], "soft": []}
    for scene in sorted(p.name for p in plain.iterdir() if p.is_dir()):
        a, b = _files(plain / scene), _files(soft / scene)
        assert a.keys() == b.keys()
        for name in a:
            assert (a[name] == b[name]) != name.endswith("_RGB.png"), name
    rows = []
    for tag, root in (("plain", plain), ("soft", soft)):
        ds = JacquardDataset(root)
        tiles = []
        for i in range(len(ds)):
            s = ds.load(i)
            assert s.rgb is not None
            rings[tag].append(real_stats.light_stats(s.rgb, np.asarray(s.meta["mask"], bool))["shadow_ring"])
            tiles.append(np.pad(s.rgb, ((2, 2), (2, 2), (0, 0)), constant_values=255))
        rows.append(np.hstack(tiles))
    assert np.median(rings["soft"]) > np.median(rings["plain"]) + 0.1
    # top: today's light; bottom: --lighting jacquard (same scenes, depth and labels)
    cv2.imwrite(str(shots_dir / "synth-lighting.png"), cv2.cvtColor(np.vstack(rows), cv2.COLOR_RGB2BGR))


def test_unknown_lighting_is_refused() -> None:
    with pytest.raises(ValueError, match="unknown lighting 'studio'"):
        Recipe(lighting="studio")
