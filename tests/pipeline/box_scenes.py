"""Tiny Jacquard-format datasets for pipeline tests and benches, written with the real writer."""

from __future__ import annotations

from pathlib import Path

import numpy as np


def make_box_scenes(root: Path, n: int = 8, size: int = 96, seed: int = 0, objects: int = 4,
                    stereo: bool = False) -> Path:
    """``n`` scenes of one raised box each on a table plane; grasps close across the box's short
    side (a learnable, unambiguous target). ``objects`` distinct object hashes (for object splits).
    ``stereo``: also a ``stereo_depth.tiff``, 2 cm deeper with a tenth of its pixels missing."""
    import cv2

    from cmacf_viz.data.jacquard import write_jacquard_scene

    rng = np.random.default_rng(seed)
    for k in range(n):
        cx, cy = size / 2 + rng.uniform(-6, 6, size=2)
        length, width = rng.uniform(0.35, 0.5) * size, rng.uniform(0.12, 0.18) * size
        theta = rng.uniform(-90, 90)  # box long axis, degrees clockwise on screen (cv2 convention)
        box = cv2.boxPoints(((cx, cy), (length, width), theta)).astype(np.float32)
        mask = np.zeros((size, size), np.uint8)
        cv2.fillPoly(mask, [np.round(box).astype(np.int32)], 1)
        depth = np.full((size, size), 1.0, np.float32)
        depth[mask > 0] = 0.92
        rgb = np.full((size, size, 3), 90, np.uint8)
        rgb[mask > 0] = rng.integers(120, 255, size=3)
        # jaw axis across the box: the long axis turned a quarter; our angle is CCW on screen
        axis = -np.deg2rad(theta) + np.pi / 2
        along = np.array([np.cos(np.deg2rad(theta)), np.sin(np.deg2rad(theta))])
        grasps = [[cx + t * along[0], cy + t * along[1], (axis + np.pi / 2) % np.pi - np.pi / 2,
                   width * 1.6, width * 0.8] for t in np.linspace(-0.3, 0.3, 5) * length]
        stereo_depth = None
        if stereo:
            holes = np.random.default_rng([seed, k, 1]).random((size, size)) < 0.1
            stereo_depth = np.where(holes, np.nan, depth + 0.02).astype(np.float32)
        write_jacquard_scene(root, f"obj{k % objects:02d}", k, rgb=rgb, perfect_depth=depth,
                             stereo_depth=stereo_depth, mask=mask > 0, grasps=np.array(grasps))
    return root
