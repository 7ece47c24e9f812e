"""The control panel of one tab: :class:`SessionGui` builds a :class:`~cmacf_viz.app.session.ClientSession`'s
GUI folders, controls and hotkeys and wires each to a thin session callback (the session's
``__init__`` calls ``_build_gui``; the callbacks and state live in :mod:`cmacf_viz.app.session`).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, Any

from cmacf_viz.app import browse, colormaps, gtdisplay, table_gui, verdict_view
from cmacf_viz.app import stored as stored_results
from cmacf_viz.app.navigator import Navigator
from cmacf_viz.app.splits_cache import split_options
from cmacf_viz.app.state import HEATMAP_KINDS

if TYPE_CHECKING:  # the session's types, for the declarations below
    from cmacf_viz.app.state import ViewState
    from cmacf_viz.app.viewer import ViewerApp

FOV = 1.0  # radians, the top-down camera's vertical field of view


class SessionGui:
    """Mixin of :class:`~cmacf_viz.app.session.ClientSession`: its GUI controls and their callbacks."""

    # What the controls call, defined by ClientSession and SessionDrawing (declared for type checkers).
    app: ViewerApp
    gui: Any
    view: ViewState
    _set: Callable[..., None]
    _toggle_model: Callable[[str], None]
    _refresh_visibility: Callable[[], None]
    show: Callable[..., None]
    _set_order: Callable[..., None]
    _from_slider: Callable[[], None]
    go: Callable[[int], None]
    jump: Callable[[str], None]
    cycle_heatmap: Callable[[], None]
    # Made here and read by SessionDrawing (declared there too: one type for both bases).
    verdict_ui: verdict_view.VerdictUI
    nav: Navigator
    gripper_cbs: dict[str, Any]
    point_size: Any
    selection_md: Any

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
