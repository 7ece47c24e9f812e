"""The verdict part of one tab: threshold selector, legend, colour bar, pass/fail overlays and
what a click on a rectangle says about its match.

One :class:`VerdictUI` per :class:`~cmacf_viz.app.viewer.ClientSession`, created inside its
GUI build; the session calls :meth:`draw_panel` from ``draw_model``, :meth:`heat_kwargs` for the
heatmap, :meth:`selection_text` from its highlight redraw and :meth:`refresh` with its status.
Callbacks stay thin: the verdicts are :mod:`cmacf_viz.core.matches`, the drawing data
:mod:`cmacf_viz.app.verdicts`, the HTML :mod:`cmacf_viz.app.legend`.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from cmacf_viz.app import colormaps, legend, render, verdict_render
from cmacf_viz.app.verdicts import (
    THRESHOLD_OPTIONS,
    PanelVerdicts,
    gt_markdown,
    panel_verdicts,
    prediction_markdown,
)
from cmacf_viz.core.matches import Match

if TYPE_CHECKING:
    from cmacf_viz.app.layout import Panel
    from cmacf_viz.app.viewer import ClientSession
    from cmacf_viz.core.prediction import Prediction
    from cmacf_viz.data.sample import Sample


def entry_label(entry: Any) -> str:
    """The name a model instance is shown by (its label once instances carry one)."""
    return str(getattr(entry, "label", None) or entry.name)


class VerdictUI:
    """Builds its GUI where it is created (a folder of the session's control panel)."""

    def __init__(self, session: ClientSession) -> None:
        self.s = session
        gui = session.gui
        self._seq_cmap = session.view.cmap if session.view.cmap in colormaps.SEQUENTIAL else "viridis"
        self._label_handles: dict[str, dict] = {}
        self._spans: dict[str, tuple] = {}  # model -> the heat scale its heatmap was drawn with
        self._legend = self._bar = ""
        with gui.add_folder("Verdicts & legend"):
            self.threshold_dd = gui.add_dropdown("pass if IoU >", options=THRESHOLD_OPTIONS,
                                                 initial_value=f"{session.view.threshold:.2f}")
            self.legend_html = gui.add_html("")
            self.colorbar_html = gui.add_html("")
        self.threshold_dd.on_update(lambda _: self.set_threshold(float(self.threshold_dd.value)))
        session.heat_dd.on_update(lambda _: self._cmap_follows(session.heat_dd.value))
        session.cmap_dd.on_update(lambda _: self.refresh())
        self._cmap_follows(session.view.heatmap)

    # -- callbacks -------------------------------------------------------------------------
    def set_threshold(self, threshold: float) -> None:
        s = self.s
        with s.lock:
            s.view.threshold = threshold
            if s.sample is None:
                return
            with s.client.atomic():
                for m in s.view.models:
                    s.draw_model(m, gt_grippers=False)
                s._redraw_highlight()
                s._publish_status()

    def _cmap_follows(self, kind: str) -> None:
        """The colormap selector names what is drawn: cyclic tables for angle, sequential ones
        otherwise (the sequential choice is kept for when the heatmap switches back)."""
        s = self.s
        cyclic = kind == "angle"
        options = colormaps.CYCLIC if cyclic else colormaps.SEQUENTIAL
        if tuple(s.cmap_dd.options) == tuple(options):
            self.refresh()
            return
        if not cyclic:
            s.view.cmap = self._seq_cmap
        elif s.view.cmap in colormaps.SEQUENTIAL:
            self._seq_cmap = s.view.cmap
        was = s._syncing
        s._syncing = True  # the viewer's cmap callback must not redraw half-switched state
        try:
            s.cmap_dd.options = options
            s.cmap_dd.value = legend.drawn_cmap(kind, s.view.cmap)
        finally:
            s._syncing = was
        self.refresh()

    # -- drawing ---------------------------------------------------------------------------
    def _scale(self, kind: str | None = None, cmap: str | None = None) -> legend.ColorScale | None:
        s = self.s
        maps = [p.maps for p in s.predictions().values()]
        return legend.heat_scale(kind or s.view.heatmap, cmap or s.view.cmap, maps)

    def heat_kwargs(self, model: str) -> dict:
        """Arguments for :func:`colormaps.heatmap_rgba`: the drawn table and the range shared by
        every model panel (recorded, so :meth:`sync_scale` can tell a stale panel)."""
        s = self.s
        scale = self._scale()
        out: dict = {"cmap": legend.drawn_cmap(s.view.heatmap, s.view.cmap)}
        if scale is not None and scale.kind == "quality":
            out["quality_span"] = (scale.vmin, scale.vmax)
        elif scale is not None and scale.kind == "width":
            out["width_max"] = scale.vmax
        self._spans[model] = (s.view.heatmap, out.get("quality_span"), out.get("width_max"))
        return out

    def sync_scale(self) -> None:
        """After a model's result arrived: redraw the panels whose heatmap used another range
        (a later model's maps reached past it), so one colour means one value on every panel."""
        s = self.s
        scale = self._scale()
        if scale is None:
            return
        want = (s.view.heatmap, (scale.vmin, scale.vmax) if scale.kind == "quality" else None,
                scale.vmax if scale.kind == "width" else None)
        for m in s.view.models:
            if m in self._spans and self._spans[m] != want:
                s.draw_model(m, gt_grippers=False)

    def draw_panel(self, panel: Panel, sample: Sample, pred: Prediction) -> PanelVerdicts | None:
        """Pass/fail outlines of the drawn predictions, the GT they matched and its labels."""
        s = self.s
        prefix = render.panel_prefix(panel)
        for name in verdict_render.node_names(prefix, s.app.max_top_k):
            s._panel_nodes.setdefault(panel.key, set()).add(name)
        s.scene.remove_by_name(f"{prefix}/rects")  # the single-colour outline of before
        model = panel.model
        matches = s.app.grasp_matches(sample, model) if model is not None else None
        if matches is None:
            return None
        pv = panel_verdicts(matches, s.view.top_k, s.view.threshold)
        verdict_render.draw_predictions(s.scene, prefix, pred.grasps[: s.view.top_k], pv, panel.plane)
        self._label_handles[panel.key] = verdict_render.draw_matched_gt(
            s.scene, prefix, sample.grasps, pv, panel.plane, self._label_handles.get(panel.key, {}),
            s.app.max_top_k, visible=s.view.show_gt)
        return pv

    def forget_layout(self) -> None:
        """The panels were rebuilt: label handles of removed nodes are stale."""
        self._label_handles.clear()
        self._spans.clear()

    # -- clicks ----------------------------------------------------------------------------
    def selection_text(self) -> str:
        """The verdict part of the selection panel for the selected rectangle, and the dashed
        highlight of its match on the other side ("" and no highlight without a selection)."""
        s = self.s
        sel, sample = s.view.selected, s.sample
        if sel is None or sample is None:
            verdict_render.draw_match_highlight(s.scene, [])
            return ""
        source, i = sel
        t = s.view.threshold
        items = []
        if source == "gt":
            per: dict[str, Match | None] = {}
            for m in s.view.models:
                matches = s.app.grasp_matches(sample, m)
                label = entry_label(s.app.entry(m))
                if matches is None or i >= matches.n_gt:
                    per[label] = None
                    continue
                match = matches.gt(i, t, top_n=s.view.top_k)
                per[label] = match
                panel, pred = s.panel(f"model/{m}"), s.app.prediction(sample.id, m)
                if match.other >= 0 and panel is not None and pred is not None:
                    items.append((panel.plane, pred.grasps[match.other]))
            text = gt_markdown(i, per, t)
        else:
            matches = s.app.grasp_matches(sample, source)
            if matches is None or i >= matches.n_pred:
                verdict_render.draw_match_highlight(s.scene, [])
                return ""
            match = matches.pred(i, t)
            if match.other >= 0:
                for key in (f"model/{source}", "gt"):
                    panel = s.panel(key)
                    if panel is not None:
                        items.append((panel.plane, sample.grasps[match.other]))
            text = prediction_markdown(match, int(matches.gt_valid.sum()))
        verdict_render.draw_match_highlight(s.scene, items)
        return text

    # -- texts -----------------------------------------------------------------------------
    def refresh(self) -> None:
        """Legend and colour bar for what the tab shows now (sent only when they change)."""
        s = self.s
        models = [(entry_label(e), e.color) for e in s.app.models if e.name in s.view.models]
        text = legend.legend_html(models, s.view.threshold)
        if text != self._legend:
            self._legend = self.legend_html.content = text
        # From the widgets: this runs in their callbacks, before the view state follows them.
        bar = legend.colorbar_html(self._scale(s.heat_dd.value, s.cmap_dd.value))
        if bar != self._bar:
            self._bar = self.colorbar_html.content = bar
