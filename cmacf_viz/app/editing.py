"""GT label editing in the viewer: select, drag handles, numeric fields, hotkeys, undo/redo,
review notes, training-target preview and the triage queue.

Plugs into :class:`cmacf_viz.app.viewer.ViewerApp` through ``editor_factory``:
:func:`make_editor_factory` opens one :class:`~cmacf_viz.labels.store.LabelStore` (journal,
versions, crash recovery) for the server and returns the per-tab factory. Every callback here
is a thin adapter: geometry lives in :mod:`cmacf_viz.labels.handles`, edit semantics in
:mod:`cmacf_viz.labels.state`, durability in the store. The "saved ✓" text is set only after
``LabelStore.edit`` returned, i.e. after the journal record was fsync'd.
"""

from __future__ import annotations

import math
import sys
import threading
from pathlib import Path
from typing import Any

import numpy as np

from cmacf_viz.app import layout
from cmacf_viz.app.badlines import BadLinePanel
from cmacf_viz.app.edit_handles import HANDLE_RADIUS, HandleMixin
from cmacf_viz.app.edit_keys import HOTKEYS, HotkeyMixin, cheat_sheet
from cmacf_viz.app.edit_ops import EditOpsMixin
from cmacf_viz.app.edit_triage import TriageMixin
from cmacf_viz.app.triage_eval import DatasetEvaluation, Progress
from cmacf_viz.core.jawgroups import JawGroups, jaw_groups
from cmacf_viz.data.sample import Dataset, Sample
from cmacf_viz.labels import handles as hg
from cmacf_viz.labels import triage
from cmacf_viz.labels.history import History
from cmacf_viz.labels.journal import JournalError
from cmacf_viz.labels.lint import lint_grasps
from cmacf_viz.labels.overlay import LabeledDataset
from cmacf_viz.labels.store import LabelStore, StoreLocked

# One job a module: keys (edit_keys), handles and drawing (edit_handles), edits (edit_ops), the
# triage folder (edit_triage); the names other code imports from here stay importable.
__all__ = ["HANDLE_RADIUS", "HOTKEYS", "LINT_ALL_MAX", "Editor", "LabelEditing", "make_editor_factory"]

LINT_ALL_MAX = 500  # samples: up to this, the triage lints every label file (see labels_info)


class LabelEditing:
    """Server-wide editing state: the store, the history; the per-tab factory (``__call__``)."""

    def __init__(self, dataset: Dataset, *, write_labels: str = "overlay", recorder: Any = None,
                 overlay: Path | None = None, eval_dirs: list[Path] | None = None,
                 views_path: Path | None = None, announce: bool = True,
                 eval_cache: Path | None = None) -> None:
        mode = "in-place" if write_labels == "in-place" else "overlay"
        self.store = LabelStore(dataset, overlay, mode=mode)
        self.history = History(self.store)
        self.recorder = recorder
        self.eval_dirs = list(eval_dirs or [])
        self.views = triage.SavedViews(views_path or self.store.state_dir / "views.json")
        self.eval_root = Path(eval_cache) if eval_cache is not None else self.store.state_dir
        self.evaluation: DatasetEvaluation | None = None
        self._eval_requester: Editor | None = None
        self.editors: list[Editor] = []
        self.edited_at: dict[str, float] = {}  # sample id -> time of its last edit in this server
        self._wrap_lock = threading.Lock()
        if announce:
            rec = self.store.recovery
            where = self.store.root if mode == "in-place" else self.store.overlay
            print(f"labels: edits go to {where} ({mode}); journal {self.store.journal_path}: "
                  f"{rec.records} records replayed, {len(rec.rewritten)} label files repaired", flush=True)

    def __call__(self, session: Any) -> Editor:
        self.install(session.app)
        ed = Editor(self, session)
        self.editors.append(ed)
        return ed

    def install(self, app: Any) -> None:
        """Make the viewer's sample cache read GT through the store (also after ``--watch``
        swapped the dataset), dropping samples it cached from the raw files."""
        with self._wrap_lock:
            ds = app.store.dataset
            if isinstance(ds, LabeledDataset) and ds.store is self.store:
                return
            app.store.replace_dataset(LabeledDataset(ds, self.store))
            if getattr(app, "tables", None) is not None:
                app.tables.labels_info = self.labels_info
            for sid in app.store.cached_ids():  # only what is in memory: O(cache), not O(dataset)
                if self.store.has_labels(sid):
                    app.store.invalidate_id(sid)

    def labels_info(self) -> tuple[dict[str, list[dict[str, str]]], list[str]]:
        """Lint findings and review flags for the triage table. Every label file is linted on a
        dataset of up to ``LINT_ALL_MAX`` samples; beyond, only the edited ones (reading 55,000
        files would stall the table for minutes)."""
        ids = list(self.store.touched())
        if len(self.store.dataset) <= LINT_ALL_MAX:
            ids = [s for s in self.store.dataset.ids if self.store.has_labels(s)]
        lint: dict[str, list[dict[str, str]]] = {}
        flagged: list[str] = []
        for sid in ids:
            try:
                snap = self.store.snapshot(sid)
            except Exception:  # an unreadable label file is the viewer's error to show, not ours
                continue
            if snap.state.flagged:
                flagged.append(sid)
            probs = lint_grasps(snap.state.grasps())
            if probs:
                lint[sid] = [{"kind": p.kind} for p in probs]
        return lint, flagged

    def evaluate_dataset(self, app: Any, requester: Editor | None = None) -> bool:
        """Start (or reuse the cache of) the whole-dataset evaluation of ``app``'s models in the
        background; every tab shows the progress, ``requester``'s queue is built at the end."""
        with self._wrap_lock:
            if self.evaluation is None:
                store = self.store
                self.evaluation = DatasetEvaluation(
                    lambda: app.store.dataset, app.models, self.eval_root, self._eval_progress,
                    gt_of=lambda sid: store.grasps(sid) if store.has_labels(sid) else None)
            self._eval_requester = requester
            return self.evaluation.start()

    def _eval_progress(self, progress: Progress) -> None:
        text = progress.text()
        for ed in list(self.editors):
            ed.eval_md.content = text
        req = self._eval_requester
        if not progress.running and not progress.error and req is not None and req in self.editors:
            req.build_queue(source="evaluation")

    def close(self) -> None:
        if self.evaluation is not None:
            self.evaluation.wait(30.0)
        self.store.close()


def make_editor_factory(dataset: Dataset, write_labels: str = "overlay", recorder: Any = None,
                        overlay: Path | None = None, **kw: Any) -> LabelEditing | None:
    """The hook ``cmacf-viz serve`` passes to ``ViewerApp(editor_factory=...)``.

    None (the viewer runs without editing, and says why on stderr) when the labels cannot be
    edited safely: another process holds the journal, or the journal is damaged mid-file (it is
    left as it is, for inspection)."""
    try:
        return LabelEditing(dataset, write_labels=write_labels, recorder=recorder, overlay=overlay, **kw)
    except (StoreLocked, JournalError) as exc:
        print(f"labels: editing is off: {exc}", file=sys.stderr, flush=True)
        return None


class Editor(EditOpsMixin, HandleMixin, HotkeyMixin, TriageMixin):
    """One tab's editor (``session`` is the viewer's ClientSession)."""

    def __init__(self, editing: LabelEditing, session: Any) -> None:
        self.editing = editing
        self.store = editing.store
        self.history = editing.history
        self.session = session
        self.client_name = f"tab-{session.client.client_id}"
        self.scene = session.scene
        self.gui = session.gui
        self.index: int | None = None
        self.sample: Sample | None = None
        self.plane: layout.ImagePlane | None = None
        self.version = 0
        self.selected: int | None = None
        self.adding: list[np.ndarray] | None = None
        self.show_target = False
        self.last_saved: str = ""
        self._drag: dict[str, Any] | None = None
        self._syncing = False
        self.one_jaw = False  # False: a jaw group (same grasp, several jaw sizes) is edited as one
        self._groups: tuple[bytes, JawGroups] | None = None
        self._handles = None
        self.handle_scale = 1.0  # of HANDLE_RADIUS: set from the zoom by set_world_per_pixel
        self._lint_key: tuple | None = None
        self._lock = threading.RLock()
        self.queue: list[str] = []
        self._build_gui()
        self._build_commands()
        if self.session.app.tables.has_results:  # serve --results: the triage is there at once
            self.triage_table.refresh()

    # -- GUI ------------------------------------------------------------------------------
    def _build_gui(self) -> None:
        gui = self.gui
        with gui.add_folder("Edit GT"):
            self.saved_md = gui.add_markdown("_no edits yet_")
            self.sel_md = gui.add_markdown("_click a GT rectangle to edit it_")
            self.bad_lines = BadLinePanel(self)  # label lines that do not parse, and their fix
            self.cb_one_jaw = gui.add_checkbox("one jaw at a time (X, or Alt+click)", False)
            self.f_x = gui.add_number("centre x", 0.0, step=0.1)
            self.f_y = gui.add_number("centre y", 0.0, step=0.1)
            self.f_angle = gui.add_number("angle (deg)", 0.0, min=-90.0, max=90.0, step=0.1)
            self.f_open = gui.add_number("opening", 1.0, min=0.1, step=0.1)
            self.f_jaw = gui.add_number("jaw size", 1.0, min=0.1, step=0.1)
            self.b_add = gui.add_button("add (click both jaw ends)")
            self.b_dup = gui.add_button("duplicate")
            self.b_del = gui.add_button("delete", color="red")
            self.b_pred = gui.add_button("accept selected prediction as GT")
            self.b_undo = gui.add_button("undo")
            self.b_redo = gui.add_button("redo")
            self.cb_reviewed = gui.add_checkbox("reviewed", False)
            self.cb_flagged = gui.add_checkbox("flagged", False)
            self.t_comment = gui.add_text("comment", "")
            self.b_note = gui.add_button("save note")
            self.cb_target = gui.add_checkbox("show training target (middle third)", False)
            self.lint_md = gui.add_markdown("")
            gui.add_markdown(cheat_sheet())
        self._build_triage_gui()

        for f in (self.f_x, self.f_y, self.f_angle, self.f_open, self.f_jaw):
            f.on_update(lambda _e: self._from_fields())
        self.b_add.on_click(lambda _e: self.start_add())
        self.b_dup.on_click(lambda _e: self.duplicate())
        self.b_del.on_click(lambda _e: self.delete())
        self.b_pred.on_click(lambda _e: self.accept_prediction())
        self.b_undo.on_click(lambda _e: self.undo())
        self.b_redo.on_click(lambda _e: self.redo())
        self.cb_reviewed.on_update(lambda _e: self._review_fields())
        self.cb_flagged.on_update(lambda _e: self._review_fields())
        self.b_note.on_click(lambda _e: self._review_fields())
        self.cb_target.on_update(lambda _e: self.set_target(self.cb_target.value))
        self.cb_one_jaw.on_update(lambda _e: self.set_one_jaw(self.cb_one_jaw.value))

    # -- viewer hooks ---------------------------------------------------------------------
    def show(self, index: int, sample: Sample, plane: layout.ImagePlane) -> None:
        """The viewer drew ``sample`` on the GT panel: sync fields, handles, overlays."""
        self.editing.install(self.session.app)  # again after a --watch re-read
        with self._lock:
            changed = self.sample is None or self.sample.id != sample.id
            self.index, self.sample, self.plane = index, sample, plane
            if changed:
                self.selected, self.adding = None, None
                self.triage_table.show_row_of(sample.id)  # the open sample's row is marked ▶
            self.bad_lines.refresh()
            if not self.store.has_labels(sample.id):
                self.version = 0
                self.sel_md.content = "_this sample has no label file: editing is off_"
                self._draw()
                return
            if self._drag is None:
                self.version = self.store.snapshot(sample.id).version
            if self.selected is not None and self.selected >= len(sample.grasps):
                self.selected = None
            self._sync_fields()
            self._draw()

    def on_click(self, uv: np.ndarray, event: Any = None) -> None:
        """A click on the GT image (``uv`` in pixels): the add gesture, else select."""
        with self._lock:
            if self.sample is None:
                return
            if self.adding is not None:
                self.adding.append(np.asarray(uv, dtype=np.float64))
                if len(self.adding) < 2:
                    self.sel_md.content = "_now click the other jaw end_"
                    self._draw()
                    return
                p0, p1 = self.adding
                self.adding = None
                try:
                    g = hg.from_two_points(p0, p1)
                except ValueError as exc:
                    self._notify("Cannot add", str(exc), "red")
                    self._draw()
                    return
                n = len(self.sample.grasps)
                if self.commit({"kind": "add", "grasp": g.tolist()}, push_async=True):
                    self.selected = n
                return
            if getattr(event, "modifier", None) == "alt" and not self.one_jaw:
                self.cb_one_jaw.value = True  # Alt+click: this one jaw, not its group
            self.select(layout.nearest_rect(self.sample.grasps, uv))

    def close(self) -> None:
        if self in self.editing.editors:
            self.editing.editors.remove(self)

    # -- selection ------------------------------------------------------------------------
    def grasps(self) -> np.ndarray:
        return np.zeros((0, 5)) if self.sample is None else np.asarray(self.sample.grasps)

    # -- jaw groups: one grasp written once per jaw size (core/jawgroups.py) ----------------
    def groups(self) -> JawGroups:
        g = self.grasps()
        key = g.tobytes()
        if self._groups is None or self._groups[0] != key:
            self._groups = (key, jaw_groups(g))
        return self._groups[1]

    def group_rows(self) -> np.ndarray | None:
        """The rows an edit of the selection changes together: the selected row's jaw group
        (None: the selection is one row, because it has no siblings or one-jaw mode is on)."""
        g = self.grasps()
        if self.selected is None or self.one_jaw or self.selected >= len(g) or not np.isfinite(g[self.selected]).all():
            return None
        rows = self.groups().of(self.selected)
        return rows if len(rows) > 1 else None

    def selection_grasp(self) -> np.ndarray:
        """What the handles and fields show: a group's outline (shared centre, angle and
        opening with its smallest jaw, as the GT panel draws it), else the selected row."""
        g = self.grasps()
        rows = self.group_rows()
        if rows is None:
            return g[self.selected].copy()
        return g[rows[int(np.argmin(g[rows, 4]))]].copy()

    def set_one_jaw(self, on: bool) -> None:
        with self._lock:
            self.one_jaw = bool(on)
            self._sync_fields()
            self._draw()

    def select(self, i: int | None) -> None:
        with self._lock:
            self.selected = i
            self.session.view.selected = None if i is None else ("gt", i)
            self._sync_fields()
            self._draw()

    def select_step(self, delta: int) -> None:
        g = self.grasps()
        valid = [k for k in range(len(g)) if np.isfinite(g[k]).all()]
        if not self.one_jaw:  # one stop per jaw group
            ok = set(valid)
            valid = [k for k in self.groups().first_rows().tolist() if k in ok]
            if self.selected is not None and self.selected < len(g) and self.selected not in valid:
                first = int(self.groups().of(self.selected)[0])  # a group's stop is its first row
                if first in valid:
                    self.selected = first
        if not valid:
            return
        if self.selected not in valid:
            self.select(valid[0] if delta > 0 else valid[-1])
            return
        pos = valid.index(self.selected)
        self.select(valid[(pos + delta) % len(valid)])

    def set_target(self, on: bool) -> None:
        with self._lock:
            self.show_target = bool(on)
            self._draw()

    # -- fields and lint ------------------------------------------------------------------
    def _sync_fields(self) -> None:
        g = self.grasps()
        st = self.store.snapshot(self.sample.id).state if self.sample is not None and self.store.has_labels(
            self.sample.id) else None
        self._syncing = True
        try:
            if st is not None:
                self.cb_reviewed.value = st.reviewed
                self.cb_flagged.value = st.flagged
                self.t_comment.value = st.comment
            if self.selected is not None and self.selected < len(g):
                x, y, a, o, j = (float(v) for v in self.selection_grasp())
                ok = all(math.isfinite(v) for v in (x, y, a, o, j))
                if ok:
                    self.f_x.value, self.f_y.value = round(x, 3), round(y, 3)
                    self.f_angle.value = round(math.degrees(a), 3)
                    self.f_open.value, self.f_jaw.value = round(o, 3), round(j, 3)
                rows = self.group_rows()
                if rows is not None:  # rows shown 1-based, as the file's lines are numbered
                    jaws = ", ".join(f"{v:.1f}" for v in np.sort(g[rows, 4]))
                    self.sel_md.content = (f"grasp **{int(self.groups().group_of[self.selected]) + 1}** of "
                                           f"{len(self.groups())} · **{len(rows)} jaws** ({jaws} px), rectangles "
                                           f"{rows[0]}–{rows[-1]} · v{self.version} · X: one jaw")
                else:
                    n_jaws = len(self.groups().of(self.selected)) if ok else 1
                    self.sel_md.content = (f"rectangle **{self.selected}** of {len(g)} · v{self.version}"
                                           + (f" · one jaw of {n_jaws}" if n_jaws > 1 else "")
                                           + ("" if ok else " · invalid (NaN): type all five values to fix it"))
            elif self.adding is None:
                self.sel_md.content = f"_click a GT rectangle to edit it_ · {len(g)} rectangles · v{self.version}"
        finally:
            self._syncing = False
        shape = self.sample.shape if self.sample is not None else None
        key = (shape, g.tobytes())
        if key != self._lint_key:  # ~10 ms for a 200-rectangle scene: only when the labels changed
            probs = lint_grasps(g, shape)
            self._lint_key = key
            self.lint_md.content = ("**lint:** " + "; ".join(f"#{p.index} {p.kind}" for p in probs[:8])) if probs else ""
