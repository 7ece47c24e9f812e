"""Optional levers of the synthetic recipe, each off by default (so existing sets keep their bytes).

Issue 13 asks for synthetic data that transfers to real Jacquard and on which the depth-centre
heuristic stops being a good answer. ``bench/real_stats.py`` on the 13 real Jacquard samples
measured what differs (docs/data.md, "Synthetic data levers"); each lever closes one gap:

* ``labels="jacquard"``: every jaw size of a grasp position shares the position's ``x, y,
  angle, opening`` (Jacquard writes one simulated grasp per jaw size: 98.5 % of its rows are in
  groups of 2-5; ours shared nothing), jaws are exact multiples of the 1 cm step at that
  centre (Jacquard: 1, 2, 3, 4, 6 steps), and the jaw-to-contact clearance is as tight as our
  gripper allows (9-12 mm per side instead of 10-20 mm: the 8 mm fingers sit inside the opening,
  so below ~9 mm rule 4a rejects everything). Jacquard's openings are 1.5-3 jaw steps on thin
  parts (median 2.2), tighter than this gripper model can label; ``labels="jacquard-contact"``
  is the same rule but *writes* the opening as the contact width + 2 mm per side (the rules
  are still checked with the gripper's real opening), which is what Jacquard's openings look like.
* ``camera="jacquard"``: straight down onto a table at 1.5 m (every real sample: table depth
  1.500 m), a 30.6 degree field of view so 1 cm at the object is 1.26 % of the image side (the
  measured jaw step), and objects sized 12-45 cm so they cover the measured share of the image
  (sqrt(mask area) ~ 18 % of the side): large objects grasped at thin parts, as in Jacquard.
* ``lighting="jacquard"``: soft, mostly ambient light. Jacquard's renders have faint shadows
  (the darkest tenth of a 3 %-of-side ring around the object is at 0.84-0.90 of the table's
  brightness; ours at 0.40-0.89, hard shadows from one light). The lever raises the ambient
  share, weakens and widens the cast shadow (a larger light) and keeps the light higher; the
  draws are the same as the default's, so the scenes, depth and labels are the same.
* ``placement="touching"``: clutter objects are pushed against an earlier one (footprints 0-3 mm
  apart, so their depth blobs merge) and some rest on top of an earlier one (occlusion from
  above), instead of 1 cm apart on free table.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass

import numpy as np

from cmacf_viz.core.camera import Intrinsics
from cmacf_viz.data.synth.objects import SceneObject
from cmacf_viz.data.synth.render import DEFAULT_LIGHTING, Camera, Lighting

LABEL_RULES = ("default", "jacquard", "jacquard-contact")
CAMERAS = ("default", "jacquard")
PLACEMENTS = ("apart", "touching")

#: measured on the real samples (bench/real_stats.py): table depth, jaw step / side at ~1.45 m
JACQUARD_TABLE_DEPTH_M = 1.5
JACQUARD_JAW_STEP_FRAC = 0.0126
JACQUARD_GRASP_DEPTH_M = 1.45
#: fx / side such that 1 cm at the grasp depth is the measured step: 1.827, i.e. hfov 30.6 deg
JACQUARD_HFOV_DEG = float(np.rad2deg(2 * np.arctan(0.5 / (JACQUARD_JAW_STEP_FRAC * JACQUARD_GRASP_DEPTH_M / 0.01))))
#: longest object side with the Jacquard camera, so objects cover ~18 % of the side (sqrt area)
JACQUARD_SIZE_RANGE_M = (0.12, 0.45)
#: jaw-to-contact clearance per side with Jacquard-like labels (tightest that rule 4a allows)
JACQUARD_CLEARANCE_M = (0.009, 0.012)
#: ``jacquard-contact``: the written opening is the contact width plus this much per side
JACQUARD_WRITTEN_MARGIN_M = 0.002
#: soft light, matched to the real samples' faint shadows (bench/real_stats.py, "shadow ring")
JACQUARD_LIGHTING = Lighting(elevation_deg=(60.0, 90.0), ambient=(0.5, 0.75), shadow_strength=0.5, shadow_softness=3.0)
#: the ``lighting`` lever's values and the light ranges each renders with
LIGHTINGS = {"default": DEFAULT_LIGHTING, "jacquard": JACQUARD_LIGHTING}
#: share of touching clutter objects that rest on top of an earlier object instead of beside it
STACK_PROBABILITY = 0.3
TOUCH_GAP_M = (0.0, 0.003)


@dataclass(frozen=True, slots=True)
class Recipe:
    """Which levers are on. The default is today's recipe, bit for bit."""

    labels: str = "default"
    camera: str = "default"
    placement: str = "apart"
    lighting: str = "default"

    def __post_init__(self) -> None:
        for value, allowed, what in ((self.labels, LABEL_RULES, "label rule"), (self.camera, CAMERAS, "camera"),
                                     (self.placement, PLACEMENTS, "placement"), (self.lighting, LIGHTINGS, "lighting")):
            if value not in allowed:
                raise ValueError(f"unknown {what} {value!r}; choose from {', '.join(allowed)}")

    @property
    def is_default(self) -> bool:
        return self == Recipe()

    @property
    def light(self) -> Lighting:
        """The light ranges this recipe renders with."""
        return LIGHTINGS[self.lighting]

    def to_dict(self) -> dict[str, str]:
        """The levers, for synth.json; ``lighting`` only when on, so older recipe sets keep their bytes."""
        data = asdict(self)
        if self.lighting == "default":
            del data["lighting"]
        return data

    def cli(self) -> str:
        """The options that reproduce this recipe (empty for the default)."""
        parts = []
        if self.labels != "default":
            parts.append(f"--label-rule {self.labels}")
        if self.camera != "default":
            parts.append(f"--camera {self.camera}")
        if self.placement != "apart":
            parts.append(f"--placement {self.placement}")
        if self.lighting != "default":
            parts.append(f"--lighting {self.lighting}")
        return " ".join(parts)


def make_jacquard_camera(rng: np.random.Generator, size: int, objects: Sequence[SceneObject]) -> Camera:
    """Straight down onto the table from ``JACQUARD_TABLE_DEPTH_M`` (the real samples' table is
    at 1.500 m in every pixel: no tilt), ``JACQUARD_HFOV_DEG``, aimed near the objects' centre,
    random roll."""
    lo = np.min([o.mesh.bounds[0] for o in objects], axis=0) if objects else np.full(3, -0.05)
    hi = np.max([o.mesh.bounds[1] for o in objects], axis=0) if objects else np.full(3, 0.05)
    target = np.array([(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, 0.0]) + np.append(rng.normal(0, 0.01, 2), 0)
    position = target + np.array([0.0, 0.0, JACQUARD_TABLE_DEPTH_M])
    roll = rng.uniform(0, 2 * np.pi)
    right = np.array([np.cos(roll), np.sin(roll), 0.0])
    forward = np.array([0.0, 0.0, -1.0])
    down = np.cross(forward, right)
    return Camera(Intrinsics.default_for(size, size, hfov_deg=JACQUARD_HFOV_DEG), np.column_stack([right, down, forward]),
                  position)


__all__ = ["CAMERAS", "JACQUARD_CLEARANCE_M", "JACQUARD_HFOV_DEG", "JACQUARD_LIGHTING", "JACQUARD_SIZE_RANGE_M", "JACQUARD_TABLE_DEPTH_M",
           "JACQUARD_WRITTEN_MARGIN_M", "LABEL_RULES", "LIGHTINGS", "PLACEMENTS", "Recipe", "make_jacquard_camera"]
