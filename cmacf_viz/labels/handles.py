"""Geometry of the editor's drag handles and keyboard edits, in image pixels (pure numpy).

Handles of one rectangle (``HANDLES`` order):

* ``centre``: moves the rectangle;
* ``end0`` / ``end1``: the two jaw ends (``centre -/+ axis * opening / 2``); dragging one keeps
  the other fixed, so it changes centre, opening and angle together;
* ``jaw``: the middle of a long side (``centre + normal * jaw / 2``): sets the jaw size;
* ``rotate``: a knob beyond ``end1``: turns the rectangle about its centre.

Drags are relative (``start grasp + pointer delta``) so grabbing a handle off-centre does not
make it jump. ``snap`` rounds the angle to :data:`SNAP_DEG` degrees (the Shift modifier).
Axis direction of angle ``a`` in image coordinates (y down) is ``(cos a, -sin a)``.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from cmacf_viz.core.grasp import wrap_angle

HANDLES = ("centre", "end0", "end1", "jaw", "rotate")
SNAP_DEG = 15.0
MIN_SIZE = 1.0
ROTATE_MARGIN = (10.0, 0.25)  # knob beyond end1: max(pixels, fraction of opening)

Grasp5 = npt.NDArray[np.float64]


def _g(grasp: npt.ArrayLike) -> Grasp5:
    g = np.asarray(grasp, dtype=np.float64).reshape(-1)[:5].copy()
    if g.shape != (5,):
        raise ValueError(f"a grasp has 5 values, got {g.shape}")
    return g


def axis(angle: float) -> npt.NDArray[np.float64]:
    return np.array([math.cos(angle), -math.sin(angle)])


def normal(angle: float) -> npt.NDArray[np.float64]:
    return np.array([math.sin(angle), math.cos(angle)])


def angle_of(direction: npt.ArrayLike) -> float:
    """Grasp angle of an image-space direction (wrapped to ``[-pi/2, pi/2)``)."""
    d = np.asarray(direction, dtype=np.float64)
    return float(wrap_angle(math.atan2(-d[1], d[0])))


def snap_angle(angle: float, step_deg: float = SNAP_DEG) -> float:
    step = math.radians(step_deg)
    return float(wrap_angle(round(angle / step) * step))


def handle_points(grasp: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """``(5, 2)`` pixel positions of the handles, in :data:`HANDLES` order."""
    x, y, a, o, j = _g(grasp)
    c = np.array([x, y])
    ax, nm = axis(a), normal(a)
    margin = max(ROTATE_MARGIN[0], ROTATE_MARGIN[1] * o)
    return np.stack([c, c - ax * o / 2, c + ax * o / 2, c + nm * j / 2, c + ax * (o / 2 + margin)])


def drag(grasp: npt.ArrayLike, handle: str, start_uv: npt.ArrayLike, uv: npt.ArrayLike,
         snap: bool = False) -> Grasp5:
    """The grasp after dragging ``handle`` of ``grasp`` (as it was at drag start) from
    ``start_uv`` to ``uv``."""
    g = _g(grasp)
    delta = np.asarray(uv, dtype=np.float64) - np.asarray(start_uv, dtype=np.float64)
    pts = handle_points(g)
    x, y, a, o, j = g
    c = np.array([x, y])
    if handle == "centre":
        g[0:2] = c + delta
        return g
    if handle in ("end0", "end1"):
        moving = pts[1 if handle == "end0" else 2] + delta
        fixed = pts[2 if handle == "end0" else 1]
        d = (fixed - moving) if handle == "end0" else (moving - fixed)  # end0 -> end1 direction
        length = max(float(np.hypot(*d)), MIN_SIZE)
        if length <= MIN_SIZE and float(np.hypot(*d)) < 1e-9:
            d = axis(a)
        new_a = math.atan2(-d[1], d[0])
        if snap:
            new_a = round(new_a / math.radians(SNAP_DEG)) * math.radians(SNAP_DEG)
        direction = np.array([math.cos(new_a), -math.sin(new_a)])
        # Keep the fixed end where it is: the new end lies ``length`` along the (snapped) axis.
        sign = -1.0 if handle == "end0" else 1.0
        centre = fixed + sign * direction * length / 2
        return np.array([centre[0], centre[1], float(wrap_angle(new_a)), length, j])
    if handle == "jaw":
        p = pts[3] + delta
        g[4] = max(2 * abs(float(np.dot(p - c, normal(a)))), MIN_SIZE)
        return g
    if handle == "rotate":
        p = pts[4] + delta
        if float(np.hypot(*(p - c))) < 1e-9:
            return g
        new_a = angle_of(p - c)
        g[2] = snap_angle(new_a) if snap else new_a
        return g
    raise ValueError(f"unknown handle {handle!r}; expected one of {HANDLES}")


def from_two_points(p0: npt.ArrayLike, p1: npt.ArrayLike, jaw: float | None = None) -> Grasp5:
    """A rectangle whose jaw axis runs from ``p0`` to ``p1`` (the add-by-two-clicks gesture);
    jaw size defaults to half the opening, the decoders' convention."""
    a, b = np.asarray(p0, dtype=np.float64), np.asarray(p1, dtype=np.float64)
    d = b - a
    opening = float(np.hypot(*d))
    if opening < MIN_SIZE:
        raise ValueError("the two points are too close to define a rectangle")
    c = (a + b) / 2
    return np.array([c[0], c[1], angle_of(d), opening, max(jaw if jaw is not None else opening / 2, MIN_SIZE)])


def nudge(grasp: npt.ArrayLike, dx: float, dy: float) -> Grasp5:
    g = _g(grasp)
    g[0] += dx
    g[1] += dy
    return g


def rotate_by(grasp: npt.ArrayLike, degrees: float) -> Grasp5:
    g = _g(grasp)
    g[2] = float(wrap_angle(g[2] + math.radians(degrees)))
    return g


def resize(grasp: npt.ArrayLike, d_opening: float = 0.0, d_jaw: float = 0.0) -> Grasp5:
    g = _g(grasp)
    g[3] = max(g[3] + d_opening, MIN_SIZE)
    g[4] = max(g[4] + d_jaw, MIN_SIZE)
    return g


def fields_changed(before: npt.ArrayLike, after: npt.ArrayLike) -> dict[str, float]:
    """The ``set`` op fields that differ (what an edit journals)."""
    names = ("x", "y", "angle", "opening", "jaw")
    b, a = _g(before), _g(after)
    return {n: float(a[k]) for k, n in enumerate(names) if not (a[k] == b[k])}


def group_preview(rows: npt.ArrayLike, before: npt.ArrayLike, after: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """The rows ``(N, 5)`` of a jaw group after its outline went from ``before`` to ``after``
    (what :func:`group_op` will store: shared fields set, jaws scaled), for the drag preview."""
    out = np.asarray(rows, dtype=np.float64).reshape(-1, 5).copy()
    b, a = _g(before), _g(after)
    for k in range(4):
        if not a[k] == b[k]:
            out[:, k] = a[k]
    if not a[4] == b[4]:
        out[:, 4] *= a[4] / b[4]
    return out


def group_op(indices: npt.ArrayLike, before: npt.ArrayLike, after: npt.ArrayLike) -> dict | None:
    """The ``set_group`` op that turns a jaw group's outline ``before`` into ``after``.

    The outline is the group's shared centre, angle and opening with its largest jaw; a
    changed jaw becomes ``jaw_scale`` (every jaw of the group scales, their ratios stay). None
    when nothing changed."""
    fields = fields_changed(before, after)
    op: dict = {"kind": "set_group", "indices": [int(i) for i in np.asarray(indices).reshape(-1)]}
    jaw = fields.pop("jaw", None)
    if fields:
        op["fields"] = fields
    if jaw is not None:
        op["jaw_scale"] = float(jaw) / float(_g(before)[4])
    return op if ("fields" in op or "jaw_scale" in op) else None
