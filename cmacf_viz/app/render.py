"""Scene drawing: turns one sample and its predictions into viser scene nodes.

Every function takes a viser ``SceneApi`` (a client's own scene, so each tab can look at its
own sample) and arrays computed by the pure modules (:mod:`layout`, :mod:`colormaps`,
:mod:`space3d`). Re-adding a node under the same name replaces it in the browser, so a redraw
is a series of ``add_*`` calls with stable names; rectangles of one kind are one batched
line-segment node.
"""

from __future__ import annotations

from collections.abc import Sequence

import cv2
import numpy as np
import numpy.typing as npt

from cmacf_viz.app import colormaps, space3d
from cmacf_viz.app.layout import (
    GT_COLOR,
    HIGHLIGHT_COLOR,
    NEG_COLOR,
    ImagePlane,
    Panel,
    rect_segments,
    segment_colors,
)
from cmacf_viz.core.camera import Intrinsics
from cmacf_viz.core.grasp import grasps_to_corners, valid_mask
from cmacf_viz.core.prediction import Prediction
from cmacf_viz.data.sample import Sample

DISPLAY_MAX_SIDE = 384
RECT_THICKNESS_PX = 2.0
Z_HEAT = -0.001  # towards the top-down camera, so overlays sit above the image
Z_RECTS = -0.002
Z_HIGHLIGHT = -0.003


def display_image(image: npt.NDArray[np.uint8], max_side: int = DISPLAY_MAX_SIDE) -> npt.NDArray[np.uint8]:
    """Downsample for transport (area filter); the plane keeps the full-resolution geometry."""
    h, w = image.shape[:2]
    s = max_side / max(h, w)
    if s >= 1:
        return image
    return cv2.resize(image, (max(1, round(w * s)), max(1, round(h * s))), interpolation=cv2.INTER_AREA)


def burn_rects(image: npt.NDArray[np.uint8], grasps: npt.ArrayLike, color: tuple[int, int, int],
               full_width: int, thickness: int = 1) -> npt.NDArray[np.uint8]:
    """A copy of ``image`` (at display size) with the valid ``grasps`` (pixels of the
    ``full_width`` original) drawn in, for panels whose rectangles are only for reading (the
    depth panel): a line node costs a software-GL browser about 25 µs per segment in every
    frame (bench/bench_viewer.py), a few more pixels in an image cost nothing."""
    out = np.ascontiguousarray(image).copy()
    g = np.asarray(grasps, dtype=np.float64).reshape(-1, 5)
    g = g[valid_mask(g)] if len(g) else g
    if len(g):
        s = out.shape[1] / full_width
        corners = ((grasps_to_corners(g) + 0.5) * s - 0.5) * 4  # 2 fractional bits (cv2 shift=2)
        cv2.polylines(out, list(np.round(corners).astype(np.int32)), True, color, thickness,
                      lineType=cv2.LINE_AA, shift=2)
    return out


def sample_rgb(sample: Sample) -> npt.NDArray[np.uint8]:
    """The RGB to show: the sample's own, else its depth colourised (depth-only sources)."""
    if sample.rgb is not None:
        return sample.rgb
    assert sample.depth is not None
    return colormaps.depth_to_rgb(sample.depth)


def panel_prefix(panel: Panel) -> str:
    return f"/panels/{panel.key}"


def draw_panel_base(scene, panel: Panel, image: npt.NDArray[np.uint8]):
    """The panel's image plane and its title; returns the image handle (clickable). ``image``
    goes as it is: callers send it at display size (:mod:`cmacf_viz.app.textures`)."""
    img = image
    handle = scene.add_image(f"{panel_prefix(panel)}/image", img, panel.plane.width,
                             panel.plane.height, format="jpeg", jpeg_quality=85,
                             position=panel.plane.centre, cast_shadow=False, receive_shadow=False)
    scene.add_label(f"{panel_prefix(panel)}/title", panel.title, position=panel.title_position,
                    anchor="bottom-left", font_screen_scale=0.9)
    return handle


def _imencode(ext: str, image: npt.NDArray[np.uint8], params: tuple[int, ...] = ()) -> bytes:
    """``image`` (RGB or RGBA) encoded as OpenCV's ``ext`` (it takes BGR / BGRA)."""
    arr = np.ascontiguousarray(image)
    conv = cv2.COLOR_RGBA2BGRA if arr.ndim == 3 and arr.shape[2] == 4 else cv2.COLOR_RGB2BGR
    ok, buf = cv2.imencode(ext, cv2.cvtColor(arr, conv), list(params))
    if not ok:
        raise ValueError(f"{ext[1:].upper()} encoding failed")
    return buf.tobytes()


def encode_jpeg(image: npt.NDArray[np.uint8], quality: int = 85) -> bytes:
    """JPEG bytes as viser's ``add_image(format="jpeg")`` would send them (RGB in)."""
    return _imencode(".jpeg", image, (int(cv2.IMWRITE_JPEG_QUALITY), quality))


def encode_png(image: npt.NDArray[np.uint8]) -> bytes:
    """PNG bytes of an RGB(A) image (what viser sends for an RGBA texture)."""
    return _imencode(".png", image)


def set_image(handle, image: npt.NDArray[np.uint8], data: bytes | None = None) -> None:
    """Show ``image`` on an existing image handle; with ``data`` (its JPEG bytes, cached per
    sample) viser does not encode it again. The same image on six panels and every step back
    to a sample was six encodes per step.

    viser 1.1 keeps the encoded texture in the handle's ``_format``/``_data`` props (its own
    ``image`` setter assigns them the same way); if a later viser lacks them, the public
    setter is used."""
    if data is None or not (hasattr(handle, "_data") and hasattr(handle, "_format")):
        handle.image = image
        return
    handle._image = image
    handle._format = "jpeg"
    handle._data = data


def draw_rects(scene, name: str, grasps: npt.ArrayLike, plane: ImagePlane,
               color: tuple[int, int, int], *, visible: bool = True,
               thickness: float = RECT_THICKNESS_PX, z: float = Z_RECTS):
    """All rectangles of one kind as one line-segment node (removed when there are none);
    returns the handle or None."""
    return draw_segments(scene, name, rect_segments(grasps, plane, plane.centre[2] + z), color,
                         thickness, visible=visible)


def draw_segments(scene, name: str, segs: npt.NDArray[np.float32], color: tuple[int, int, int],
                  thickness: float, *, visible: bool = True):
    """``segs`` ``(n, 2, 3)`` as one line-segment node of one colour, ``thickness`` screen pixels
    (removed when there are none); returns the handle or None."""
    if len(segs) == 0:
        scene.remove_by_name(name)
        return None
    return scene.add_line_segments(name, segs, segment_colors(len(segs), color), thickness=thickness,
                                   thickness_units="screen", visible=visible)


def put_label(scene, handles: dict, name: str, text: str, position, anchor: str, visible: bool) -> None:
    """Label ``name`` updated in place when ``handles`` has it, else added (and kept in
    ``handles``): a re-added label is a remount in the browser."""
    h = handles.get(name)
    if h is None:
        handles[name] = scene.add_label(name, text, position=position, anchor=anchor, font_screen_scale=0.7,
                                        visible=visible)
    else:
        h.text, h.position, h.visible = text, position, visible


def hide_unused(handles: dict, used: set) -> None:
    """Hide (not remove) the labels of ``handles`` this redraw did not put."""
    for name, h in handles.items():
        if name not in used and h.visible:
            h.visible = False


def draw_score_labels(scene, prefix: str, prediction: Prediction, plane: ImagePlane, k: int,
                      *, visible: bool = True, handles: dict | None = None,
                      marks: Sequence[str] | None = None) -> dict:
    """One "rank: score" label at the first corner of each of the top ``k`` rectangles
    (``marks[i]``, e.g. the verdict's ✓ / ✗, in front of rank ``i`` when given).

    ``handles`` (name -> label handle, from the previous call for this panel) are updated in
    place and hidden when not needed, rather than removed and added again: a re-added label
    is a remount in the browser and four messages instead of one or two. Returns the handles
    to pass next time."""
    handles = {} if handles is None else handles
    g = prediction.grasps[:k]
    ok = valid_mask(g) if len(g) else np.zeros(0, dtype=bool)
    corners = grasps_to_corners(g) if len(g) else np.zeros((0, 4, 2))
    used = set()
    for i in range(len(g)):
        if not ok[i]:
            continue
        name = f"{prefix}/{i}"
        p = plane.pixel_to_world(corners[i, 0], plane.centre[2] + Z_RECTS)
        text = f"{i + 1}: {prediction.scores[i]:.2f}"
        if marks is not None and i < len(marks) and marks[i]:
            text = f"{marks[i]} {text}"
        put_label(scene, handles, name, text, p, "bottom-left", visible)
        used.add(name)
    hide_unused(handles, used)
    return handles


def draw_heatmap(scene, name: str, rgba: npt.NDArray[np.uint8], plane: ImagePlane, prediction: Prediction,
                 *, visible: bool = True, png: bytes | None = None):
    """An RGBA heatmap over the part of the image the network saw (its map window);
    ``png``: ``rgba`` already encoded (cached per sample), so it is not encoded again."""
    if prediction.window is None:
        scene.remove_by_name(name)
        return None
    centre, w, h = plane.window_rect(prediction.window)
    position = (centre[0], centre[1], centre[2] + Z_HEAT)
    if png is not None:
        handle = add_encoded_image(scene, name, rgba, png, "png", w, h, position=position, visible=visible)
        if handle is not None:
            return handle
    return scene.add_image(name, rgba, w, h, format="png", position=position,
                           cast_shadow=False, receive_shadow=False, visible=visible)


def add_encoded_image(scene, name: str, image: npt.NDArray[np.uint8], data: bytes, fmt: str,
                      render_width: float, render_height: float, *, position, visible: bool = True):
    """``scene.add_image`` with the texture already encoded (``data`` in ``fmt``), or None where
    this viser lacks the internals it builds on (the caller then uses ``add_image``).

    viser 1.1's ``add_image`` encodes its array on every call; this sends the same message with
    bytes we cached, so a heatmap is encoded once per sample, not on every draw."""
    try:
        from viser import _messages
        from viser._scene_handles import ImageHandle
    except ImportError:  # pragma: no cover - another viser layout
        return None
    message = _messages.ImageMessage(name=name, props=_messages.ImageProps(
        _format=fmt, _data=data, render_width=render_width, render_height=render_height,  # type: ignore[arg-type]
        cast_shadow=False, receive_shadow=False, scale=1.0))
    handle = ImageHandle._make(scene, message, name, (1.0, 0.0, 0.0, 0.0), position, visible)
    handle._image = image
    handle._jpeg_quality = None
    handle._user_format = fmt  # type: ignore[assignment]
    return handle


def cloud_colors(cloud: space3d.Cloud, sample: Sample, source: str,
                 predictions: dict[str, Prediction], cmap: str = "viridis") -> npt.NDArray[np.uint8]:
    """Per-point colours: ``rgb``, ``depth``, or ``<model>:<quality|angle|width>`` from that
    model's map (points outside the network's window are grey)."""
    h, w = sample.shape
    if source == "rgb" and sample.rgb is not None:
        return sample.rgb.reshape(-1, 3)[cloud.pixels]
    if ":" in source:
        model, kind = source.rsplit(":", 1)
        pred = predictions.get(model)
        if pred is not None and pred.window is not None and kind in pred.maps:
            vals, inside = colormaps.sample_map_at_pixels(pred.maps[kind], cloud.pixels, w, pred.window)
            if kind == "angle":
                cols = colormaps.colorize_angle(np.nan_to_num(vals))
            else:
                lo, vmax = (colormaps.quality_range([pred.maps]) if kind == "quality"
                            else (0.0, colormaps.width_range(pred.maps)))  # scores > 1 not clipped
                cols = colormaps.colorize(np.nan_to_num(vals), cmap, lo, vmax)
            cols[~inside] = (90, 90, 90)
            return cols
    z = cloud.points[:, 2]
    if len(z) == 0:
        return np.zeros((0, 3), dtype=np.uint8)
    lo, hi = np.percentile(z, [2, 98])
    return colormaps.colorize(z, "turbo", float(lo), float(max(hi, lo + 1e-6)))


def draw_cloud(scene, name: str, cloud: space3d.Cloud, placement: space3d.CloudPlacement,
               colors: npt.NDArray[np.uint8], *, visible: bool = True, point_size: float = 0.006):
    if len(cloud.points) == 0:
        scene.remove_by_name(name)
        return None
    return scene.add_point_cloud(name, placement.apply(cloud.points).astype(np.float32), colors,
                          point_size=point_size, point_shape="square", precision="float16",
                          point_shading="flat", visible=visible)


def draw_program_anchor(scene, plane: ImagePlane, name: str = "/panels/gt/program-anchor"):
    """A two-point cloud that stays in the scene, hidden behind an image plane.

    viser's client builds a new point material whenever a cloud's colours change and disposes
    the old one; three.js then frees the shader program once nothing uses it, so every new
    sample's cloud recompiled it (about 230 ms of software-WebGL time per step, measured in
    bench/bench_viewer.py). Any live point cloud with vertex colours keeps that program
    cached; this one does so at no visible cost (behind the GT image, from the front)."""
    pts = plane.pixel_to_world(np.array([[plane.image_width / 2, plane.image_height / 2]] * 2),
                               plane.centre[2] + 0.01).astype(np.float32)
    return scene.add_point_cloud(name, pts, np.zeros((2, 3), np.uint8), point_size=1e-6, point_shape="square",
                                 precision="float16", point_shading="flat")


def draw_grippers(scene, name: str, grasps: npt.ArrayLike, depth: npt.NDArray[np.float32], K: Intrinsics,
                  placement: space3d.CloudPlacement, color: tuple[int, int, int], *,
                  visible: bool = True, thickness: float = 2.0, fill: float | None = None) -> space3d.GripperPoses:
    """Parallel-jaw grippers for ``grasps`` in the cloud panel; returns their poses (``fill``:
    see :func:`space3d.grasp_poses`)."""
    poses = space3d.grasp_poses(grasps, depth, K, fill)
    segs = space3d.gripper_segments(poses)
    if len(segs) == 0:
        scene.remove_by_name(name)
        return poses
    world = placement.apply(segs.reshape(-1, 3)).reshape(-1, 2, 3).astype(np.float32)
    scene.add_line_segments(name, world, segment_colors(len(world), color), thickness=thickness,
                            thickness_units="screen", visible=visible)
    return poses


def draw_highlight(scene, grasp: npt.ArrayLike | None, plane: ImagePlane | None, depth, K,
                   placement: space3d.CloudPlacement | None) -> None:
    """The selected rectangle in 2D (white, thick) and its gripper in 3D; None clears both."""
    if grasp is None or plane is None:
        scene.remove_by_name("/highlight/rect")
        scene.remove_by_name("/highlight/gripper")
        return
    g = np.asarray(grasp, dtype=np.float64).reshape(1, 5)
    draw_rects(scene, "/highlight/rect", g, plane, HIGHLIGHT_COLOR, thickness=4.0, z=Z_HIGHLIGHT)
    if depth is not None and K is not None and placement is not None:
        draw_grippers(scene, "/highlight/gripper", g, depth, K, placement, HIGHLIGHT_COLOR, thickness=5.0)


__all__ = ["GT_COLOR", "NEG_COLOR", "burn_rects", "add_encoded_image", "display_image", "encode_jpeg", "encode_png", "set_image", "draw_cloud", "draw_grippers", "draw_heatmap",
           "draw_highlight", "draw_panel_base", "draw_program_anchor", "draw_rects", "draw_score_labels", "sample_rgb",
           "cloud_colors"]
