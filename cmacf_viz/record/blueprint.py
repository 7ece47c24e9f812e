"""The layout a recording opens with: models side by side, a 3D view, IoU over samples.

Every 2D view shows the same image space (target frame ``image``) with the RGB frame: the GT
view its labels, each model view that model's rectangles, the GT (thin, its own entity
``/models/<label>/gt``, so each view hides it on its own) and the quality map, so the views scrub
together on the shared ``sample`` timeline and compare like for like. Angle and width are in each
model's view but hidden (toggle them in the blueprint panel).
"""

from __future__ import annotations

import math

import rerun as rr
import rerun.blueprint as rrb

from cmacf_viz.record import layout as L

GT_VIEW_NAME = "GT"
VIEW_3D_NAME = "3D"
IOU_VIEW_NAME = "IoU per sample"
SUMMARY_VIEW_NAME = "Accuracy"
EDITS_VIEW_NAME = "Edits"


def model_view_name(name: str) -> str:
    return name


def view_names(models: list[str]) -> list[str]:
    """The view titles the blueprint creates (tests look for them in the viewer)."""
    return [GT_VIEW_NAME, *[model_view_name(m) for m in models], VIEW_3D_NAME, IOU_VIEW_NAME,
            SUMMARY_VIEW_NAME, EDITS_VIEW_NAME]


def _image_space() -> rrb.SpatialInformation:
    return rrb.SpatialInformation(target_frame=L.IMAGE_FRAME)


def gt_view() -> rrb.Spatial2DView:
    return rrb.Spatial2DView(name=GT_VIEW_NAME, origin="/", contents=[L.RGB, f"{L.GT}/**"],
                             spatial_information=_image_space())


def model_view(name: str) -> rrb.Spatial2DView:
    hidden = rrb.EntityBehavior(visible=False)
    return rrb.Spatial2DView(
        name=model_view_name(name), origin="/",
        contents=[L.RGB, L.model_gt(name), L.model_grasps(name), *[L.model_map(name, k) for k in L.MAP_KINDS]],
        overrides={L.model_map(name, "angle"): hidden, L.model_map(name, "width"): hidden},
        spatial_information=_image_space())


def space_view() -> rrb.Spatial3DView:
    return rrb.Spatial3DView(
        name=VIEW_3D_NAME, origin="/",
        contents=[f"{L.INPUT}/**", L.GT_GRASPS, f"- {L.DEPTH}"],
        spatial_information=rrb.SpatialInformation(target_frame=L.WORLD_FRAME, axes=rr.ViewCoordinates.RDF))


def iou_view(models: list[str]) -> rrb.TimeSeriesView:
    return rrb.TimeSeriesView(name=IOU_VIEW_NAME, origin="/",
                              contents=[L.model_metric(m, "best_iou") for m in models])


def build(models: list[str]) -> rrb.Blueprint:
    """Grid of 2D views (GT + one per model) over a row with 3D, IoU, accuracy and edits."""
    views = [gt_view(), *[model_view(m) for m in models]]
    cols = max(1, math.ceil(math.sqrt(len(views))))
    grid = rrb.Grid(*views, grid_columns=cols, name="Side by side")
    bottom = rrb.Horizontal(
        space_view(), iou_view(models),
        rrb.Vertical(rrb.TextDocumentView(name=SUMMARY_VIEW_NAME, origin=L.SUMMARY_TABLE),
                     rrb.TextLogView(name=EDITS_VIEW_NAME, origin=L.EDITS)),
        column_shares=[2, 2, 1])
    # Paused on the `sample` timeline: a recording opens on a still frame to scrub, not a loop.
    time_panel = rrb.TimePanel(state="collapsed", timeline=L.SAMPLE_TIMELINE, play_state="paused")
    return rrb.Blueprint(rrb.Vertical(grid, bottom, row_shares=[3, 2]), time_panel, collapse_panels=True)
