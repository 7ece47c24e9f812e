"""The 3D panel: depth deprojected to a point cloud and grasps as parallel-jaw grippers.

Points and grippers are computed in the camera frame (OpenCV: x right, y down, z forward,
metres) and then placed into the cloud panel by one similarity transform
:class:`CloudPlacement` (``p_world = t + s * p_camera``), so the cloud lines up with the 2D panels
when seen from the default top-down camera and can be orbited like any 3D scene.

A grasp ``(x, y, angle, opening, jaw)`` becomes a gripper whose centre is the deprojected pixel at
the (robust) depth under its centre, whose approach runs along the camera axis (+z), whose jaw
travel is ``(cos a, -sin a, 0)`` and whose opening is converted to metres with
:func:`~cmacf_viz.core.camera.pixels_to_metres` at that depth.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from cmacf_viz.app.layout import ImagePlane
from cmacf_viz.core.camera import Intrinsics, deproject, pixels_to_metres
from cmacf_viz.core.grasp import as_grasp_array

#: Points streamed per cloud: software-rendered browsers (no GPU) slow down well before this.
MAX_CLOUD_POINTS = 20_000


def cloud_stride(height: int, width: int, max_points: int = MAX_CLOUD_POINTS) -> int:
    """Row/column stride that keeps a deprojected cloud under ``max_points`` (transport cost)."""
    return max(1, int(np.ceil(np.sqrt(height * width / max_points))))


def depth_at(depth: npt.NDArray[np.float32], xy: npt.ArrayLike, radius: int = 3) -> npt.NDArray[np.float64]:
    """Median valid depth in a ``(2 radius + 1)``-pixel square around each ``(x, y)``; NaN where
    the window holds no valid depth (missing data or outside the image)."""
    d = np.asarray(depth)  # windows are cast below: a float64 copy of 1024² per call cost 4 ms
    pts = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    out = np.full(len(pts), np.nan)
    h, w = d.shape
    for i, (x, y) in enumerate(pts):
        if not (np.isfinite(x) and np.isfinite(y)):
            continue
        c, r = int(round(x)), int(round(y))
        win = d[max(0, r - radius):min(h, r + radius + 1), max(0, c - radius):min(w, c + radius + 1)].astype(np.float64)
        ok = win[np.isfinite(win) & (win > 0)]
        if ok.size:
            out[i] = float(np.median(ok))
    return out


@dataclass(frozen=True, slots=True)
class GripperPoses:
    """Grasps lifted to 3D: centres ``(N, 3)`` in the camera frame, jaw axes ``(N, 3)``, opening
    and jaw size in metres, and which centres had no depth (their depth was filled in)."""

    centres: npt.NDArray[np.float64]
    axes: npt.NDArray[np.float64]
    opening_m: npt.NDArray[np.float64]
    jaw_m: npt.NDArray[np.float64]
    depth_filled: npt.NDArray[np.bool_]


def grasp_poses(grasps: npt.ArrayLike, depth: npt.NDArray[np.float32], K: Intrinsics,
                fill: float | None = None) -> GripperPoses:
    """3D poses for grasps in image pixels (see the module docstring). ``fill`` is the depth
    for centres with none under them (default: the image's median valid depth; pass it when
    drawing several sets of grippers on one sample, a 1024² median costs ~15 ms each time)."""
    g = as_grasp_array(grasps)
    g = g[np.all(np.isfinite(g), axis=1)]
    z = depth_at(depth, g[:, :2])
    if fill is None:
        valid = np.asarray(depth)
        valid = valid[np.isfinite(valid) & (valid > 0)]
        fill = float(np.median(valid)) if valid.size else 1.0
    missing = ~np.isfinite(z)
    z = np.where(missing, fill, z)
    x = (g[:, 0] - K.cx) * z / K.fx
    y = (g[:, 1] - K.cy) * z / K.fy
    axes = np.stack([np.cos(g[:, 2]), -np.sin(g[:, 2]), np.zeros(len(g))], axis=1)
    return GripperPoses(np.stack([x, y, z], axis=1), axes, pixels_to_metres(g[:, 3], z, K),
                        pixels_to_metres(g[:, 4], z, K), missing)


def gripper_segments(poses: GripperPoses, finger_length: float | None = None) -> npt.NDArray[np.float64]:
    """Each pose as 7 line segments ``(7 N, 2, 3)`` in the camera frame: two fingers, the palm
    across them, the wrist stem back towards the camera, and the two jaw plates across the
    finger tips (their length is the jaw size). Fingers reach half their length past the centre."""
    n = len(poses.centres)
    if n == 0:
        return np.zeros((0, 2, 3))
    c, a = poses.centres, poses.axes
    half_o = (poses.opening_m / 2)[:, None]
    length = (np.full(n, finger_length) if finger_length is not None
              else np.clip(poses.opening_m * 0.8, 0.01, 0.08))[:, None]
    half_j = (poses.jaw_m / 2)[:, None]
    approach = np.array([0.0, 0.0, 1.0])
    across = np.cross(approach, a)  # in the image plane, perpendicular to the jaw travel
    tip = c + approach * length / 2
    base = c - approach * length / 2
    segs = [
        (base - a * half_o, tip - a * half_o),  # finger 1
        (base + a * half_o, tip + a * half_o),  # finger 2
        (base - a * half_o, base + a * half_o),  # palm
        (base, base - approach * length),  # wrist stem
        (tip - a * half_o - across * half_j, tip - a * half_o + across * half_j),  # plate 1
        (tip + a * half_o - across * half_j, tip + a * half_o + across * half_j),  # plate 2
        (c - a * half_o, c + a * half_o),  # closing line through the grasp centre
    ]
    return np.stack([np.stack(s, axis=1) for s in segs], axis=1).reshape(-1, 2, 3)


SEGMENTS_PER_GRIPPER = 7


@dataclass(frozen=True, slots=True)
class CloudPlacement:
    """``p_world = offset + scale * p_camera``: puts camera-frame metres into the cloud panel so
    the image region at the reference depth fills the panel width."""

    offset: npt.NDArray[np.float64]
    scale: float
    z_scale: float = 1.0  # < 1: depth squashed towards z_plane (the 2D mode, see flattened)
    z_plane: float = 0.0

    def apply(self, p_camera: npt.ArrayLike) -> npt.NDArray[np.float64]:
        p = self.offset + self.scale * np.asarray(p_camera, dtype=np.float64)
        if self.z_scale != 1.0:
            p[..., 2] = self.z_plane + (p[..., 2] - self.z_plane) * self.z_scale
        return p

    def flattened(self, z_scale: float, z_plane: float = 0.0) -> CloudPlacement:
        """The same placement with depth squashed by ``z_scale`` towards the panel plane: seen
        in perspective from above, a point behind the plane drifts towards the camera axis (out
        of its panel, for a panel away from the axis); a nearly flat cloud does not."""
        return CloudPlacement(self.offset, self.scale, z_scale, z_plane)


def place_cloud(plane: ImagePlane, K: Intrinsics, z_ref: float) -> CloudPlacement:
    """The placement for a cloud from camera ``K`` whose depth ``z_ref`` lands on the panel."""
    width_m = K.width * z_ref / K.fx
    s = plane.width / width_m
    p_centre = np.array([(K.width / 2 - 0.5 - K.cx) * z_ref / K.fx,
                         (K.height / 2 - 0.5 - K.cy) * z_ref / K.fy, z_ref])
    return CloudPlacement(np.asarray(plane.centre, dtype=np.float64) - s * p_centre, float(s))


def fit_cloud(plane: ImagePlane, K: Intrinsics, cloud: Cloud, margin: float = 0.94) -> CloudPlacement:
    """:func:`place_cloud`, shrunk and recentred so that every point's ``(x, y)`` lies inside
    the panel (``margin`` of its width and height).

    At the reference depth the image region fills the panel, but a point behind it (a Cornell
    table, a far floor) deprojects wider than the image: with the plain placement a 640 x 480
    cloud spilled over the next panel. The fit is one more similarity about the panel centre,
    so the cloud keeps its shape and the grippers (placed with the same transform) stay on it."""
    placement = place_cloud(plane, K, cloud.z_ref)
    if len(cloud.points) == 0:
        return placement
    xy = placement.apply(cloud.points)[:, :2]
    lo, hi = xy.min(axis=0), xy.max(axis=0)
    ext = np.maximum(hi - lo, 1e-12)
    f = float(min(1.0, margin * plane.width / ext[0], margin * plane.height / ext[1]))
    centre = np.asarray(plane.centre, dtype=np.float64)
    bbox_centre = np.array([(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, centre[2]])
    return CloudPlacement(centre + f * (placement.offset - bbox_centre), placement.scale * f)


@dataclass(frozen=True, slots=True)
class Cloud:
    """A deprojected cloud: camera-frame points, their flat pixel indices, reference depth."""

    points: npt.NDArray[np.float32]
    pixels: npt.NDArray[np.intp]
    z_ref: float


def make_cloud(depth: npt.NDArray[np.float32], K: Intrinsics, max_points: int = MAX_CLOUD_POINTS) -> Cloud:
    """Deproject ``depth`` with a stride that keeps the cloud small enough to stream."""
    h, w = depth.shape
    pts, flat = deproject(depth, K, stride=cloud_stride(h, w, max_points))
    z_ref = float(np.median(pts[:, 2])) if len(pts) else 1.0
    return Cloud(pts, flat, z_ref)
