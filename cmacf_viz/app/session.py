"""One browser tab of the viewer: its GUI, its scene and its view state (:class:`ClientSession`),
plus the per-dataset splits the sample browser offers. Created by
:class:`cmacf_viz.app.viewer.ViewerApp`, one per connected tab; callbacks stay thin and call the
pure modules (:mod:`layout`, :mod:`colormaps`, :mod:`space3d`, :mod:`summary`).
"""

from __future__ import annotations

import threading
import time
import traceback
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np

from cmacf_viz.app import (
    browse,
    colormaps,
    gtdisplay,
    layout,
    render,
    space3d,
    summary,
    table_gui,
    textures,
    verdict_view,
)
from cmacf_viz.app import stored as stored_results
from cmacf_viz.app.navigator import Navigator
from cmacf_viz.app.state import (
    HEATMAP_KINDS,
    SampleLoadError,
    ViewState,
)
from cmacf_viz.app.textures import panel_data
from cmacf_viz.core.camera import Intrinsics
from cmacf_viz.core.metric import ImageVerdict
from cmacf_viz.core.prediction import Prediction
from cmacf_viz.data.sample import Dataset, Sample

if TYPE_CHECKING:  # the app creates sessions and followers; only its type is needed here
    from cmacf_viz.app.viewer import ViewerApp

FOV = 1.0  # radians, the top-down camera's vertical field of view
MAX_GT_ON_MODEL_PANEL = 24
CLOUD_FLATTEN_2D = 0.02  # depth scale of the cloud in the 2D mode (keeps it inside its panel)
GUI_WIDTH_PX = 400  # the control panel's width (theme control_width="large"), kept clear of panels


def intrinsics_of(sample: Sample) -> Intrinsics:
    """The sample's intrinsics, else the documented default (60° horizontal field of view)."""
    h, w = sample.shape
    K = sample.intrinsics
    if K is None:
        return Intrinsics.default_for(w, h)
    if (K.width, K.height) != (w, h):
        return K.scaled(w / K.width, h / K.height)
    return K


def viewport_size(camera) -> tuple[int, int]:
    """The tab's viewport in pixels; 1280 x 720 until the browser has reported its camera."""
    try:
        w, h = int(camera.image_width), int(camera.image_height)
    except (AssertionError, AttributeError):
        return 1280, 720
    return (w, h) if w > 0 and h > 0 else (1280, 720)


class ClientSession:
    """One browser tab: its GUI, its scene, its view state."""

    def __init__(self, app: ViewerApp, client) -> None:
        self.app = app
        self.client = client
        self.scene = client.scene
        self.gui = client.gui
        self.view = ViewState(models=list(app.model_names), top_k=min(3, app.max_top_k))
        if stored_results.any_stored(app.models):  # stored grasps first; maps only when asked for
            self.view.heatmap = "none"
        self.lock = threading.RLock()
        self.sample: Sample | None = None
        self.panels: list[layout.Panel] = []
        self.cloud: space3d.Cloud | None = None
        self.placement: space3d.CloudPlacement | None = None
        self.K: Intrinsics | None = None
        self.images: dict[str, Any] = {}  # panel key -> ImageHandle (kept: click callbacks live on it)
        self._shown: dict[str, Any] = {}  # panel key -> the image array it shows (not resent)
        self._prepared: set[str] = set()  # sample ids whose textures prepare() has made
        self.tex_side = render.DISPLAY_MAX_SIDE  # texture side for this tab's panels (textures.py)
        self.depth_fill: float | None = None
        self._panel_nodes: dict[str, set[str]] = {}
        self._score_labels: dict[str, dict] = {}  # model -> label handles, updated in place
        self._syncing = False
        self._layout_key: tuple | None = None
        self.order: list[int] = []
        self.load_ms: float | None = None
        self.draw_ms: float | None = None
        self.skipped: str = ""
        self.editor = None
        self.click_listeners: list[Callable[[np.ndarray, Any], None]] = []
        self._build_gui()
        if app.editor_factory is not None:
            self.editor = app.editor_factory(self)

    # -- GUI -------------------------------------------------------------------------------
    def _build_gui(self) -> None:
        gui = self.gui
        app = self.app
        n = max(1, len(app.store))
        self.status = gui.add_markdown("…")
        if app.notice:
            gui.add_markdown(app.notice)
        with gui.add_folder("Sample"):
            self.slider = gui.add_slider("index", min=0, max=max(0, n - 1), step=1, initial_value=0,
                                         disabled=n <= 1)
            self.prev_btn = gui.add_button("◀ prev (P)")
            self.next_btn = gui.add_button("next (N) ▶")
            self.jump_text = gui.add_text("jump to id", initial_value="")
            self.jump_btn = gui.add_button("go")
            self.split_dd = gui.add_dropdown("split", options=tuple(split_options(app.store.dataset)),
                                             initial_value="all")
            self.sort_dd = gui.add_dropdown("order", options=browse.SORTS, initial_value="index")
            if app.watch is not None:
                self.follow_cb = gui.add_checkbox("follow live frames", initial_value=True)
                self.follow_cb.on_update(lambda _: self._set("follow_live", self.follow_cb.value))
            self.error_md = gui.add_markdown("")
        with gui.add_folder("Models"):
            self.model_cbs = {}
            for m in app.models:
                cb = gui.add_checkbox(m.title or m.name, initial_value=True)
                self.model_cbs[m.name] = cb
                cb.on_update(lambda _e, name=m.name: self._toggle_model(name))
        with gui.add_folder("Overlays"):
            self.heat_dd = gui.add_dropdown("heatmap", options=HEATMAP_KINDS, initial_value=self.view.heatmap)
            self.cmap_dd = gui.add_dropdown("colormap", options=colormaps.SEQUENTIAL + colormaps.CYCLIC,
                                            initial_value=self.view.cmap)
            self.opacity = gui.add_slider("opacity", min=0.0, max=1.0, step=0.05, initial_value=self.view.opacity)
            self.topk = gui.add_slider("top-k", min=1, max=self.app.max_top_k, step=1,
                                       initial_value=self.view.top_k)
            self.gt_cb = gui.add_checkbox("GT rectangles", initial_value=True)
            self.gt_mode_dd = gui.add_dropdown("GT display", options=gtdisplay.GT_MODES, initial_value=self.view.gt_mode)
            self.neg_cb = gui.add_checkbox("negatives (cneg)", initial_value=True)
            self.score_cb = gui.add_checkbox("score labels", initial_value=True)
        self.verdict_ui = verdict_view.VerdictUI(self)  # threshold, legend, colour bar (its own folder)
        with gui.add_folder("3D"):
            self.cloud_cb = gui.add_checkbox("point cloud", initial_value=True)
            self.cloud_dd = gui.add_dropdown("colour cloud by", options=tuple(self.cloud_sources()),
                                             initial_value="rgb")
            self.point_size = gui.add_slider("point size", min=0.001, max=0.03, step=0.001, initial_value=0.006)
            self.gripper_cbs = {"gt": gui.add_checkbox("GT grippers", initial_value=True)}
            for m in app.models:
                self.gripper_cbs[m.name] = gui.add_checkbox(f"{m.name} grippers", initial_value=True)
            for cb in self.gripper_cbs.values():
                cb.on_update(lambda _e: self._refresh_visibility())
            self.selection_md = gui.add_markdown("_click a rectangle in 2D to see its gripper in 3D_")
        with gui.add_folder("Metrics"):
            self.metrics_md = gui.add_markdown("")
        with gui.add_folder("Latency", expand_by_default=False):
            self.latency_md = gui.add_markdown("")
        with gui.add_folder("Samples", expand_by_default=False):
            self.samples_md = gui.add_markdown("")
            self.samples_table = table_gui.TablePanel(
                gui, app.tables, lambda row, _sid: self.show(row), results_only=False, title="samples",
                on_order=lambda _ids: self._set_order(show=False) if self.sort_dd.value == browse.TABLE_ORDER
                else None)

        self.slider.on_update(lambda _: self._from_slider())
        self.prev_btn.on_click(lambda _: self.go(-1))
        self.next_btn.on_click(lambda _: self.go(+1))
        self.jump_btn.on_click(lambda _: self.jump(self.jump_text.value))
        self.split_dd.on_update(lambda _: self._set_order(split=self.split_dd.value))
        self.sort_dd.on_update(lambda _: self._set_order())
        self.heat_dd.on_update(lambda _: (self._set("heatmap", self.heat_dd.value, redraw_models=True),
                                          stored_results.wants_maps(self)))
        self.cmap_dd.on_update(lambda _: self._set("cmap", self.cmap_dd.value, redraw_models=True))
        self.opacity.on_update(lambda _: self._set("opacity", float(self.opacity.value), redraw_models=True))
        self.topk.on_update(lambda _: self._set("top_k", int(self.topk.value), redraw_models=True))
        self.gt_cb.on_update(lambda _: self._set("show_gt", self.gt_cb.value, visibility=True))
        self.gt_mode_dd.on_update(lambda _: self._set("gt_mode", self.gt_mode_dd.value, visibility=True))
        self.neg_cb.on_update(lambda _: self._set("show_negatives", self.neg_cb.value, visibility=True))
        self.score_cb.on_update(lambda _: self._set("show_scores", self.score_cb.value, visibility=True))
        self.cloud_cb.on_update(lambda _: self._set("show_cloud", self.cloud_cb.value, visibility=True))
        self.cloud_dd.on_update(lambda _: self._set("cloud_color", self.cloud_dd.value, redraw_cloud=True))
        self.point_size.on_update(lambda _: self._set("cloud_color", self.view.cloud_color, redraw_cloud=True))

        prev_cmd = gui.add_command("Previous sample", hotkey="P", description="step back in the list")
        next_cmd = gui.add_command("Next sample", hotkey="N", description="step forward in the list")
        heat_cmd = gui.add_command("Cycle heatmap", hotkey="H", description="none → quality → angle → width")
        prev_cmd.on_trigger(lambda _: self.go(-1))
        next_cmd.on_trigger(lambda _: self.go(+1))
        heat_cmd.on_trigger(lambda _: self.cycle_heatmap())
        self.nav = Navigator(self, FOV)  # the View folder: 2D / 3D, fit, reset view

    def cloud_sources(self) -> list[str]:
        out = ["rgb", "depth"]
        for m in self.app.model_names:
            out += [f"{m}:quality", f"{m}:angle", f"{m}:width"]
        return out

    # -- view-state changes (the callbacks) -------------------------------------------------
    def start(self) -> None:
        self.samples_table.refresh()
        self._set_order(show=False)
        first = self.order[0] if self.order else 0
        if self.app.watch is not None and self.view.follow_live and len(self.app.store):
            first = len(self.app.store) - 1
        self.show(first)

    def _set(self, field: str, value, *, redraw_models: bool = False, visibility: bool = False,
             redraw_cloud: bool = False) -> None:
        if self._syncing:
            return
        with self.lock:
            setattr(self.view, field, value)
            if self.sample is None:
                return
            if redraw_models:
                for m in self.view.models:
                    self.draw_model(m, gt_grippers=False)
                self._redraw_cloud()
            if redraw_cloud:
                self._redraw_cloud()
            if visibility:
                self._refresh_visibility()
            self.client.flush()

    def _toggle_model(self, name: str) -> None:
        with self.lock:
            chosen = [m for m in self.app.model_names if self.model_cbs[m].value]
            self.view.models = chosen
            self.show(self.view.index, keep_selection=False)

    def cycle_heatmap(self) -> None:
        kinds = list(HEATMAP_KINDS)
        nxt = kinds[(kinds.index(self.view.heatmap) + 1) % len(kinds)]
        self.heat_dd.value = nxt  # fires the dropdown's update -> _set

    def _set_order(self, split: str | None = None, show: bool = True) -> None:
        with self.lock:
            if split is not None:
                self.view.split = split
            allowed = split_indices(self.app.store.dataset, self.view.split)
            if self.sort_dd.value == browse.TABLE_ORDER:  # prev/next walk the samples table as filtered
                self.order = browse.IndexOrder(self.samples_table.order, len(self.app.store))
            else:
                self.order = browse.browse_order(len(self.app.store), self.app.store.ids, allowed=allowed,
                                                 sort=self.sort_dd.value, models=self.view.models,
                                                 best_iou=self.app.best_ious())
            if show and self.order:
                target = self.view.index if self.view.index in self.order else self.order[0]
                self.show(target)

    def _from_slider(self) -> None:
        if self._syncing:
            return
        self.show(int(self.slider.value))

    def go(self, delta: int) -> None:
        with self.lock:
            if not self.order:
                self._set_order(show=False)
            self.show(browse.step(self.order, self.view.index, delta), direction=delta)

    def jump(self, query: str) -> None:
        i = browse.find_id(self.app.store.ids, query)
        if i is None:
            self.error_md.content = f"no sample matches `{query}`"
            return
        self.show(i)

    def dataset_grew(self, newest: int) -> None:
        """New frames (``--watch``). A tab that follows the live stream moves to the newest frame
        once its models have run on it, so every frame shown carries its overlays."""
        with self.lock:
            self._syncing = True
            try:
                self.slider.max = max(0, len(self.app.store) - 1)
                self.slider.disabled = len(self.app.store) <= 1
            finally:
                self._syncing = False
            self._set_order(show=False)
            if self.view.follow_live and self._all_ready(newest):
                self.show(newest)
            else:
                self._refresh_samples_table()

    def _all_ready(self, index: int) -> bool:
        sid = self.app.store.sample_id(index)
        return all(self.app.prediction(sid, m) is not None or self.app.prediction_error(sid, m) is not None
                   for m in self.view.models)

    # -- drawing ---------------------------------------------------------------------------
    def show(self, index: int, *, direction: int = 0, keep_selection: bool = False) -> None:
        """Make ``index`` this tab's sample: load it (stepping past broken samples in the
        direction of travel), lay out the panels, draw what is cached and queue the rest."""
        with self.lock, self.client.atomic():  # one batch: the browser applies it in one frame
            if len(self.app.store) == 0:
                where = f" in `{self.app.watch.folder}`" if self.app.watch is not None else ""
                self.status.content = f"no samples yet{where}" + (" — waiting for frames" if where else "")
                return
            t0 = time.perf_counter()
            order = self.order or list(range(len(self.app.store)))
            errors: list[str] = []

            def loads(i: int) -> bool:
                try:
                    self.app.store.get(i)
                    return True
                except SampleLoadError as exc:
                    msg = f"`{exc.sample_id}`: {exc.message}"
                    if msg not in errors:
                        errors.append(msg)
                    return False

            target = index if loads(index) else browse.next_loadable(
                order, index, direction if direction else 1, loads)
            if errors:
                self.skipped = "⚠ could not load " + "; ".join(errors[:3])
                self.error_md.content = self.skipped
                try:
                    self.client.add_notification("Sample failed to load", errors[0][:300], color="red",
                                                 auto_close_seconds=6.0)
                except Exception:
                    traceback.print_exc()
            else:
                self.error_md.content = ""
            if target is None:
                self.status.content = "no sample of this dataset could be loaded"
                return
            sample = self.app.store.get(target)
            self.load_ms = self.app.store.load_ms.get(sample.id)
            self.view.index = target
            self.view.seq += 1
            if not keep_selection:
                self.view.selected = None
            self.sample = sample
            self._syncing = True
            try:
                self.slider.value = target
            finally:
                self._syncing = False
            self.app.worker.submit(target, self.view.models)
            self._prefetch(target)
            self._draw_sample(sample)
            for m in self.view.models:
                self.draw_model(m, gt_grippers=False)
            self._redraw_cloud()
            self._redraw_highlight()
            self.draw_ms = (time.perf_counter() - t0) * 1e3
            self._publish_status()

    def prepare(self, index: int, sample_id: str) -> None:
        """Draw thread: make the textures of a sample the worker has just run on (the tab's
        next one, prefetched), so that stepping to it sends cached bytes and computes nothing."""
        if (self.sample is not None and self.sample.id == sample_id) or sample_id in self._prepared:
            return
        try:
            sample = self.app.store.get(index)
        except SampleLoadError:
            return
        if sample.id != sample_id:
            return
        self._prepared.add(sample_id)
        if len(self._prepared) > 256:
            self._prepared.clear()
        cloud = self.panel("cloud") if self._layout_key is not None and self._layout_key[0] == sample.shape else None
        K = intrinsics_of(sample) if sample.depth is not None else None
        burn = gtdisplay.burn_rows(sample.grasps, self.view.gt_mode) if self.view.show_gt else None
        panel_data(self.app.textures, sample, self.tex_side, burn=burn,
                   cloud_plane=None if cloud is None else cloud.plane, K=K)

    def _prefetch(self, index: int) -> None:
        """Queue the neighbours in this tab's order behind the current one, the next first,
        then the previous (so *N* and *P* both land on cached predictions and textures: the
        draw thread prepares a prefetched sample's textures when its results arrive)."""
        if not self.order:
            return
        for delta in (+1, -1):
            nb = browse.step(self.order, index, delta)
            if nb != index:
                self.app.worker.submit(nb, self.view.models, front=False)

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

    def zoom_changed(self, world_per_px: float, side: int) -> None:
        """Camera moved (2D): keep edit handles a fixed screen size; resend the panels' images
        at the texture size this zoom can show (only when it crosses a size bucket)."""
        if self.editor is not None and hasattr(self.editor, "set_world_per_pixel"):
            self.editor.set_world_per_pixel(world_per_px)
        if side == self.tex_side:
            return
        with self.lock, self.client.atomic():
            self.tex_side = side
            if self.sample is not None:
                self._draw_sample(self.sample)
        self.client.flush()

    def notify(self, title: str, body: str) -> None:
        try:
            self.client.add_notification(title, body, color="yellow", auto_close_seconds=5.0)
        except Exception:
            traceback.print_exc()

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

    def on_prediction(self, index: int, sample_id: str, model: str) -> None:
        """Worker thread: ``model`` finished on ``sample_id``; draw it if this tab shows it."""
        with self.lock, self.client.atomic():  # one batch: the browser applies it in one frame
            live = (self.app.watch is not None and self.view.follow_live
                    and (self.sample is None or index > self.view.index)
                    and index < len(self.app.store) and self.app.store.sample_id(index) == sample_id)
            if live and self._all_ready(index):
                self.show(index)
                return
            if self.sample is None or self.sample.id != sample_id or model not in self.view.models:
                self._refresh_samples_table()
                return
            t0 = time.perf_counter()
            self.draw_model(model)
            self.verdict_ui.sync_scale()
            if self.view.cloud_color.startswith(f"{model}:"):
                self._redraw_cloud()
            self.draw_ms = (time.perf_counter() - t0) * 1e3
            self._publish_status()

    def _publish_status(self) -> None:
        """Flush the scene first, then update the texts: once the status says "ready", the
        browser has received every overlay it counts (messages arrive in order)."""
        sample = self.sample
        if sample is None:
            return
        self.client.flush()
        ready = sum(1 for m in self.view.models if self.app.prediction(sample.id, m) is not None
                    or self.app.prediction_error(sample.id, m) is not None)
        verdicts: dict[str, ImageVerdict | str | None] = {}
        for m in self.view.models:
            err = self.app.prediction_error(sample.id, m)
            verdicts[m] = err if err is not None else self.app.verdict(sample, m)
        self.metrics_md.content = summary.metrics_markdown(verdicts, self.view.models, threshold=self.view.threshold)
        self.verdict_ui.refresh()
        self.latency_md.content = summary.latency_markdown(
            self.load_ms, self.draw_ms, self.predictions(),
            {m: self.app.queue_ms.get((sample.id, m), float("nan")) for m in self.view.models},
            self.view.models)
        self._refresh_samples_table()
        self.status.content = summary.status_markdown(self.view.index, len(self.app.store), sample.id, ready,
                                                      len(self.view.models), summary.warnings_note(sample.warnings))

    def _refresh_samples_table(self) -> None:
        pos = self.order.index(self.view.index) if self.view.index in self.order else 0
        self.samples_md.content = summary.samples_markdown(
            self.order, pos, self.app.tables.ids(), self.view.models, self.app.best_ious(),
            self.app.store.errors)
        if self.sample is not None:
            self.samples_table.show_row_of(self.sample.id)

    # -- picking ---------------------------------------------------------------------------
    def on_image_click(self, panel: layout.Panel, event) -> None:
        uv = panel.plane.ray_to_pixel(event.ray_origin, event.ray_direction)
        if uv is None:
            return
        self.pick(panel, uv, event)

    def pick(self, panel: layout.Panel, uv: np.ndarray, event=None) -> tuple[str, int] | None:
        """Select the rectangle nearest pixel ``uv`` on ``panel`` and highlight its gripper."""
        with self.lock:
            if self.sample is None:
                return None
            if panel.kind in ("rgb", "depth"):
                if panel.kind == "rgb":
                    for listener in list(self.click_listeners):
                        listener(uv, event)
                    if self.editor is not None and hasattr(self.editor, "on_click"):
                        self.editor.on_click(uv, event)
                source, grasps = "gt", self.sample.grasps
            elif panel.kind == "model" and panel.model is not None:
                pred = self.app.prediction(self.sample.id, panel.model)
                if pred is None:
                    return None
                source, grasps = panel.model, pred.grasps[: self.view.top_k]
            else:
                return None
            i = layout.nearest_rect(grasps, uv)
            self.view.selected = None if i is None else (source, i)
            self._redraw_highlight()
            self.client.flush()
            return self.view.selected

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

    def close(self) -> None:
        if self.editor is not None and hasattr(self.editor, "close"):
            try:
                self.editor.close()
            except Exception:
                traceback.print_exc()


_SPLIT_CACHE: dict[tuple[int, int], tuple[object, dict[str, list[int]], dict[str, np.ndarray]]] = {}
_SPLIT_LOCK = threading.Lock()


def split_options(dataset: Dataset) -> list[str]:
    """Splits the browser offers for ``dataset``: ``all``, ``train`` and ``test``."""
    return ["all", *sorted(_splits(dataset))]


def split_indices(dataset: Dataset, split: str) -> np.ndarray | None:
    """The sorted indices of ``split`` (None for ``all``): one shared array per dataset, so a
    tab that connects or changes split costs no time in proportion to the dataset size."""
    if split == "all":
        return None
    _splits(dataset)
    return _SPLIT_CACHE[_split_key(dataset)][2].get(split, np.zeros(0, np.int64))


def _split_key(dataset: Dataset) -> tuple[int, int]:
    # The label store's wrapper (LabeledDataset.base) has the objects of what it wraps: one
    # computation for both, not a second one when the first tab installs the wrapper.
    while (base := getattr(dataset, "base", None)) is not None and len(base) == len(dataset):
        dataset = base
    return (id(dataset), len(dataset))


def _splits(dataset: Dataset) -> dict[str, list[int]]:
    """train/test indices by the data layer's rules (object-wise where objects are known,
    else GR-ConvNet's image-wise 90 %), computed once per dataset object and length."""
    from cmacf_viz.data.splits import viewer_splits

    key = _split_key(dataset)
    with _SPLIT_LOCK:  # the app computes it in the background at start; a tab waits for that
        if key in _SPLIT_CACHE:
            return _SPLIT_CACHE[key][1]
        if len(_SPLIT_CACHE) >= 8:  # a few datasets at a time (tests make many); the oldest go
            _SPLIT_CACHE.pop(next(iter(_SPLIT_CACHE)))
        lists = viewer_splits(dataset)
        # The dataset is kept with its entry so that its id cannot be reused by another one.
        _SPLIT_CACHE[key] = (dataset, lists, {k: np.asarray(v, dtype=np.int64) for k, v in lists.items()})
        return lists
