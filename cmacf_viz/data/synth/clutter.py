"""Touching and stacked clutter (``placement="touching"``): objects whose depth blobs merge.

Objects placed 1 cm apart on free table (the default) make every object a separate blob in the
depth image, which is what lets the depth-centre heuristic (one grasp at each blob's centroid)
score 86 %. Here each clutter object after the first is either pushed against an earlier one
(convex footprints 0-3 mm apart) or, with ``STACK_PROBABILITY``, rests on top of an earlier one
at the highest point under its own footprint (so it occludes part of it from the camera).
There is no physics: a stacked object keeps its stable pose and may overhang; it never
intersects anything, since everything under its footprint lies below its lowest point.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from shapely.affinity import translate as shp_translate
from shapely.geometry import MultiPoint, Point, Polygon
from shapely.ops import unary_union

from cmacf_viz.data.synth.objects import SIZE_RANGE_M, SceneObject, make_object, pose_object
from cmacf_viz.data.synth.recipe import STACK_PROBABILITY, TOUCH_GAP_M


def _height_under(objects: Sequence[SceneObject], foot: Polygon, step: float = 0.004) -> float:
    """Highest object surface under ``foot`` (0 = bare table), from vertical rays on a grid."""
    if not objects:
        return 0.0
    import open3d as o3d

    o3c: Any = o3d.core  # open3d's stubs do not accept numpy arrays
    scene = o3d.t.geometry.RaycastingScene()
    for o in objects:
        scene.add_triangles(o3c.Tensor(np.ascontiguousarray(o.mesh.vertices, np.float32)),
                            o3c.Tensor(np.ascontiguousarray(o.mesh.faces, np.uint32)))
    x0, y0, x1, y1 = foot.bounds
    xs, ys = np.meshgrid(np.arange(x0, x1 + step, step), np.arange(y0, y1 + step, step))
    pts = np.column_stack([xs.ravel(), ys.ravel()])
    inside = np.array([foot.contains(Point(p)) for p in pts]) if len(pts) < 4000 else np.ones(len(pts), bool)
    pts = np.vstack([pts[inside], np.asarray(foot.exterior.coords)[:, :2]])
    rays = np.column_stack([pts, np.full(len(pts), 2.0), np.zeros((len(pts), 2)), -np.ones(len(pts))])
    t = scene.cast_rays(o3c.Tensor(rays.astype(np.float32)))["t_hit"].numpy()
    hit = np.isfinite(t)
    return float((2.0 - t[hit]).max()) if hit.any() else 0.0


def _touching_offset(foot: Polygon, anchor: Polygon, taken: Polygon, rng: np.random.Generator,
                     tries: int = 12) -> np.ndarray | None:
    """An ``xy`` offset that puts ``foot`` 0-3 mm from ``taken`` on the side of ``anchor`` in a
    random direction (bisection along the direction from the anchor's centre)."""
    c = np.array(anchor.centroid.coords[0])
    reach = 2.0 * (np.ptp(np.asarray(foot.exterior.coords), axis=0).max() + np.ptp(np.asarray(anchor.exterior.coords), axis=0).max())
    for _ in range(tries):
        a = rng.uniform(0, 2 * np.pi)
        u = np.array([np.cos(a), np.sin(a)])
        gap = rng.uniform(*TOUCH_GAP_M) + 5e-4  # never exactly 0: convex hulls, not the meshes, touch
        lo, hi = 0.0, reach

        def dist(t: float, u: np.ndarray = u) -> float:
            p = c + t * u
            return float(shp_translate(foot, xoff=float(p[0]), yoff=float(p[1])).distance(taken))

        if dist(hi) < gap:
            continue
        for _ in range(24):
            mid = (lo + hi) / 2
            if dist(mid) < gap:
                lo = mid
            else:
                hi = mid
        d = dist(hi)
        if gap * 0.5 <= d <= gap + 2e-3:
            return c + hi * u
    return None


def place_touching(families: Sequence[str], rng: np.random.Generator, user_meshes: Sequence[Path] = (),
                   size_range: tuple[float, float] = SIZE_RANGE_M) -> list[SceneObject]:
    """Like :func:`objects.place_objects`, but every object after the first touches or rests on
    an earlier one. An object that finds no place is dropped (a request of K gives at most K)."""
    placed: list[SceneObject] = []
    feet: list[Polygon] = []
    for i, family in enumerate(families):
        mesh, name = make_object(family, rng, user_meshes, size_range)
        posed, transform = pose_object(mesh, rng, family)
        foot = MultiPoint(posed.vertices[:, :2]).convex_hull
        lift = 0.0
        if i == 0:
            xy = rng.uniform(-0.02, 0.02, 2)
        else:
            anchor_i = int(rng.integers(len(placed)))
            if rng.random() < STACK_PROBABILITY:
                # on top: centre over a random point of the anchor's footprint
                a = feet[anchor_i]
                x0, y0, x1, y1 = a.bounds
                xy = np.array([rng.uniform(x0, x1), rng.uniform(y0, y1)])
                if not a.contains(Point(xy)):
                    xy = np.array(a.centroid.coords[0])
                moved = shp_translate(foot, xoff=float(xy[0]), yoff=float(xy[1]))
                lift = _height_under(placed, moved) + 1e-4
            else:
                found = _touching_offset(foot, feet[anchor_i], unary_union(feet), rng)
                if found is None:
                    continue
                xy = found
        shift = np.eye(4)
        shift[:3, 3] = [xy[0], xy[1], lift]
        posed = posed.copy()
        posed.apply_transform(shift)
        feet.append(shp_translate(foot, xoff=float(xy[0]), yoff=float(xy[1])))
        placed.append(SceneObject(posed, family, name, np.linalg.inv(shift @ transform)))
    return placed

