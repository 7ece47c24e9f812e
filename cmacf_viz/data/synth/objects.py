"""Procedural tabletop objects (and user meshes), posed at rest on the table plane ``z = 0``.

Every family builds a closed trimesh in metres with outward normals; the scene then picks a
resting orientation from trimesh's stable poses (so boxes lie on a face, cylinders stand or
roll, mugs stand or lie on their side), a random yaw, and a non-overlapping place on the table.
Randomness comes only from the ``numpy.random.Generator`` passed in, so a seed fixes the scene.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path

import numpy as np
import shapely
import trimesh
from shapely.affinity import translate as shp_translate
from shapely.geometry import MultiPoint, Polygon, box
from shapely.ops import unary_union

MESH_SUFFIXES = (".obj", ".stl", ".ply")
SIZE_RANGE_M = (0.03, 0.25)  # longest side of an object, realistic tabletop sizes

Builder = Callable[[np.random.Generator, float], trimesh.Trimesh]


@dataclass(slots=True)
class SceneObject:
    """One posed object: ``mesh`` is in the world frame, resting on the table (min z = 0)."""

    mesh: trimesh.Trimesh
    family: str
    name: str
    world_to_local: np.ndarray  # 4x4, for textures that stick to the object when it moves
    appearance: dict[str, object] = field(default_factory=dict)

    @property
    def footprint(self) -> Polygon:
        """Convex hull of the object's shadow on the table, for non-overlapping placement."""
        return MultiPoint(self.mesh.vertices[:, :2]).convex_hull


class MeshFolderError(ValueError):
    """A ``--meshes`` folder that has no readable mesh, naming the folder or the file."""


# -- procedural families ------------------------------------------------------------------------
def _size(rng: np.random.Generator, lo: float, hi: float) -> float:
    """Log-uniform so small and large objects are equally common."""
    return float(np.exp(rng.uniform(np.log(lo), np.log(hi))))


def make_box(rng: np.random.Generator, size: float) -> trimesh.Trimesh:
    ext = np.array([size, size * rng.uniform(0.25, 0.9), size * rng.uniform(0.15, 0.8)])
    ext[1:] = np.clip(ext[1:], 0.012, 0.10)
    return trimesh.creation.box(extents=ext)


def make_cylinder(rng: np.random.Generator, size: float) -> trimesh.Trimesh:
    radius = float(np.clip(size * rng.uniform(0.12, 0.45), 0.008, 0.05))
    height = max(size, 2.2 * radius * rng.uniform(0.4, 1.0))
    return trimesh.creation.cylinder(radius=radius, height=height, sections=40)


def make_sphere(rng: np.random.Generator, size: float) -> trimesh.Trimesh:
    diameter = float(np.clip(size, 0.03, 0.10))
    mesh = trimesh.creation.icosphere(subdivisions=3, radius=diameter / 2)
    mesh.apply_scale([1.0, rng.uniform(0.8, 1.0), rng.uniform(0.75, 1.0)])  # eggs and pebbles too
    return mesh


def make_capsule(rng: np.random.Generator, size: float) -> trimesh.Trimesh:
    radius = float(np.clip(size * rng.uniform(0.1, 0.3), 0.008, 0.04))
    length = max(size - 2 * radius, radius)
    return trimesh.creation.capsule(height=length, radius=radius, count=[24, 12])


def make_torus(rng: np.random.Generator, size: float) -> trimesh.Trimesh:
    major = float(np.clip(size / 2, 0.02, 0.09)) * rng.uniform(0.7, 0.85)
    minor = float(np.clip(major * rng.uniform(0.18, 0.4), 0.005, 0.03))
    return trimesh.creation.torus(major_radius=major, minor_radius=minor, major_sections=28, minor_sections=12)


def make_cone(rng: np.random.Generator, size: float) -> trimesh.Trimesh:
    radius = float(np.clip(size * rng.uniform(0.2, 0.45), 0.012, 0.06))
    return trimesh.creation.cone(radius=radius, height=size * rng.uniform(0.6, 1.0), sections=36)


def _random_polygon(rng: np.random.Generator, size: float) -> Polygon:
    """A star-shaped polygon with 5-11 vertices: irregular but always simple."""
    n = int(rng.integers(5, 12))
    angles = np.sort(rng.uniform(0, 2 * np.pi, n))
    radii = rng.uniform(0.45, 1.0, n) * size / 2
    pts = np.column_stack([radii * np.cos(angles), radii * np.sin(angles)])
    poly = Polygon(pts).buffer(0)
    return poly if poly.area > 0 else box(-size / 4, -size / 4, size / 4, size / 4)


def extrude(poly: Polygon, height: float) -> trimesh.Trimesh:
    """Extrude a polygon (holes allowed) to a closed prism centred on z = 0.

    Triangulated with GEOS's constrained Delaunay (shapely), so no extra triangulation
    engine (earcut/triangle) is needed.
    """
    tris = shapely.constrained_delaunay_triangles(poly)
    coords = np.array([np.asarray(t.exterior.coords)[:3] for t in tris.geoms], dtype=np.float64)
    verts, inverse = np.unique(coords.reshape(-1, 2).round(12), axis=0, return_inverse=True)
    faces = inverse.reshape(-1, 3)
    # constrained Delaunay gives no fixed winding: make every triangle counter-clockwise
    a, b, c = verts[faces[:, 0]], verts[faces[:, 1]], verts[faces[:, 2]]
    cross = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0])
    faces[cross < 0] = faces[cross < 0][:, ::-1]
    mesh = trimesh.creation.extrude_triangulation(verts, faces, height)
    mesh.apply_translation([0.0, 0.0, -height / 2])
    return mesh


def make_polygon(rng: np.random.Generator, size: float) -> trimesh.Trimesh:
    return extrude(_random_polygon(rng, size), float(np.clip(size * rng.uniform(0.1, 0.5), 0.01, 0.08)))


def make_letter(rng: np.random.Generator, size: float) -> trimesh.Trimesh:
    """L, T or U outlines (union of bars): concave shapes with several graspable arms."""
    bar = float(np.clip(size * rng.uniform(0.15, 0.3), 0.01, 0.045))
    s, h = size / 2, bar / 2
    kind = str(rng.choice(["L", "T", "U"]))
    if kind == "L":
        parts = [box(-s, -s, s, -s + bar), box(-s, -s, -s + bar, s * rng.uniform(0.3, 1.0))]
    elif kind == "T":
        parts = [box(-s, s - bar, s, s), box(-h, -s, h, s)]
    else:
        arm = s * rng.uniform(0.4, 1.0)
        parts = [box(-s, -s, s, -s + bar), box(-s, -s, -s + bar, arm), box(s - bar, -s, s, arm)]
    poly = unary_union(parts)
    return extrude(poly, float(np.clip(size * rng.uniform(0.08, 0.3), 0.01, 0.06)))


def make_mug(rng: np.random.Generator, size: float) -> trimesh.Trimesh:
    """Open cup (annulus wall + bottom) with a handle: a thin-walled, concave object."""
    height = float(np.clip(size, 0.05, 0.14))
    radius = float(np.clip(height * rng.uniform(0.3, 0.5), 0.025, 0.055))
    wall = max(0.003, radius * 0.08)
    cup = trimesh.creation.annulus(r_min=radius - wall, r_max=radius, height=height, sections=40)
    bottom = trimesh.creation.cylinder(radius=radius - wall / 2, height=wall * 1.5, sections=40)
    bottom.apply_translation([0, 0, -height / 2 + wall * 0.75])
    reach = radius * rng.uniform(0.45, 0.7)
    outer = box(0, -height * 0.32, reach, height * 0.32)
    inner = box(0, -height * 0.32 + wall * 2.2, reach - wall * 2.2, height * 0.32 - wall * 2.2)
    handle = extrude(outer.difference(inner), wall * 2.5)
    # handle profile lies in x-z: rotate the extrusion (x, y, z) -> (x, z, y) and attach it
    handle.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [1, 0, 0]))
    handle.apply_translation([radius - wall, wall * 1.25, 0.0])
    return trimesh.util.concatenate([cup, bottom, handle])


def make_tool(rng: np.random.Generator, size: float) -> trimesh.Trimesh:
    """A handle plus a head (hammer, spatula, wrench-like): long objects with a grasp sweet spot."""
    length = max(size, 0.08)
    handle_len = length * rng.uniform(0.55, 0.75)
    radius = float(np.clip(length * rng.uniform(0.03, 0.07), 0.006, 0.018))
    handle = trimesh.creation.cylinder(radius=radius, height=handle_len, sections=20)
    handle.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [0, 1, 0]))
    handle.apply_translation([-(length - handle_len) / 2, 0, 0])
    head_len = length - handle_len
    kind = str(rng.choice(["hammer", "spatula", "block"]))
    if kind == "hammer":
        head = trimesh.creation.box(extents=[radius * 3, length * rng.uniform(0.25, 0.4), radius * 2.5])
        head.apply_translation([length / 2 - radius * 1.5, 0, 0])
    elif kind == "spatula":
        head = trimesh.creation.box(extents=[head_len, length * rng.uniform(0.15, 0.3), 0.004])
        head.apply_translation([length / 2 - head_len / 2, 0, -radius + 0.002])
    else:
        head = trimesh.creation.box(extents=[head_len, radius * 3.2, radius * 3.2])
        head.apply_translation([length / 2 - head_len / 2, 0, 0])
    return trimesh.util.concatenate([handle, head])


FAMILIES: dict[str, Builder] = {
    "box": make_box,
    "cylinder": make_cylinder,
    "sphere": make_sphere,
    "capsule": make_capsule,
    "torus": make_torus,
    "cone": make_cone,
    "polygon": make_polygon,
    "letter": make_letter,
    "mug": make_mug,
    "tool": make_tool,
}


# -- user meshes --------------------------------------------------------------------------------
def find_meshes(folder: str | Path) -> list[Path]:
    """Mesh files (.obj/.stl/.ply) under ``folder``, sorted so a seed picks the same ones."""
    root = Path(folder)
    if not root.is_dir():
        raise MeshFolderError(f"{root}: not a folder of meshes")
    files = sorted(p for p in root.rglob("*") if p.suffix.lower() in MESH_SUFFIXES and p.is_file())
    if not files:
        raise MeshFolderError(f"{root}: no {'/'.join(MESH_SUFFIXES)} files")
    return files


def load_user_mesh(path: str | Path) -> trimesh.Trimesh:
    """One user mesh as a single trimesh (scenes are flattened), normals made outward.

    Cached per process (meshes such as YCB's are large); callers get a copy to pose."""
    return _load_cached(str(Path(path).resolve())).copy()


@lru_cache(maxsize=64)
def _load_cached(path: str) -> trimesh.Trimesh:
    p = Path(path)
    try:
        loaded = trimesh.load(p, force="mesh", process=True)
    except Exception as exc:  # trimesh raises many types for bad files
        raise MeshFolderError(f"{p}: cannot read mesh ({exc})") from exc
    if not isinstance(loaded, trimesh.Trimesh) or len(loaded.faces) == 0:
        raise MeshFolderError(f"{p}: no triangles")
    loaded.fix_normals()
    return loaded


# -- posing and placement -------------------------------------------------------------------------
# Round families have many near-equal hull faces, which makes stable-pose search slow; their
# resting orientation is known: ellipsoids and tori lie flat, capsules lie on their side.
CANONICAL_REST = {
    "sphere": np.eye(4),
    "torus": np.eye(4),
    "capsule": trimesh.transformations.rotation_matrix(np.pi / 2, [1, 0, 0]),
}


def _rest_transform(mesh: trimesh.Trimesh, rng: np.random.Generator, family: str = "") -> np.ndarray:
    """A stable resting orientation drawn by its probability, then a random yaw."""
    yaw = trimesh.transformations.rotation_matrix(rng.uniform(0, 2 * np.pi), [0, 0, 1])
    if family in CANONICAL_REST:
        return yaw @ CANONICAL_REST[family]
    try:
        transforms, probs = trimesh.poses.compute_stable_poses(mesh, n_samples=1)
    except Exception:  # degenerate hulls: fall back to the canonical orientation
        transforms, probs = [np.eye(4)], np.ones(1)
    if len(transforms) == 0:
        transforms, probs = [np.eye(4)], np.ones(1)
    probs = np.asarray(probs, dtype=np.float64)
    probs = probs / probs.sum() if probs.sum() > 0 else np.full(len(probs), 1 / len(probs))
    rest = np.asarray(transforms[int(rng.choice(len(probs), p=probs))])
    return yaw @ rest


def make_object(family: str, rng: np.random.Generator, user_meshes: Sequence[Path] = (),
                size_range: tuple[float, float] = SIZE_RANGE_M) -> tuple[trimesh.Trimesh, str]:
    """A canonical (unposed) mesh of ``family`` and its name; ``"user"`` draws from the files.
    ``size_range`` bounds the longest side (the Jacquard camera lever uses larger objects)."""
    size = _size(rng, *size_range)
    if family == "user":
        path = user_meshes[int(rng.integers(len(user_meshes)))]
        mesh = load_user_mesh(path)
        mesh.apply_translation(-mesh.bounds.mean(axis=0))
        mesh.apply_scale(size / max(float(mesh.extents.max()), 1e-9))
        return mesh, path.stem
    mesh = FAMILIES[family](rng, size)
    return mesh, family


def pose_object(mesh: trimesh.Trimesh, rng: np.random.Generator, family: str = "") -> tuple[trimesh.Trimesh, np.ndarray]:
    """Rest ``mesh`` on z = 0 centred at the origin; returns the posed mesh and its transform."""
    transform = _rest_transform(mesh, rng, family)
    posed = mesh.copy()
    posed.apply_transform(transform)
    lo, hi = posed.bounds
    shift = np.eye(4)
    shift[:3, 3] = [-(lo[0] + hi[0]) / 2, -(lo[1] + hi[1]) / 2, -lo[2]]
    posed.apply_transform(shift)
    return posed, shift @ transform


def place_objects(
    families: Sequence[str],
    rng: np.random.Generator,
    user_meshes: Sequence[Path] = (),
    gap: float = 0.01,
    tries: int = 40,
    size_range: tuple[float, float] = SIZE_RANGE_M,
) -> list[SceneObject]:
    """Build, pose and place objects without overlap (footprints at least ``gap`` apart).

    The first object sits near the origin; later ones are placed at random within a disc that
    grows with the number of objects. An object that finds no free place after ``tries`` is
    dropped, so a clutter request of K gives at most K objects. ``size_range``: the longest
    side's range (larger with the Jacquard camera lever, see recipe.py).
    """
    placed: list[SceneObject] = []
    taken: list[Polygon] = []
    radius = 0.04 + 0.06 * np.sqrt(max(len(families) - 1, 0))
    if size_range != SIZE_RANGE_M:  # larger objects need a larger disc (the default stays bit-identical)
        radius *= size_range[1] / SIZE_RANGE_M[1]
    for i, family in enumerate(families):
        mesh, name = make_object(family, rng, user_meshes, size_range)
        posed, transform = pose_object(mesh, rng, family)
        foot = MultiPoint(posed.vertices[:, :2]).convex_hull
        for _ in range(tries):
            if i == 0:
                xy = rng.uniform(-0.02, 0.02, 2)
            else:
                r, a = radius * np.sqrt(rng.uniform(0.2, 1.0)), rng.uniform(0, 2 * np.pi)
                xy = np.array([r * np.cos(a), r * np.sin(a)])
            moved = shp_translate(foot, xoff=float(xy[0]), yoff=float(xy[1]))
            if all(moved.distance(other) >= gap for other in taken):
                break
        else:
            continue
        shift = np.eye(4)
        shift[:3, 3] = [xy[0], xy[1], 0.0]
        posed = posed.copy()
        posed.apply_transform(shift)
        taken.append(moved)
        world_to_local = np.linalg.inv(shift @ transform)
        placed.append(SceneObject(posed, family, name, world_to_local))
    return placed
