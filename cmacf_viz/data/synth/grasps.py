"""Grasp labels from geometry: parallel-jaw grasps that a real gripper could close.

For every candidate (a centre picked on an object's pixels, a yaw, a jaw size) the rules are:

1. **Object under the centre, narrower than the opening.** Vertical rays along the jaw axis
   find the object's run through the centre; a run that reaches ``max_opening`` is rejected.
2. **Collision-free with the table.** The fingers descend to ``z_tip = max(top - finger_depth,
   table_clearance)``; the contact band ``[z_tip, top]`` must be at least ``min_band`` tall.
3. **Contacts on this object, inside the friction cone.** Horizontal rays at several heights
   of the band and offsets across the jaw close in from both sides; the first thing each jaw
   plate touches must be this object, and its face normal must lie within ``atan(mu)`` of the
   closing direction (``mu = 0.5``: 26.6 degrees).
4. **Jaws in free space.** The opening is the contact width plus a clearance on each side
   (``clearance``, drawn per centre and angle); fingers are ``finger_thickness`` thick at the
   ends of the rectangle and as wide as the jaw. (a) In 3D, vertical rays over both finger
   footprints find nothing above ``z_tip``. (b) In the *rendered* depth, every pixel under
   both footprints lies at least ``image_margin`` below the highest point seen in the middle
   of the rectangle (so the gap the jaws go into is visible to a depth-only model), and
   nothing inside the rectangle rises above the palm (``z_tip + finger_depth``).
5. **In the image.** All four corners lie inside the image.

Each kept centre and angle yields one row per jaw size that passes (Jacquard lists several jaw
sizes per centre too). All randomness comes from the generator passed in.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass

import cv2
import numpy as np
import numpy.typing as npt

from cmacf_viz.core.grasp import corners_to_grasps, wrap_angle
from cmacf_viz.data.synth.objects import SceneObject
from cmacf_viz.data.synth.render import RayScene, RenderedView


@dataclass(frozen=True, slots=True)
class GripperModel:
    """The parallel-jaw gripper and sampling budget the labels are made for (metres)."""

    finger_depth: float = 0.035
    finger_thickness: float = 0.008
    table_clearance: float = 0.004
    min_band: float = 0.004
    max_opening: float = 0.15
    clearance: tuple[float, float] = (0.010, 0.020)  # jaw-to-contact gap per side, drawn per line
    jaw_sizes: tuple[float, ...] = (0.01, 0.02, 0.03, 0.04, 0.06)
    mu: float = 0.5
    centres_per_object: int = 24
    angles_per_centre: int = 12
    max_grasps: int = 200
    profile_step: float = 0.002
    offset_step: float = 0.0025
    band_levels: tuple[float, ...] = (0.05, 0.3, 0.55, 0.8, 0.97)
    image_margin: float = 0.003  # finger footprints must look this much lower than the object

    def to_dict(self) -> dict[str, object]:
        return asdict(self)


@dataclass(slots=True)
class GraspLabels:
    """Labels of one view: ``grasps`` ``(N, 5)`` image-space rows (see core.grasp) with, per
    row, the object index, the fingertip height ``z_tip`` and the band top (metres)."""

    grasps: npt.NDArray[np.float64]
    object_index: npt.NDArray[np.int64]
    z_tip: npt.NDArray[np.float64]
    top: npt.NDArray[np.float64]
    stats: dict[str, int]


def _runs_around_centre(on: npt.NDArray[np.bool_], i0: int) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.int64]]:
    """For each row of ``on`` the first and last index of the True run containing ``i0``."""
    n = on.shape[1]
    left = on[:, : i0 + 1][:, ::-1]
    lo = i0 - np.where((~left).any(axis=1), np.argmax(~left, axis=1) - 1, i0)
    right = on[:, i0:]
    hi = i0 + np.where((~right).any(axis=1), np.argmax(~right, axis=1) - 1, n - 1 - i0)
    return lo.astype(np.int64), hi.astype(np.int64)


def _lookup(height: npt.NDArray[np.float32], px: npt.NDArray[np.float64], py: npt.NDArray[np.float64]) -> npt.NDArray[np.float32]:
    h, w = height.shape
    c = np.clip(np.rint(px).astype(np.int64), 0, w - 1)
    r = np.clip(np.rint(py).astype(np.int64), 0, h - 1)
    return height[r, c]


def _image_clear(height: npt.NDArray[np.float32], dilated: npt.NDArray[np.float32], grasps: npt.NDArray[np.float64],
                 th_px: npt.NDArray[np.float64], palm: npt.NDArray[np.float64], step: float,
                 margin: float) -> npt.NDArray[np.bool_]:
    """Rule 4b, in the rendered depth: the finger footprints look at least ``margin`` lower than
    the object seen between the jaws, and nothing in the rectangle rises above the palm.

    ``dilated`` is ``height`` max-filtered over ``step`` pixels, so a grid with that pitch sees
    every pixel of the footprints. The object height is the maximum of ``height`` over a 9 x 5
    grid on the middle 60 % x 80 % of the rectangle.
    """
    if len(grasps) == 0:
        return np.zeros(0, bool)
    x, y, a, o, j = (grasps[:, i, None, None] for i in range(5))
    ax_x, ax_y, n_x, n_y = np.cos(a), -np.sin(a), np.sin(a), np.cos(a)
    n_across = max(2, int(np.ceil(grasps[:, 4].max() / step)) + 1)
    n_along = max(2, int(np.ceil(th_px.max() / step)) + 1)
    across = (np.linspace(-0.5, 0.5, n_across)[None, None, :]) * j
    frac = np.linspace(0.0, 1.0, n_along)[None, :, None]
    along = o / 2 - th_px[:, None, None] * frac
    along = np.concatenate([along, -along], axis=1)
    feet = _lookup(dilated, x + along * ax_x + across * n_x, y + along * ax_y + across * n_y).max(axis=(1, 2))
    mu, mv = np.meshgrid(np.linspace(-0.3, 0.3, 9), np.linspace(-0.4, 0.4, 5), indexing="ij")
    mu, mv = mu[None] * o, mv[None] * j
    seen_top = _lookup(height, x + mu * ax_x + mv * n_x, y + mu * ax_y + mv * n_y).max(axis=(1, 2))
    iu = np.linspace(-0.5, 0.5, 7)[None, :, None] * o
    iv = np.linspace(-0.5, 0.5, 5)[None, None, :] * j
    inner = _lookup(dilated, x + iu * ax_x + iv * n_x, y + iu * ax_y + iv * n_y).max(axis=(1, 2))
    return (feet <= seen_top - margin) & (inner <= palm + 2e-3)


def _fingers_clear(scene: RayScene, centre: npt.NDArray[np.float64], d: npt.NDArray[np.float64], n: npt.NDArray[np.float64],
                   opening: npt.NDArray[np.float64], jaw: float, gm: GripperModel, z_tip: npt.NDArray[np.float64]) -> npt.NDArray[np.bool_]:
    """Rule 4a, in 3D: vertical rays over both finger footprints find nothing above ``z_tip``
    (the fingers can come down from above without touching anything)."""
    if len(centre) == 0:
        return np.zeros(0, bool)
    across = np.linspace(-jaw / 2, jaw / 2, max(2, int(round(jaw / gm.offset_step)) + 1))
    along = np.linspace(0.0, gm.finger_thickness, 4)
    pos = np.concatenate([opening[:, None] / 2 - along[None, :], -(opening[:, None] / 2 - along[None, :])], axis=1)
    pts = (centre[:, None, None, :] + pos[:, :, None, None] * d[:, None, None, :]
           + across[None, None, :, None] * n[:, None, None, :])
    pts[..., 2] = 1.0
    rays = np.concatenate([pts, np.broadcast_to([0.0, 0.0, -1.0], pts.shape)], axis=-1).reshape(-1, 6)
    hits = scene.cast(rays.astype(np.float32))
    top = (1.0 - hits["t"]).reshape(len(centre), -1)
    return (top <= z_tip[:, None] + 1e-4).all(axis=1)


def _share_line_geometry(rows: npt.NDArray[np.float64], line_key: npt.NDArray[np.int64], jaw_m: npt.NDArray[np.float64]) -> None:
    """In place: every row of a line (rows sorted by line, then jaw) takes the ``x, y, angle,
    opening`` of the line's last (largest-jaw) row, and a jaw in the same px-per-metre scale."""
    last = np.r_[np.flatnonzero(np.diff(line_key)), len(line_key) - 1]
    owner = np.repeat(last, np.diff(np.r_[-1, last]))
    rows[:, :4] = rows[owner, :4]
    rows[:, 4] = rows[owner, 4] * jaw_m / jaw_m[owner]


def label_view(view: RenderedView, objects: Sequence[SceneObject], scene: RayScene, rng: np.random.Generator,
               gripper: GripperModel | None = None, shared_geometry: bool = False,
               written_margin: float | None = None) -> GraspLabels:
    """Sample candidates on every visible object of ``view`` and keep those passing the rules.

    ``shared_geometry`` (the Jacquard label rule, see recipe.py): the jaw sizes that pass at one
    centre and angle share its ``x, y, angle, opening`` (those of the largest passing jaw, whose
    rectangle contains the smaller ones', so they pass the rules too) and their jaws are exact
    multiples of that row's jaw, as Jacquard writes one grasp per jaw size.

    ``written_margin`` (metres; the ``jacquard-contact`` rule): every rule is checked with the
    gripper's real opening, but the rectangle *written* spans only the contact width plus this
    margin per side (Jacquard's openings are ~2 jaw steps: the part's width, not the jaws' travel)."""
    gm = gripper or GripperModel()
    cam = view.camera
    size = cam.intrinsics.width
    stats = {"candidates": 0, "no_run": 0, "too_wide": 0, "table": 0, "contact": 0, "friction": 0,
             "opening": 0, "outside": 0, "fingers": 0, "footprint": 0, "kept": 0}
    rows, obj_idx, tips, tops, jaws_m = [], [], [], [], []
    R = gm.max_opening / 2
    t_prof = np.arange(-R, R + gm.profile_step / 2, gm.profile_step)
    i0 = int(np.argmin(np.abs(t_prof)))
    jmax = max(gm.jaw_sizes)
    offsets = np.linspace(-jmax / 2, jmax / 2, int(round(jmax / gm.offset_step)) + 1)
    levels = np.asarray(gm.band_levels)
    cos_cone = np.cos(np.arctan(gm.mu))
    step_px = max(1.0, size / 256)
    kernel = np.ones((2 * int(np.ceil(step_px / 2)) + 1,) * 2, np.uint8)
    height = cv2.dilate(view.height_map.astype(np.float32), kernel)

    for k in range(len(objects)):
        pix = np.flatnonzero(view.ids.reshape(-1) == k + 1)
        if len(pix) < 4:
            continue
        pick = rng.choice(pix, size=min(gm.centres_per_object, len(pix)), replace=False)
        centres = view.points.reshape(-1, 3)[np.sort(pick)].astype(np.float64)
        offset = rng.uniform(0, np.pi / gm.angles_per_centre, len(centres))
        yaw = (offset[:, None] + np.arange(gm.angles_per_centre) * np.pi / gm.angles_per_centre).reshape(-1)
        cx = np.repeat(centres[:, 0], gm.angles_per_centre)
        cy = np.repeat(centres[:, 1], gm.angles_per_centre)
        n_lines = len(yaw)
        stats["candidates"] += n_lines * len(gm.jaw_sizes)
        d = np.column_stack([np.cos(yaw), np.sin(yaw), np.zeros(n_lines)])
        nrm = np.column_stack([-np.sin(yaw), np.cos(yaw), np.zeros(n_lines)])
        base = np.column_stack([cx, cy, np.zeros(n_lines)])

        # rule 1: the object's run along the axis through the centre (vertical rays)
        top_z = 1.0
        pts = base[:, None, :] + t_prof[None, :, None] * d[:, None, :]
        pts[..., 2] = top_z
        vrays = np.concatenate([pts, np.broadcast_to([0.0, 0.0, -1.0], pts.shape)], axis=-1).reshape(-1, 6)
        vh = scene.cast(vrays.astype(np.float32))
        prof_h = (top_z - vh["t"]).reshape(n_lines, -1)
        on = (vh["id"] == k + 1).reshape(n_lines, -1)
        centre_ok = on[:, i0]
        lo, hi = _runs_around_centre(on, i0)
        too_wide = centre_ok & ((lo == 0) | (hi == len(t_prof) - 1))
        good = centre_ok & ~too_wide
        stats["no_run"] += int((~centre_ok).sum()) * len(gm.jaw_sizes)
        stats["too_wide"] += int(too_wide.sum()) * len(gm.jaw_sizes)
        idx = np.arange(len(t_prof))
        in_run = (idx[None, :] >= lo[:, None]) & (idx[None, :] <= hi[:, None])
        top = np.where(in_run, prof_h, -np.inf).max(axis=1)

        # rule 2: contact band above the table
        z_tip = np.maximum(top - gm.finger_depth, gm.table_clearance)
        band_ok = good & (top - z_tip >= gm.min_band)
        stats["table"] += int((good & ~band_ok).sum()) * len(gm.jaw_sizes)
        lines = np.flatnonzero(band_ok)
        if len(lines) == 0:
            continue
        clr = rng.uniform(*gm.clearance, len(yaw))

        # rule 3: horizontal rays closing from both sides at band heights and jaw offsets
        L = len(lines)
        zs = z_tip[lines, None] + (top[lines] - z_tip[lines])[:, None] * levels[None, :]  # (L, Z)
        start_p = t_prof[hi[lines]] + gm.profile_step + gm.clearance[1] + gm.finger_thickness
        start_m = t_prof[lo[lines]] - gm.profile_step - gm.clearance[1] - gm.finger_thickness
        dl, nl, bl = d[lines], nrm[lines], base[lines]
        origins = []
        for start in (start_p, start_m):
            o = (bl[:, None, None, :] + start[:, None, None, None] * dl[:, None, None, :]
                 + offsets[None, :, None, None] * nl[:, None, None, :])
            o = np.broadcast_to(o, (L, len(offsets), len(levels), 3)).copy()
            o[..., 2] = zs[:, None, :]
            origins.append(o)
        dirs = [np.broadcast_to(-dl[:, None, None, :], origins[0].shape), np.broadcast_to(dl[:, None, None, :], origins[0].shape)]
        hrays = np.concatenate([np.concatenate([origins[s], dirs[s]], axis=-1) for s in (0, 1)], axis=0).reshape(-1, 6)
        hh = scene.cast(hrays.astype(np.float32))
        shape = (2, L, len(offsets), len(levels))
        t_hit = hh["t"].reshape(shape).astype(np.float64)
        hid = hh["id"].reshape(shape)
        facing = np.einsum("slozc,slozc->sloz", hh["normal"].reshape(*shape, 3).astype(np.float64),
                           np.stack(dirs).reshape(*shape, 3))
        pos = np.stack([start_p[:, None, None] - t_hit[0], start_m[:, None, None] + t_hit[1]])
        hit = np.isfinite(t_hit) & (hid > 0)  # rays that reach the table plane miss every object

        for jaw in gm.jaw_sizes:
            sub = np.abs(offsets) <= jaw / 2 + 1e-9
            h_sub, p_sub, id_sub, f_sub = hit[:, :, sub], pos[:, :, sub], hid[:, :, sub], facing[:, :, sub]
            flat = (2, L, -1)
            h_f, p_f, id_f, f_f = h_sub.reshape(flat), p_sub.reshape(flat), id_sub.reshape(flat), f_sub.reshape(flat)
            score = np.where(h_f, p_f, np.nan)
            score[1] = -score[1]  # the minus jaw's first contact is the smallest position
            any_hit = h_f.any(axis=2).all(axis=0)
            arg = np.argmax(np.where(np.isnan(score), -np.inf, score), axis=2)
            c_pos, c_id, c_face = (np.take_along_axis(a, arg[..., None], axis=2)[..., 0] for a in (p_f, id_f, f_f))
            inside = (h_f & (f_f > 0)).any(axis=2).any(axis=0)  # a ray started inside something
            contact_ok = any_hit & (c_id == k + 1).all(axis=0) & ~inside
            fric_ok = contact_ok & (-c_face >= cos_cone).all(axis=0)
            width = c_pos[0] - c_pos[1]
            opening = width + 2 * clr[lines]
            open_ok = fric_ok & (width > 0) & (opening <= gm.max_opening)
            stats["contact"] += int((~contact_ok).sum())
            stats["friction"] += int((contact_ok & ~fric_ok).sum())
            stats["opening"] += int((fric_ok & ~open_ok).sum())
            sel = np.flatnonzero(open_ok)
            if len(sel) == 0:
                continue
            li = lines[sel]
            mid = (c_pos[0, sel] + c_pos[1, sel]) / 2
            zc = (z_tip[li] + top[li]) / 2
            g_centre = base[li] + mid[:, None] * d[li]
            g_centre[:, 2] = zc
            half_o, half_j = (opening[sel] / 2)[:, None], jaw / 2
            dd, nn = d[li], nrm[li]
            corners_w = np.stack([g_centre - dd * half_o - nn * half_j, g_centre + dd * half_o - nn * half_j,
                                  g_centre + dd * half_o + nn * half_j, g_centre - dd * half_o + nn * half_j], axis=1)
            uv, _ = cam.project(corners_w)
            inside_img = np.all((uv >= 0) & (uv <= size - 1), axis=(1, 2))
            stats["outside"] += int((~inside_img).sum())
            g_img = corners_to_grasps(uv)
            th_px = gm.finger_thickness / opening[sel] * g_img[:, 3]
            fingers = inside_img.copy()
            fingers[inside_img] = _fingers_clear(scene, g_centre[inside_img], dd[inside_img], nn[inside_img],
                                                 opening[sel][inside_img], jaw, gm, z_tip[li][inside_img])
            stats["fingers"] += int((inside_img & ~fingers).sum())
            clear = fingers.copy()
            clear[fingers] = _image_clear(view.height_map, height, g_img[fingers], th_px[fingers],
                                          z_tip[li][fingers] + gm.finger_depth, step_px, gm.image_margin)
            stats["footprint"] += int((fingers & ~clear).sum())
            keep = np.flatnonzero(clear)
            if written_margin is not None and len(keep):
                half_w = ((c_pos[0, sel] - c_pos[1, sel]) / 2 + written_margin)[:, None]
                uv_w, _ = cam.project(np.stack([g_centre - dd * half_w - nn * half_j, g_centre + dd * half_w - nn * half_j,
                                                g_centre + dd * half_w + nn * half_j, g_centre - dd * half_w + nn * half_j],
                                               axis=1)[keep])
                rows.append(np.column_stack([corners_to_grasps(uv_w), li[keep]]))
            else:
                rows.append(np.column_stack([g_img[keep], li[keep]]))
            obj_idx.append(np.full(len(keep), k))
            tips.append(z_tip[li][keep])
            tops.append(top[li][keep])
            jaws_m.append(np.full(len(keep), jaw))

    if not rows:
        return GraspLabels(np.zeros((0, 5)), np.zeros(0, np.int64), np.zeros(0), np.zeros(0), stats)
    allr = np.concatenate(rows)
    objs = np.concatenate(obj_idx)
    tip, topv, jm = np.concatenate(tips), np.concatenate(tops), np.concatenate(jaws_m)
    # order: object, line (centre and angle), then jaw size, as Jacquard groups its rows
    jaw_rank = allr[:, 4]
    order = np.lexsort((jaw_rank, allr[:, 5], objs))
    allr, objs, tip, topv, jm = allr[order], objs[order], tip[order], topv[order], jm[order]
    line_key = objs * 10**6 + allr[:, 5].astype(np.int64)
    if shared_geometry:
        _share_line_geometry(allr, line_key, jm)
    if len(allr) > gm.max_grasps:
        # share the budget between the objects, then draw whole lines (all their jaw sizes)
        present = np.unique(objs)
        budget = gm.max_grasps // len(present)
        keep_lines = []
        for k in present:
            keys = np.unique(line_key[objs == k])
            per_line = np.sum(objs == k) / len(keys)
            n_keep = min(len(keys), max(1, int(budget / per_line)))
            keep_lines.append(np.sort(rng.choice(keys, size=n_keep, replace=False)))
        m = np.isin(line_key, np.concatenate(keep_lines))
        allr, objs, tip, topv = allr[m], objs[m], tip[m], topv[m]
    grasps = allr[:, :5].copy()
    grasps[:, 2] = wrap_angle(grasps[:, 2])
    stats["kept"] = len(grasps)
    return GraspLabels(grasps, objs.astype(np.int64), tip, topv, stats)
