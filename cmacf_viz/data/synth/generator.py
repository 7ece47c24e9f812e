"""Write synthetic Jacquard-format datasets: one object-hash folder per scene, ``synth.json`` at
the root describing how the set was made (so model cards can cite it).

Scene ``i`` of seed ``s`` depends only on ``(s, i)`` (numpy ``SeedSequence([s, i, ...])``), so
any subset, any worker count and any re-run produce the same bytes.
"""

from __future__ import annotations

import hashlib
import json
import os
import time
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass
from multiprocessing import get_context
from pathlib import Path

import numpy as np

from cmacf_viz.data.jacquard import write_jacquard_scene
from cmacf_viz.data.synth.clutter import place_touching
from cmacf_viz.data.synth.grasps import GripperModel, label_view
from cmacf_viz.data.synth.objects import FAMILIES, SIZE_RANGE_M, find_meshes, place_objects
from cmacf_viz.data.synth.recipe import (
    JACQUARD_CLEARANCE_M,
    JACQUARD_HFOV_DEG,
    JACQUARD_SIZE_RANGE_M,
    JACQUARD_TABLE_DEPTH_M,
    JACQUARD_WRITTEN_MARGIN_M,
    Recipe,
    make_jacquard_camera,
)
from cmacf_viz.data.synth.render import (
    CAMERA_HEIGHT_RANGE_M,
    HFOV_DEG,
    MAX_TILT_DEG,
    STEREO_BASELINE_RANGE_M,
    RayScene,
    make_camera,
    render_view,
)

GENERATOR_VERSION = "1.0.0"
MANIFEST = "synth.json"
MAX_ATTEMPTS = 32  # a scene whose objects admit no grasp is redrawn (sub-seed), as many times


@dataclass(frozen=True, slots=True)
class SynthConfig:
    """Everything that decides the bytes of a generated set."""

    seed: int
    size: int = 1024
    clutter: int = 1  # objects per scene; with clutter_min < clutter, drawn per scene in that range
    views: int = 1
    families: tuple[str, ...] = tuple(FAMILIES)
    meshes: str | None = None
    clutter_min: int | None = None
    recipe: Recipe = Recipe()  # the optional levers (recipe.py); the default is the original recipe

    @property
    def clutter_label(self) -> int | str:
        lo = self.clutter if self.clutter_min is None else self.clutter_min
        return self.clutter if lo == self.clutter else f"{lo}-{self.clutter}"


def scene_hash(seed: int, index: int) -> str:
    """A 32-hex-digit, Jacquard-looking object hash that is a pure function of seed and index."""
    return hashlib.md5(f"cmacf-viz-synth:{seed}:{index}".encode()).hexdigest()


def resolve_families(families: Sequence[str] | None, meshes: str | Path | None) -> tuple[str, ...]:
    """Default: all procedural families, or only the user's meshes when ``meshes`` is given."""
    if families is None or len(families) == 0:
        return ("user",) if meshes else tuple(FAMILIES)
    unknown = [f for f in families if f not in FAMILIES and f != "user"]
    if unknown:
        raise ValueError(f"unknown families {unknown}; choose from {sorted(FAMILIES)} or 'user'")
    if "user" in families and not meshes:
        raise ValueError("family 'user' needs a folder of meshes (--meshes DIR)")
    return tuple(families)


def _scene_families(cfg: SynthConfig, index: int, rng: np.random.Generator) -> list[str]:
    """The first object cycles through the families (every family shows up in small sets);
    the clutter objects are drawn at random."""
    fams = list(cfg.families)
    first = fams[index % len(fams)]
    lo = cfg.clutter if cfg.clutter_min is None else cfg.clutter_min
    n = int(rng.integers(lo, cfg.clutter + 1)) if lo < cfg.clutter else cfg.clutter
    return [first] + [fams[int(rng.integers(len(fams)))] for _ in range(max(n, 1) - 1)]


def recipe_gripper(recipe: Recipe) -> GripperModel:
    """The label parameters a recipe uses (tight clearance with the Jacquard label rule)."""
    return GripperModel(clearance=JACQUARD_CLEARANCE_M) if recipe.labels.startswith("jacquard") else GripperModel()


def generate_scene(out: str | Path, cfg: SynthConfig, index: int, gripper: GripperModel | None = None) -> dict[str, object]:
    """Generate and write scene ``index``; returns its manifest entry."""
    user = find_meshes(cfg.meshes) if cfg.meshes else []
    rec = cfg.recipe
    gripper = gripper or recipe_gripper(rec)
    size_range = JACQUARD_SIZE_RANGE_M if rec.camera == "jacquard" else SIZE_RANGE_M
    camera_fn = make_jacquard_camera if rec.camera == "jacquard" else make_camera
    obj_hash = scene_hash(cfg.seed, index)
    for attempt in range(MAX_ATTEMPTS):
        rng = np.random.default_rng(np.random.SeedSequence([cfg.seed, index, attempt]))
        fams = _scene_families(cfg, index, rng)
        if rec.placement == "touching":
            objects = place_touching(fams, rng, user, size_range)
        else:
            objects = place_objects(fams, rng, user, size_range=size_range)
        scene = RayScene(objects)
        rendered = []
        for view in range(cfg.views):
            vrng = np.random.default_rng(np.random.SeedSequence([cfg.seed, index, attempt, view + 1]))
            camera = camera_fn(vrng, cfg.size, objects)
            rv = render_view(objects, camera, vrng, scene, rec.light)
            labels = label_view(rv, objects, scene, vrng, gripper, shared_geometry=rec.labels.startswith("jacquard"),
                                written_margin=JACQUARD_WRITTEN_MARGIN_M if rec.labels == "jacquard-contact" else None)
            rendered.append((rv, labels))
        if all(len(lab.grasps) for _, lab in rendered):
            break
    else:
        raise RuntimeError(f"scene {index} (seed {cfg.seed}): no graspable draw in {MAX_ATTEMPTS} attempts")
    views = []
    for view, (rv, labels) in enumerate(rendered):
        write_jacquard_scene(out, obj_hash, view, rgb=rv.rgb, perfect_depth=rv.depth, stereo_depth=rv.stereo_depth,
                             mask=rv.mask, grasps=labels.grasps)
        views.append({"view": view, "grasps": int(len(labels.grasps)),
                      "centres": int(len(np.unique(np.round(labels.grasps[:, :2], 3), axis=0))),
                      "camera_height_m": round(float(rv.camera.position[2]), 4),
                      "stereo_invalid_fraction": round(float(rv.meta["stereo"]["invalid_fraction"]), 5),  # type: ignore[index]
                      "table_style": rv.meta["table_style"], "object_styles": rv.meta["object_styles"],
                      "camera": rv.camera.to_dict(), "label_stats": labels.stats})
    return {"index": index, "hash": obj_hash, "attempt": attempt,
            "objects": [{"family": o.family, "name": o.name,
                         "extents_m": [round(float(e), 4) for e in o.mesh.extents]} for o in objects],
            "views": views}


def _worker(args: tuple[str, SynthConfig, int]) -> dict[str, object]:
    out, cfg, index = args
    return generate_scene(out, cfg, index)


def manifest(cfg: SynthConfig, scenes: list[dict[str, object]], gripper: GripperModel) -> dict[str, object]:
    """The ``synth.json`` content: config, camera and label models, per-scene summary."""
    counts = np.array([v["grasps"] for s in scenes for v in s["views"]])  # type: ignore[attr-defined]
    camera: dict[str, object] = {"hfov_deg": HFOV_DEG, "height_range_m": list(CAMERA_HEIGHT_RANGE_M),
                                 "max_tilt_deg": MAX_TILT_DEG}
    if cfg.recipe.camera == "jacquard":
        camera = {"hfov_deg": round(JACQUARD_HFOV_DEG, 4), "table_depth_m": JACQUARD_TABLE_DEPTH_M, "max_tilt_deg": 0.0,
                  "object_size_range_m": list(JACQUARD_SIZE_RANGE_M)}
    if cfg.recipe.lighting != "default":
        camera["lighting"] = asdict(cfg.recipe.light)
    data: dict[str, object] = {
        "generator": "cmacf_viz.data.synth",
        "version": GENERATOR_VERSION,
        "seed": cfg.seed,
        "scenes": len(scenes),
        "views": cfg.views,
        "size": cfg.size,
        "clutter": cfg.clutter_label,
        "families": list(cfg.families),
        "meshes": cfg.meshes,
        "command": (f"cmacf-viz synth OUT --scenes {len(scenes)} --seed {cfg.seed} --size {cfg.size} "
                    f"--clutter {cfg.clutter_label}" + (f" --views {cfg.views}" if cfg.views > 1 else "")
                    + (f" --meshes {cfg.meshes}" if cfg.meshes else "")
                    + (f" --families {','.join(cfg.families)}" if cfg.families != resolve_families(None, cfg.meshes) else "")
                    + (f" {cfg.recipe.cli()}" if not cfg.recipe.is_default else "")),
        "camera": {**camera, "stereo_baseline_range_m": list(STEREO_BASELINE_RANGE_M),
                   "depth": "perfect_depth: camera z in metres; stereo_depth: -1 where invalid"},
        "gripper": gripper.to_dict(),
        "grasps_per_view": {"mean": round(float(counts.mean()), 2) if len(counts) else 0,
                            "min": int(counts.min()) if len(counts) else 0,
                            "max": int(counts.max()) if len(counts) else 0},
        "scene_list": scenes,
    }
    if not cfg.recipe.is_default:  # only then, so a default set's synth.json keeps its bytes
        data = {**{k: v for k, v in data.items() if k != "scene_list"}, "recipe": cfg.recipe.to_dict(),
                "scene_list": scenes}
    return data


def parse_clutter(clutter: int | str | tuple[int, int]) -> tuple[int, int]:
    """``3`` -> (3, 3); ``"1-3"`` or ``(1, 3)`` -> a per-scene range."""
    if isinstance(clutter, tuple):
        lo, hi = clutter
    elif isinstance(clutter, str) and "-" in clutter:
        a, b = clutter.split("-", 1)
        lo, hi = int(a), int(b)
    else:
        lo = hi = int(clutter)
    if not 1 <= lo <= hi:
        raise ValueError(f"clutter must be K or LO-HI with 1 <= LO <= HI, got {clutter!r}")
    return int(lo), int(hi)


def generate_dataset(out: str | Path, scenes: int, seed: int, size: int = 1024, clutter: int | str | tuple[int, int] = 1,
                     meshes: str | Path | None = None, workers: int = 1, views: int = 1,
                     families: Sequence[str] | None = None, progress: bool = True,
                     on_scene: Callable[[dict[str, object]], None] | None = None,
                     recipe: Recipe | None = None) -> dict[str, object]:
    """Write ``scenes`` Jacquard scenes under ``out`` and ``out/synth.json``; returns the manifest.

    ``workers > 1`` uses that many processes (spawned, so no open3d state is forked); the
    output is identical to a single-process run. ``recipe`` turns on the levers of recipe.py
    (default: none, the original recipe).
    """
    lo, hi = parse_clutter(clutter)
    if scenes < 1 or size < 32 or views < 1 or workers < 1:
        raise ValueError("scenes, views and workers must be >= 1 and size >= 32")
    if meshes is not None:
        find_meshes(meshes)  # fail early, naming the folder
    cfg = SynthConfig(int(seed), int(size), hi, int(views), resolve_families(families, meshes),
                      str(meshes) if meshes is not None else None, lo if lo < hi else None, recipe or Recipe())
    root = Path(out)
    root.mkdir(parents=True, exist_ok=True)
    jobs = [(str(root), cfg, i) for i in range(scenes)]
    t0 = time.perf_counter()
    results: list[dict[str, object]] = []
    from tqdm.auto import tqdm

    bar = tqdm(total=scenes, desc="synth", unit="scene", disable=not progress)
    it: Iterable[dict[str, object]]
    if workers == 1:
        it = map(_worker, jobs)
        pool = None
    else:
        pool = ProcessPoolExecutor(max_workers=workers, mp_context=get_context("spawn"))
        it = pool.map(_worker, jobs)
    try:
        for entry in it:
            results.append(entry)
            if on_scene is not None:
                on_scene(entry)
            bar.update(1)
    finally:
        bar.close()
        if pool is not None:
            pool.shutdown()
    gm = recipe_gripper(cfg.recipe)
    data = manifest(cfg, results, gm)
    tmp = root / f".tmp-{MANIFEST}"
    tmp.write_text(json.dumps(data, indent=1) + "\n")
    os.replace(tmp, root / MANIFEST)
    data["elapsed_s"] = time.perf_counter() - t0  # returned to the caller only: the file stays reproducible
    return data
