"""The clickable samples/triage table in viser's GUI: filters, sort, saved views, one page of
row buttons (viser 1.1 has no table widget).

Only one page of GUI elements ever exists: ``page_size`` row buttons made once and relabelled
when the page, the sort or the filters change (a click on a row opens that sample). Everything
that depends on the number of rows is numpy in :mod:`cmacf_viz.app.table` /
:mod:`cmacf_viz.app.triage_table`; the table itself is built once per source of results and
shared by every tab (:class:`TableSource`).
"""

from __future__ import annotations

import threading
import traceback
from collections.abc import Callable, Sequence
from dataclasses import replace
from typing import Any

import numpy as np
import numpy.typing as npt

from cmacf_viz.app.triage_table import ModelColumns, TriageTable
from cmacf_viz.labels import triage

ANY = "(any)"
VIEW_ORDER = "(view order)"
PAGE_SIZE = 10


class TableSource:
    """The app-wide table: dataset ids + the per-model result columns of every source
    (``--results`` folders, the in-app evaluation, CSV files), built lazily once per change."""

    def __init__(self, ids_of: Callable[[], Sequence[str]], object_ids_of: Callable[[], Sequence[str | None]],
                 splits_of: Callable[[], dict[str, list[int]]] | None = None) -> None:
        self.ids_of, self.object_ids_of, self.splits_of = ids_of, object_ids_of, splits_of
        self.sources: dict[str, list[ModelColumns]] = {}
        self.labels_info: Callable[[], tuple[dict[str, list], list[str]]] | None = None
        self.version = 0
        self._built: tuple[tuple[int, int, int], TriageTable] | None = None
        self._lock = threading.Lock()
        self._build_lock = threading.RLock()

    @classmethod
    def for_app(cls, app: Any, results: Any = None) -> TableSource:
        """The table of a :class:`~cmacf_viz.app.viewer.ViewerApp` over its (replaceable) dataset;
        ``results``: a :class:`~cmacf_viz.app.stored.LoadedResults` to fill it with at once."""
        def object_ids() -> Sequence[str | None]:
            ds = app.store.dataset
            f = getattr(ds, "object_ids", None)
            return f() if callable(f) else [ds.object_id(i) for i in range(len(ds))]

        def splits() -> dict[str, list[int]]:
            from cmacf_viz.app.viewer import _splits

            try:
                return _splits(app.store.dataset)
            except Exception:  # a dataset without a split rule: no split column
                return {}

        src = cls(lambda: app.store.dataset.ids, object_ids, splits)
        src._app = app
        if results is not None:
            src.set_source("results", results.columns)
        return src

    def ids(self) -> Sequence[str]:
        """The dataset's ids, listed once per dataset object and length (``dataset.ids``
        builds a new list on every call)."""
        app = getattr(self, "_app", None)
        ds = app.store.dataset if app is not None else None
        key = (id(ds), len(ds)) if ds is not None else None
        cached = getattr(self, "_ids", None)
        if cached is None or cached[0] != key:
            cached = (key, list(self.ids_of()))
            self._ids = cached
        return cached[1]

    def set_source(self, name: str, columns: Sequence[ModelColumns]) -> None:
        """Replace one source's columns (a model label seen in several sources: the latest wins)."""
        with self._lock:
            self.sources[name] = list(columns)
            self.version += 1

    def labels_changed(self, sample_id: str | None = None) -> None:
        """Labels were edited: suspects and flags are recomputed on the next look, and results
        computed elsewhere (``results`` source) are marked stale for that sample."""
        with self._lock:
            if sample_id is not None and self.sources.get("results"):
                row = self._built[1].table.row_of_id(sample_id) if self._built is not None else None
                if row is None:
                    ids = self.ids()
                    row = ids.index(sample_id) if sample_id in ids else None
                for c in self.sources["results"] if row is not None else ():
                    if c.has[row] and "labels" not in str(c.stale[row]).split(","):
                        c.stale = c.stale.astype(object)
                        c.stale[row] = "labels" if not c.stale[row] else f"{c.stale[row]},labels"
                        c.stale = c.stale.astype(str)
            self.version += 1

    @property
    def has_results(self) -> bool:
        return any(self.sources.values())

    def get(self) -> TriageTable:
        with self._build_lock:  # one build at a time: a tab waits for the app's, not a second one
            return self._get()

    def _get(self) -> TriageTable:
        ids = self.ids()
        with self._lock:
            version = (self.version, len(ids), id(ids))
            if self._built is not None and self._built[0] == version:
                return self._built[1]
            by_label: dict[str, ModelColumns] = {}
            for cols in self.sources.values():
                for c in cols:
                    by_label[c.label] = c
        # Lint and flags only matter next to results (suspects, the triage): a samples table
        # without results does not read label files when a tab connects.
        lint, flagged = self.labels_info() if self.labels_info is not None and by_label else ({}, [])
        splits = self.splits_of() if self.splits_of is not None else None
        t = TriageTable.build(ids, list(by_label.values()), object_ids=self.object_ids_of(),
                              splits=splits, lint=lint, flagged=flagged)
        with self._lock:
            self._built = (version, t)
        return t


class TablePanel:
    """One tab's table (in the current GUI folder): filters, sort, pages, row buttons.

    ``results_only``: rows without any result are hidden (the triage); otherwise every sample
    is a row (the samples list). ``views``: builtin + saved views (a dropdown and "save view")."""

    def __init__(self, gui: Any, source: TableSource, on_open: Callable[[int, str], None], *,
                 results_only: bool, saved: triage.SavedViews | None = None, page_size: int = PAGE_SIZE,
                 title: str = "samples", on_order: Callable[[list[str]], None] | None = None) -> None:
        self.gui, self.source, self.on_open = gui, source, on_open
        self.results_only, self.saved, self.page_size, self.title = results_only, saved, page_size, title
        self.on_order = on_order
        self.page = 0
        self.current_id: str | None = None
        self.order: npt.NDArray[np.int64] = np.zeros(0, np.int64)
        self._table: TriageTable | None = None
        self._version = -1
        self._syncing = False
        self._lock = threading.RLock()
        self._shown: list[tuple[int, str]] = []
        self._build()

    # -- GUI -------------------------------------------------------------------------------------
    def _build(self) -> None:
        gui = self.gui
        self.w_view = None
        if self.saved is not None:
            names = [v.name for v in triage.BUILTIN_VIEWS] + self.saved.names()
            self.w_view = gui.add_dropdown("view", options=tuple(names), initial_value=names[0])
        self.w_sort = gui.add_dropdown("sort by", options=(VIEW_ORDER,) if self.saved is not None else ("#",),
                                       initial_value=VIEW_ORDER if self.saved is not None else "#")
        self.w_desc = gui.add_checkbox("descending", False)
        self.w_object = gui.add_text("object", "")
        self.w_reason = gui.add_dropdown("reason", options=(ANY, *triage_reasons()), initial_value=ANY)
        self.w_model = gui.add_dropdown("model", options=(ANY,), initial_value=ANY)
        self.w_fail = gui.add_checkbox("failures only", False)
        self.w_dis = gui.add_checkbox("models disagree", False)
        self.w_stale = gui.add_checkbox("stale results only", False)
        self.w_name = self.w_save = None
        if self.saved is not None:
            self.w_name = gui.add_text("save view as", "")
            self.w_save = gui.add_button("save view")
        self.w_head = gui.add_markdown("")
        self.w_pages = gui.add_button_group("page", options=("◀ prev", "next ▶"))
        self.w_rows = [gui.add_button("…", visible=False) for _ in range(self.page_size)]
        self.w_detail = gui.add_markdown("")
        for k, b in enumerate(self.w_rows):
            b.on_click(lambda _e, k=k: self.click(k))
        for w in (self.w_sort, self.w_desc, self.w_reason, self.w_model, self.w_fail, self.w_dis, self.w_stale):
            w.on_update(lambda _e: self._changed())
        self.w_object.on_update(lambda _e: self._changed())
        if self.w_view is not None:
            self.w_view.on_update(lambda _e: self._view_picked())
        if self.w_save is not None:
            self.w_save.on_click(lambda _e: self.save_view())
        self.w_pages.on_click(lambda e: self.turn(-1 if str(e.target.value).startswith("◀") else 1))

    # -- state <-> view --------------------------------------------------------------------------
    def base_view(self) -> triage.View:
        if self.w_view is None:
            return triage.View("samples", sort="index")
        name = self.w_view.value
        for v in triage.BUILTIN_VIEWS:
            if v.name == name:
                return v
        return self.saved.get(name) if self.saved is not None else triage.View(name)

    def current_view(self) -> triage.View:
        """The base view with this panel's filters and sort applied on top."""
        t = self._table
        base = self.base_view()
        col = self._sort_key()
        model = None if self.w_model.value == ANY else str(self.w_model.value)
        reasons = base.reasons if self.w_reason.value == ANY else (str(self.w_reason.value),)
        return replace(base, column=col, descending=bool(self.w_desc.value), model=model or base.model,
                       reasons=reasons, failures_only=base.failures_only or bool(self.w_fail.value),
                       disagreement_only=base.disagreement_only or bool(self.w_dis.value),
                       object_id=str(self.w_object.value).strip() or base.object_id,
                       stale_only=base.stale_only or bool(self.w_stale.value)) if t is not None else base

    def _sort_key(self) -> str:
        title = str(self.w_sort.value)
        if title in (VIEW_ORDER,):
            return ""
        t = self._table
        if t is None:
            return ""
        for key, col in t.table.columns.items():
            if col.title == title:
                return "" if key == "index" and self.saved is None and not self.w_desc.value else key
        return ""

    def _view_picked(self) -> None:
        """A view was chosen: its own sort/filters replace the panel's."""
        if self._syncing:
            return
        v = self.base_view()
        self._syncing = True
        try:
            self.w_reason.value = ANY
            self.w_model.value = v.model if v.model and v.model in self.w_model.options else ANY
            self.w_fail.value = self.w_dis.value = self.w_stale.value = False
            self.w_object.value = v.object_id
            self.w_desc.value = v.descending
            title = self._title_of(v.column) if v.column else VIEW_ORDER
            self.w_sort.value = title if title in self.w_sort.options else VIEW_ORDER
        finally:
            self._syncing = False
        self._changed()

    def _title_of(self, key: str) -> str:
        t = self._table
        return t.table.columns[key].title if t is not None and key in t.table.columns else VIEW_ORDER

    def save_view(self) -> str | None:
        """Save the current filter + sort under the typed name; the view dropdowns of every
        panel sharing the same saved views learn it when they next refresh."""
        if self.saved is None or self.w_name is None:
            return None
        name = str(self.w_name.value).strip()
        if not name:
            self._note("_type a name in 'save view as' first_")
            return None
        self.saved.save(replace(self.current_view(), name=name))
        names = [v.name for v in triage.BUILTIN_VIEWS] + self.saved.names()
        self._syncing = True
        try:
            assert self.w_view is not None
            self.w_view.options = tuple(names)
            self.w_view.value = name
        finally:
            self._syncing = False
        return name

    # -- data ------------------------------------------------------------------------------------
    def refresh(self, *, keep_page: bool = False) -> None:
        """Rebuild the order if the table or the filters changed, redraw the page."""
        with self._lock:
            try:
                t = self.source.get()
            except Exception as exc:  # a bad source must not take the tab down
                traceback.print_exc()
                self._note(f"⚠ table unavailable: {exc}")
                return
            if self._version != self.source.version or self._table is not t:
                self._table = t
                self._version = self.source.version
                self._sync_options(t)
            self.order = t.order(self.current_view(), results_only=self.results_only)
            self._pos = np.full(len(t.table), -1, dtype=np.int64)  # row -> position in the order
            self._pos[self.order] = np.arange(len(self.order))
            if not keep_page:
                self.page = 0
            self._draw()
            if self.on_order is not None:
                try:
                    self.on_order(t.ids_of(self.order))
                except Exception:
                    traceback.print_exc()

    def _sync_options(self, t: TriageTable) -> None:
        self._syncing = True
        try:
            titles = [c.title for k, c in t.table.columns.items() if not (k == "index" and self.saved is not None)]
            opts = ((VIEW_ORDER,) if self.saved is not None else ()) + tuple(titles)
            cur = self.w_sort.value
            self.w_sort.options = opts
            self.w_sort.value = cur if cur in opts else opts[0]
            mopts = (ANY, *t.labels)
            cur = self.w_model.value
            self.w_model.options = mopts
            self.w_model.value = cur if cur in mopts else ANY
            if self.w_view is not None and self.saved is not None:
                names = tuple([v.name for v in triage.BUILTIN_VIEWS] + self.saved.names())
                if tuple(self.w_view.options) != names:
                    cur = self.w_view.value
                    self.w_view.options = names
                    self.w_view.value = cur if cur in names else names[0]
        finally:
            self._syncing = False

    def _changed(self) -> None:
        if not self._syncing:
            self.refresh()

    def turn(self, delta: int) -> None:
        with self._lock:
            self.page += delta
            self._draw()

    def show_row_of(self, sample_id: str) -> None:
        """Mark ``sample_id`` as the open sample (and turn to its page when it is in the order)."""
        with self._lock:
            self.current_id = sample_id
            t = self._table
            if t is not None:
                row = t.table.row_of_id(sample_id)
                pos = getattr(self, "_pos", None)
                p = None if row is None or pos is None or row >= len(pos) or pos[row] < 0 \
                    else int(pos[row]) // self.page_size
                if p is not None and p != self.page:
                    self.page = p
                    self._draw()
                    return
            self._label_rows()

    def click(self, k: int) -> None:
        """Row button ``k`` of the page: open that sample."""
        with self._lock:
            if k >= len(self._shown):
                return
            row, sid = self._shown[k]
        self.on_open(row, sid)

    # -- drawing ---------------------------------------------------------------------------------
    def _columns(self, t: TriageTable) -> list[str]:
        cols = ["id"]
        for m in t.labels:
            cols += [f"pass:{m}", f"iou:{m}", f"dtheta:{m}", f"reason:{m}"]
        return cols

    def _draw(self) -> None:
        t = self._table
        if t is None:
            return
        view = self.current_view()
        cols = self._columns(t)
        extra = view.column if view.column and view.column not in (*cols, "index") else ""
        pg = t.table.page(self.order, self.page, self.page_size, cols + ([extra] if extra else []))
        self.page = pg.number
        self._shown = [(r, str(t.table.ids[r])) for r in pg.rows]
        self._labels = []
        self._hints = []
        for r, cells in zip(pg.rows, pg.cells, strict=True):
            label, hint = self._row_text(t, r, cells, extra)
            self._labels.append(label)
            self._hints.append(hint)
        sort = (self._title_of(view.column) + (" ↓" if view.descending else " ↑")) if view.column else (
            view.sort if self.saved is not None else "#")
        if not pg.total:
            head = f"**0 {self.title}**" + ("" if t.labels or not self.results_only else
                                             " · no results yet: evaluate the dataset or start with --results")
        else:
            head = (f"**{pg.total} {self.title}** · sorted by {sort} · page {pg.number + 1}/{pg.count} "
                    f"(rows {pg.start + 1}–{pg.start + len(pg.rows)})")
        if t.labels:
            head += (f"\n\nrow: # · id · ✓/✗ and best IoU per model ({', '.join(t.labels)})"
                     + (f" · {self._title_of(extra)}" if extra else "") + "; click a row to open it")
        self.w_head.content = head
        self._label_rows()

    def _row_text(self, t: TriageTable, row: int, cells: tuple[str, ...], extra: str) -> tuple[str, str]:
        """A row's button label (short: one line of the panel) and its full text (everything)."""
        cols = t.table.columns
        sid = cells[0]
        label = [f"{int(cols['index'].values[row])} · {sid}"]
        hint = [sid]
        obj = str(cols["object"].values[row])
        if obj:
            hint.append(f"object {obj}" + (f", view {cols['view'].values[row]}" if cols["view"].values[row] else ""))
        rest = cells[1:1 + 4 * len(t.labels)]
        marks, ious = [], []
        for j, m in enumerate(t.labels):
            ok, iou, ang, reason = rest[4 * j:4 * j + 4]
            if iou != "–" or reason:
                marks.append(ok)
                ious.append(iou)
                hint.append(f"{m} {ok} IoU {iou} Δθ {ang} {reason}")
            else:
                marks.append("·")
        if any(x != "·" for x in marks):
            label.append("".join(marks) + " " + " ".join(ious))
        if extra:
            label.append(f"{cells[-1]}")
            hint.append(f"{self._title_of(extra)}: {cells[-1]}")
        sus, stale = (str(cols[k].values[row]) for k in ("suspect", "stale"))
        if sus:
            label.append("⚑ suspect")
            hint.append(f"label suspect: {sus}")
        if stale:
            label.append("⚠ stale")
            hint.append(f"stale: {stale}")
        return " · ".join(label), " · ".join(hint)

    def detail(self, sample_id: str) -> str:
        """The open sample's row in full: one line per model (what a page row cannot fit)."""
        t = self._table
        row = None if t is None else t.table.row_of_id(sample_id)
        if t is None or row is None or not t.labels:
            return ""
        c = t.table.columns
        lines = [f"**open:** `{sample_id}`" + (f" · object `{c['object'].values[row]}`" if c["object"].values[row]
                                              else ""),
                 "", "| model | pass | IoU | Δθ | reason |", "|---|---|---|---|---|"]
        for m in t.labels:
            f = [c[f"{k}:{m}"] for k in ("pass", "iou", "dtheta", "reason")]
            lines.append(f"| {m} | " + " | ".join(x.fmt(x.values[row]) for x in f) + " |")
        sus, stale = str(c["suspect"].values[row]), str(c["stale"].values[row])
        if sus:
            lines.append(f"\nlabel suspect: {sus}")
        if stale:
            lines.append(f"\n⚠ stale: {stale}")
        return "\n".join(lines)

    def _label_rows(self) -> None:
        labels = getattr(self, "_labels", [])
        for k, b in enumerate(self.w_rows):
            if k < len(self._shown):
                text = ("▶ " if self._shown[k][1] == self.current_id else "") + labels[k]
                if b.label != text:
                    b.label = text
                # No ``hint`` (tooltip) on the rows: ten Mantine tooltips kept SwiftShader Chromium
                # from settling a frame for screenshots (tests/app/test_browser.py); the open row
                # is shown in full under the page instead, and ``self._hints`` keeps the text.
                if not b.visible:
                    b.visible = True
            elif b.visible:
                b.visible = False
        text = self.detail(self.current_id) if self.current_id else ""
        if self.w_detail.content != text:
            self.w_detail.content = text

    def _note(self, text: str) -> None:
        self.w_head.content = text

    def remove(self) -> None:
        for w in [self.w_view, self.w_sort, self.w_desc, self.w_object, self.w_reason, self.w_model, self.w_fail,
                  self.w_dis, self.w_stale, self.w_name, self.w_save, self.w_head, self.w_pages, *self.w_rows, self.w_detail]:
            if w is not None:
                w.remove()


def triage_reasons() -> tuple[str, ...]:
    return ("ok", *triage.FAILURE_REASONS)
