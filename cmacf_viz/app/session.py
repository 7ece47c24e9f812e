"""One browser tab of the viewer (:class:`ClientSession`): its view state and the callbacks that
change it (browse, show a sample, a model's result arriving, picking, status texts). Created by
:class:`cmacf_viz.app.viewer.ViewerApp`, one per connected tab; callbacks stay thin and call the
pure modules (:mod:`layout`, :mod:`browse`, :mod:`summary`). Its GUI is built by
:mod:`session_gui`, its scene drawn by :mod:`session_draw`; the per-dataset splits the sample
browser offers are in :mod:`splits_cache` (all re-exported here and from :mod:`viewer`).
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
    gtdisplay,
    layout,
    render,
    space3d,
    summary,
)
from cmacf_viz.app import stored as stored_results
from cmacf_viz.app.navigator import GUI_WIDTH_PX, viewport_size  # noqa: F401 - re-exported
from cmacf_viz.app.session_draw import (  # noqa: F401 - re-exported: imported from here and from viewer
    CLOUD_FLATTEN_2D,
    MAX_GT_ON_MODEL_PANEL,
    SessionDrawing,
    intrinsics_of,
)
from cmacf_viz.app.session_gui import FOV, SessionGui  # noqa: F401 - FOV re-exported
from cmacf_viz.app.splits_cache import (  # noqa: F401 - re-exported: imported from here and from viewer
    _SPLIT_CACHE,
    _SPLIT_LOCK,
    _split_key,
    _splits,
    split_indices,
    split_options,
)
from cmacf_viz.app.state import (
    HEATMAP_KINDS,
    SampleLoadError,
    ViewState,
)
from cmacf_viz.app.textures import panel_data
from cmacf_viz.core.camera import Intrinsics
from cmacf_viz.core.metric import ImageVerdict
from cmacf_viz.data.sample import Sample

if TYPE_CHECKING:  # the app creates sessions and followers; only its type is needed here
    from cmacf_viz.app.viewer import ViewerApp


class ClientSession(SessionGui, SessionDrawing):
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

    def close(self) -> None:
        if self.editor is not None and hasattr(self.editor, "close"):
            try:
                self.editor.close()
            except Exception:
                traceback.print_exc()
