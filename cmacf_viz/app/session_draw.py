"""The scene of one tab: :class:`SessionDrawing` lays out a
:class:`~cmacf_viz.app.session.ClientSession`'s panels and draws on them: the sample's images,
GT, negatives and point cloud, each model's heatmap, rectangles, score labels and grippers,
and the selection's highlight. The drawing calls are in :mod:`render`, :mod:`gtdisplay` and
:mod:`textures`; this mixin keeps which scene node belongs to which panel.
"""

from __future__ import annotations

import threading
import traceback
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np

from cmacf_viz.app import (
    colormaps,
    gtdisplay,
    layout,
    render,
    space3d,
    summary,
    textures,
)
from cmacf_viz.app import stored as stored_results
from cmacf_viz.app.textures import panel_data
from cmacf_viz.core.camera import Intrinsics
from cmacf_viz.core.prediction import Prediction
from cmacf_viz.data.sample import Sample

if TYPE_CHECKING:  # the session's types, for the declarations below
    from cmacf_viz.app.navigator import Navigator
    from cmacf_viz.app.state import ViewState
    from cmacf_viz.app.verdict_view import VerdictUI
    from cmacf_viz.app.viewer import ViewerApp

MAX_GT_ON_MODEL_PANEL = 24
CLOUD_FLATTEN_2D = 0.02  # depth scale of the cloud in the 2D mode (keeps it inside its panel)


def intrinsics_of(sample: Sample) -> Intrinsics:
    """The sample's intrinsics, else the documented default (60° horizontal field of view)."""
    h, w = sample.shape
    K = sample.intrinsics
    if K is None:
        return Intrinsics.default_for(w, h)
    if (K.width, K.height) != (w, h):
        return K.scaled(w / K.width, h / K.height)
    return K


class SessionDrawing:
    """Mixin of :class:`~cmacf_viz.app.session.ClientSession`: its panel layout and drawing."""

    # What it draws with, set by ClientSession.__init__ and its GUI (declared for type checkers).
    app: ViewerApp
    client: Any
    scene: Any
    view: ViewState
    lock: threading.RLock
    sample: Sample | None
    panels: list[layout.Panel]
    cloud: space3d.Cloud | None
    placement: space3d.CloudPlacement | None
    K: Intrinsics | None
    images: dict[str, Any]
    _shown: dict[str, Any]
    tex_side: int
    depth_fill: float | None
    _panel_nodes: dict[str, set[str]]
    _score_labels: dict[str, dict]
    _layout_key: tuple | None
    _groups: dict[str, Any]
    editor: Any
    verdict_ui: VerdictUI
    nav: Navigator
    gripper_cbs: dict[str, Any]
    point_size: Any
    selection_md: Any
    on_image_click: Callable[[layout.Panel, Any], None]

    def _ensure_layout(self, sample: Sample) -> None:
        key = (sample.shape, tuple(self.view.models), sample.depth is not None)
        if key == self._layout_key:
            return
        for names in self._panel_nodes.values():
            for name in names:
                self.scene.remove_by_name(name)
        for handle in self.images.values():
            handle.remove()
        self.images.clear()
        self._shown.clear()
        self._panel_nodes.clear()
        self._score_labels.clear()
        self.verdict_ui.forget_layout()
        self.panels = layout.grid_layout(self.view.models, sample.shape, with_depth=sample.depth is not None,
                                         with_cloud=sample.depth is not None,
                                         titles={m.name: m.title or m.name for m in self.app.models})
        self._layout_key = key
        gt = self.panel("gt")
        if gt is not None and any(p.kind == "cloud" for p in self.panels):
            render.draw_program_anchor(self.scene, gt.plane)  # replaced in place, never removed
        # One frame node per 2D panel (never removed: re-adding keeps its children), so the 3D
        # mode can hide the panels by toggling one node each (navigator.py).
        self._groups = {p.key: self.scene.add_frame(render.panel_prefix(p), show_axes=False,
                                                    visible=self.nav.mode == "2d")
                        for p in self.panels if p.kind != "cloud"}
        self.nav.layout_changed()

    def set_panels_visible(self, visible: bool) -> None:
        """2D mode (True): the panels shown, the cloud flattened; 3D mode: the cloud alone, in 3D."""
        for handle in getattr(self, "_groups", {}).values():
            handle.visible = visible
        self._refresh_visibility()  # the cloud and grippers again, flat (2D) or in depth (3D)

    def panel(self, key: str) -> layout.Panel | None:
        return next((p for p in self.panels if p.key == key), None)

    def _image(self, panel: layout.Panel, image: np.ndarray, data: bytes | None = None) -> None:
        """Set a panel's image (at display size, ``data`` its cached JPEG), creating the plane
        (and its click callback) on first use; an image the panel already shows is not resent."""
        handle = self.images.get(panel.key)
        shown = image
        if handle is not None:
            if self._shown.get(panel.key) is not shown:
                render.set_image(handle, shown, data)
                self._shown[panel.key] = shown
            return
        self._shown[panel.key] = shown
        handle = render.draw_panel_base(self.scene, panel, shown)
        self._panel_nodes.setdefault(panel.key, set()).add(f"{render.panel_prefix(panel)}/title")
        handle.on_click(lambda event, p=panel: self.on_image_click(p, event))
        handle.on_click(modifier="alt")(lambda event, p=panel: self.on_image_click(p, event))  # one jaw
        self.images[panel.key] = handle

    def _node(self, panel_key: str, name: str) -> str:
        self._panel_nodes.setdefault(panel_key, set()).add(name)
        return name

    def _draw_sample(self, sample: Sample) -> None:
        self._ensure_layout(sample)
        gt = self.panel("gt")
        assert gt is not None
        self.K = intrinsics_of(sample) if sample.depth is not None else None
        cloud_panel = self.panel("cloud")
        burn = gtdisplay.burn_rows(sample.grasps, self.view.gt_mode) if self.view.show_gt else None
        data = panel_data(self.app.textures, sample, self.tex_side, burn=burn,
                                   cloud_plane=None if cloud_panel is None else cloud_panel.plane, K=self.K)
        self._image(gt, data.rgb, data.rgb_jpeg)
        self._draw_gt(sample)
        render.draw_rects(self.scene, self._node("gt", "/panels/gt/negatives"), sample.negatives, gt.plane,
                          layout.NEG_COLOR, visible=self.view.show_negatives)
        depth_panel = self.panel("depth")
        if depth_panel is not None and data.depth is not None:
            self._image(depth_panel, data.depth, data.depth_jpeg)
        for p in self.panels:
            if p.kind == "model":
                self._image(p, data.rgb, data.rgb_jpeg)
                self._draw_model_gt(p, sample)
        if data.cloud is not None and cloud_panel is not None:
            # Flat in the 2D mode: seen in perspective from above, points behind the panel plane
            # drift towards the camera axis, out of their cell (space3d.CloudPlacement.flattened).
            self.cloud, self.depth_fill = data.cloud, data.fill
            self.placement = (data.placement if self.nav.mode == "3d"
                              else data.placement.flattened(CLOUD_FLATTEN_2D, cloud_panel.plane.centre[2]))
            self.scene.add_label(self._node("cloud", "/panels/cloud/title"), cloud_panel.title,
                                 position=cloud_panel.title_position, anchor="bottom-left", font_screen_scale=0.9)
            self._draw_gt_grippers(sample)
        else:
            self.cloud = self.placement = None
        if self.editor is not None and gt is not None:
            try:
                self.editor.show(self.view.index, sample, gt.plane)
            except Exception:
                traceback.print_exc()

    def _matched_gt_rows(self, sample: Sample) -> list[int]:
        """GT rows the shown models' best predictions were matched with (their verdicts)."""
        return sorted({v.best_gt for m in self.view.models
                       if (v := self.app.verdict(sample, m)) is not None and v.best_gt >= 0})

    def _draw_gt(self, sample: Sample) -> None:
        """The GT panel's rectangles in this tab's display mode (:mod:`gtdisplay`)."""
        gt = self.panel("gt")
        if gt is None:
            return
        matched = self._matched_gt_rows(sample) if self.view.gt_mode == "matched" else []
        gtdisplay.draw_gt(self.scene, self._node("gt", "/panels/gt/rects"), sample.grasps, gt.plane, layout.GT_COLOR,
                          mode=self.view.gt_mode, matched=matched, visible=self.view.show_gt)

    def _draw_gt_grippers(self, sample: Sample) -> None:
        """GT grippers in 3D: all of them for few rectangles, else those the models matched."""
        if sample.depth is None or self.K is None or self.placement is None:
            return
        grasps = sample.valid_grasps
        if len(grasps) > MAX_GT_ON_MODEL_PANEL:
            rows = {v.best_gt for m in self.view.models
                    if (v := self.app.verdict(sample, m)) is not None and v.best_gt >= 0}
            grasps = sample.grasps[sorted(rows)]
        render.draw_grippers(self.scene, self._node("cloud", "/cloud/grippers/gt"), grasps, sample.depth,
                             self.K, self.placement, layout.GT_COLOR, visible=self.gripper_cbs["gt"].value,
                             fill=self.depth_fill)

    def _draw_model_gt(self, panel: layout.Panel, sample: Sample) -> None:
        """GT on a model's panel, thin: all of it when there are few rectangles; else (Jacquard
        scenes carry ~200) only the one the metric matched with this model's best prediction."""
        grasps = sample.grasps
        if len(sample.valid_grasps) > MAX_GT_ON_MODEL_PANEL and panel.model is not None:
            v = self.app.verdict(sample, panel.model)
            grasps = grasps[[v.best_gt]] if v is not None and v.best_gt >= 0 else grasps[:0]
        render.draw_rects(self.scene, self._node(panel.key, f"{render.panel_prefix(panel)}/gt"), grasps,
                          panel.plane, layout.GT_COLOR, visible=self.view.show_gt, thickness=1.0)

    def predictions(self) -> dict[str, Prediction]:
        if self.sample is None:
            return {}
        out = {}
        for m in self.view.models:
            p = self.app.prediction(self.sample.id, m)
            if p is not None:
                out[m] = p
        return out

    def draw_model(self, model: str, gt_grippers: bool = True) -> bool:
        """Draw one model's overlays for the current sample; False if not computed yet.
        ``gt_grippers=False`` where the caller has just drawn the GT grippers for the sample
        (a loop over the models redrew them once per model)."""
        sample = self.sample
        panel = self.panel(f"model/{model}")
        if sample is None or panel is None:
            return False
        pred = self.app.prediction(sample.id, model)
        if pred is None:
            return False
        entry = self.app.entry(model)
        prefix = render.panel_prefix(panel)
        self._draw_model_gt(panel, sample)
        if self.view.gt_mode == "matched":
            self._draw_gt(sample)  # the GT panel shows what the models were matched with
        if gt_grippers and len(sample.valid_grasps) > MAX_GT_ON_MODEL_PANEL:
            self._draw_gt_grippers(sample)
        heat_name = self._node(panel.key, f"{prefix}/heat")
        if self.view.heatmap != "none" and pred.maps:
            rgba, png = textures.heatmap_texture(self.app.textures, sample, model, pred, self.view.heatmap,
                                                 self.view.opacity, self.verdict_ui.heat_kwargs(model))
            render.draw_heatmap(self.scene, heat_name, rgba, panel.plane, pred, png=png)
        else:
            self.scene.remove_by_name(heat_name)
        top = pred.top(self.view.top_k)
        stored_results.draw_source_mark(self.scene, self._node(panel.key, f"{prefix}/source"), panel, pred)
        pv = self.verdict_ui.draw_panel(panel, sample, pred)  # pass solid / fail dashed, matched GT
        self._score_labels[model] = render.draw_score_labels(
            self.scene, f"{prefix}/scores", top, panel.plane, self.view.top_k, visible=self.view.show_scores,
            handles=self._score_labels.get(model), marks=None if pv is None else pv.marks)
        self._panel_nodes.setdefault(panel.key, set()).update(f"{prefix}/scores/{i}" for i in range(self.app.max_top_k))
        if sample.depth is not None and self.K is not None and self.placement is not None:
            render.draw_grippers(self.scene, self._node("cloud", f"/cloud/grippers/{model}"), top.grasps,
                                 sample.depth, self.K, self.placement, entry.color,
                                 visible=self.gripper_cbs[model].value, fill=self.depth_fill)
        return True

    def _redraw_cloud(self) -> None:
        if self.sample is None or self.cloud is None or self.placement is None:
            self.scene.remove_by_name("/cloud/points")
            return
        cols = render.cloud_colors(self.cloud, self.sample, self.view.cloud_color, self.predictions(),
                                   self.view.cmap if self.view.cmap in colormaps.SEQUENTIAL else "viridis")
        render.draw_cloud(self.scene, self._node("cloud", "/cloud/points"), self.cloud, self.placement, cols,
                          visible=self.view.show_cloud, point_size=float(self.point_size.value))

    def _refresh_visibility(self) -> None:
        """Apply the toggles by redrawing the affected (cheap, line-segment) nodes."""
        with self.lock, self.client.atomic():  # one batch: the browser applies it in one frame
            if self.sample is None:
                return
            self._draw_sample(self.sample)
            for m in self.view.models:
                self.draw_model(m, gt_grippers=False)
            self._redraw_cloud()
            self._redraw_highlight()
            self.client.flush()

    def _selected_grasp(self) -> tuple[np.ndarray, float | None, layout.Panel] | None:
        if self.sample is None or self.view.selected is None:
            return None
        source, i = self.view.selected
        if source == "gt":
            panel = self.panel("gt")
            if panel is None or i >= len(self.sample.grasps):
                return None
            return self.sample.grasps[i], None, panel
        pred = self.app.prediction(self.sample.id, source)
        panel = self.panel(f"model/{source}")
        if pred is None or panel is None or i >= len(pred.grasps):
            return None
        return pred.grasps[i], float(pred.scores[i]), panel

    def _redraw_highlight(self) -> None:
        sel = self._selected_grasp()
        if sel is None:
            render.draw_highlight(self.scene, None, None, None, None, None)
            self.verdict_ui.selection_text()  # clears the match highlight
            self.selection_md.content = "_click a rectangle in 2D to see its gripper in 3D_"
            return
        grasp, score, panel = sel
        depth = self.sample.depth if self.sample is not None else None
        render.draw_highlight(self.scene, grasp, panel.plane, depth, self.K, self.placement)
        centre = opening = None
        filled = False
        if depth is not None and self.K is not None:
            poses = space3d.grasp_poses(grasp[None], depth, self.K)
            if len(poses.centres):
                centre, opening, filled = poses.centres[0], float(poses.opening_m[0]), bool(poses.depth_filled[0])
        assert self.view.selected is not None
        self.selection_md.content = summary.grasp_markdown(self.view.selected[0], self.view.selected[1], grasp,
                                                           score, centre, opening, filled)
        verdict = self.verdict_ui.selection_text()  # its match on the other side, IoU, Δθ, reason
        if verdict:
            self.selection_md.content += "\n\n" + verdict
