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
import time
import traceback
from pathlib import Path
from typing import Any

import numpy as np

from cmacf_viz.app import layout, render
from cmacf_viz.app.badlines import BadLinePanel
from cmacf_viz.app.table_gui import TablePanel
from cmacf_viz.app.triage_eval import DatasetEvaluation, Progress
from cmacf_viz.app.triage_table import columns_from_rows
from cmacf_viz.core.jawgroups import JawGroups, jaw_groups
from cmacf_viz.data.sample import DataError, Dataset, Sample
from cmacf_viz.labels import handles as hg
from cmacf_viz.labels import triage
from cmacf_viz.labels.diff import describe_record
from cmacf_viz.labels.history import History, NothingToUndo, UndoConflict
from cmacf_viz.labels.journal import JournalError
from cmacf_viz.labels.lint import lint_grasps
from cmacf_viz.labels.overlay import LabeledDataset, target_preview, with_store_labels
from cmacf_viz.labels.state import EditRejected
from cmacf_viz.labels.store import Ack, LabelStore, StaleEdit, StoreLocked

HANDLE_COLORS = np.array([(255, 255, 255), (255, 140, 0), (255, 140, 0), (0, 200, 255), (230, 60, 230)],
                         dtype=np.uint8)
LINT_ALL_MAX = 500  # samples: up to this, the triage lints every label file (see labels_info)
HANDLE_RADIUS = 0.012  # world units (panels are 1 unit wide)
SELECTED_COLOR = (255, 230, 0)
Z_EDIT = -0.004
Z_TARGET = -0.0015

HOTKEYS: tuple[tuple[str, str, str | None, str], ...] = (
    # (action, key, modifier, description) -- W/A/S/D/Q/E and the arrows move viser's camera.
    ("select_next", "space", None, "select the next GT rectangle"),
    ("select_prev", "space", "shift", "select the previous GT rectangle"),
    ("left", "J", None, "nudge left 1 px"),
    ("right", "L", None, "nudge right 1 px"),
    ("up", "I", None, "nudge up 1 px"),
    ("down", "K", None, "nudge down 1 px"),
    ("left10", "J", "shift", "nudge left 10 px"),
    ("right10", "L", "shift", "nudge right 10 px"),
    ("up10", "I", "shift", "nudge up 10 px"),
    ("down10", "K", "shift", "nudge down 10 px"),
    ("ccw", "U", None, "rotate 1° counter-clockwise"),
    ("cw", "O", None, "rotate 1° clockwise"),
    ("ccw15", "U", "shift", "rotate 15° counter-clockwise"),
    ("cw15", "O", "shift", "rotate 15° clockwise"),
    ("accept", "enter", None, "mark sample reviewed and go to the next"),
    ("delete", "delete", None, "delete the selected rectangle"),
    ("delete", "backspace", None, "delete the selected rectangle"),
    ("flag", "F", None, "flag / unflag the sample"),
    ("duplicate", "C", None, "duplicate the selected rectangle"),
    ("add", "G", None, "add a rectangle: click both jaw ends"),
    ("accept_pred", "Y", None, "accept the selected prediction as GT"),
    ("undo", "Z", "cmd/ctrl", "undo"),
    ("redo", "Z", "cmd/ctrl+shift", "redo"),
    ("target", "T", None, "toggle the training-target preview"),
    ("one_jaw", "X", None, "edit one jaw of a jaw group / the whole group"),
)
NUDGE = {"left": (-1, 0), "right": (1, 0), "up": (0, -1), "down": (0, 1),
         "left10": (-10, 0), "right10": (10, 0), "up10": (0, -10), "down10": (0, 10)}
ROTATE = {"ccw": 1.0, "cw": -1.0, "ccw15": 15.0, "cw15": -15.0}


def cheat_sheet() -> str:
    seen: set[str] = set()
    rows = []
    for action, key, mod, desc in HOTKEYS:
        if action in seen and action == "delete":
            continue
        seen.add(action)
        combo = (mod.replace("cmd/ctrl", "Ctrl") + "+" if mod else "") + key.capitalize()
        rows.append(f"`{combo}` {desc}")
    return "**Keys** (N / P: next / previous sample)  \n" + "  \n".join(rows)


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


class Editor:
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
        with gui.add_folder("Triage", expand_by_default=False):
            self.b_evaluate = gui.add_button("evaluate dataset (all models)")
            self.eval_md = gui.add_markdown("_evaluate the whole dataset per model (cached per checkpoint), "
                                            "or give per_sample.csv files below_")
            self.t_eval = gui.add_text("per_sample.csv (comma-separated)",
                                       ",".join(str(p) for p in self.editing.eval_dirs))
            self.b_queue = gui.add_button("build queue")
            self.b_qnext = gui.add_button("next in queue ▶")
            # The queue as a clickable table (view, filters, sort, save view): app/table_gui.py.
            self.triage_table = TablePanel(gui, self.session.app.tables, lambda row, sid: self.session.show(row),
                                           results_only=True, saved=self.editing.views, title="samples in triage",
                                           on_order=self._set_queue)
            self.dd_view, self.t_view_name = self.triage_table.w_view, self.triage_table.w_name
            self.queue_md = self.triage_table.w_head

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
        self.b_evaluate.on_click(lambda _e: self.evaluate_dataset())
        self.b_queue.on_click(lambda _e: self.build_queue())
        self.b_qnext.on_click(lambda _e: self.queue_next())

    def _build_commands(self) -> None:
        self.commands = []
        for action, key, mod, desc in HOTKEYS:
            cmd = self.gui.add_command(f"GT: {desc}", hotkey=key, modifier=mod, description=desc)
            cmd.on_trigger(lambda _e, a=action: self.hotkey(a))
            self.commands.append(cmd)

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

    # -- edits ----------------------------------------------------------------------------
    def commit(self, op: dict[str, Any], base_version: int | None = None, *,
               push_async: bool = False) -> Ack | None:
        """Apply one op for this tab; tells the user about conflicts and rejections.

        ``push_async``: redraw the other tabs from a helper thread. Used from click callbacks,
        which the viewer runs holding this tab's lock: taking other tabs' locks from there
        could deadlock with a tab doing the same towards this one."""
        if self.sample is None or self.index is None:
            return None
        sid, index = self.sample.id, self.index
        stale: StaleEdit | None = None
        with self._lock:
            try:
                ack = self.store.edit(sid, op, self.version if base_version is None else base_version,
                                      self.client_name)
            except StaleEdit as exc:
                stale = exc
            except (EditRejected, DataError) as exc:
                self._notify("Edit rejected", str(exc), "red")
                self._draw()
                return None
            else:
                self._acked(ack)
        if stale is not None:  # told, and redrawn with the current state (outside our lock)
            self._conflict(stale.current.version, stale.current.last_client)
            return None
        if push_async:
            threading.Thread(target=self._push, args=(index, sid), daemon=True).start()
        else:
            self._push(index, sid)
        return ack

    def _acked(self, ack: Ack) -> None:
        # Reached only after the journal fsync returned: now it may say "saved".
        self.version = ack.snapshot.version
        self.last_saved = time.strftime("%H:%M:%S")
        kind = ack.record.op.get("kind", "edit")
        self.saved_md.content = (f"**saved ✓** v{ack.snapshot.version} · {kind} · {self.last_saved}"
                                 + ("" if ack.file_written else " (label file pending)"))
        self.editing.edited_at[ack.record.sample] = time.time()
        tables = getattr(self.session.app, "tables", None)
        if tables is not None:  # the triage's suspects, flags and stale marks follow the edit
            tables.labels_changed(ack.record.sample)
        recorder = self.editing.recorder
        if recorder is not None:
            sid = ack.record.sample
            try:
                recorder.log_edit(describe_record(ack.record), sample_index=self.session.app.store.index_of(sid))
            except Exception:  # the recording is a log: it must never undo an acknowledged edit
                traceback.print_exc()

    def _push(self, index: int, sid: str) -> None:
        """Redraw every tab on this sample with the new labels (outside this tab's lock)."""
        app = self.session.app
        sample = self.sample
        if sample is not None and sample.id == sid:
            app.labels_changed(index, with_store_labels(sample, self.store))
        else:
            app.labels_changed(index)

    def _conflict(self, version: int, who: str) -> None:
        self._notify("Sample changed in another tab",
                     f"{who or 'another client'} saved version {version} first; you now see the current "
                     "labels. Repeat your change if it is still needed.", "yellow")
        self.saved_md.content = f"⚠ not saved: conflict with {who or 'another client'} (v{version})"
        if self.index is not None:
            self._push(self.index, self.sample.id if self.sample else "")

    def _notify(self, title: str, body: str, color: str) -> None:
        try:
            self.session.client.add_notification(title, body[:400], color=color, auto_close_seconds=6.0)
        except Exception:
            traceback.print_exc()

    def edit_selected(self, new: np.ndarray, base_version: int | None = None,
                      before: np.ndarray | None = None) -> Ack | None:
        """Commit ``new`` for the selection: the whole jaw group (``set_group``: one journal
        record, one undo step) unless one-jaw mode is on; ``before``: the grasp the edit
        started from (a drag's start), else the current selection."""
        if self.selected is None:
            return None
        rows = self.group_rows()
        if rows is not None:
            op = hg.group_op(rows, self.selection_grasp() if before is None else before, new)
            return None if op is None else self.commit(op, base_version)
        old = self.grasps()[self.selected]
        fields = hg.fields_changed(old, new)
        if not fields and np.isfinite(old).all():
            return None
        if not np.isfinite(old).all():
            fields = dict(zip(("x", "y", "angle", "opening", "jaw"), map(float, new), strict=True))
        return self.commit({"kind": "set", "index": self.selected, "fields": fields}, base_version)

    def _from_fields(self) -> None:
        if self._syncing or self.selected is None:
            return
        new = np.array([self.f_x.value, self.f_y.value, math.radians(self.f_angle.value),
                        self.f_open.value, self.f_jaw.value], dtype=np.float64)
        self.edit_selected(new)

    def _review_fields(self) -> None:
        if self._syncing:
            return
        self.commit({"kind": "review", "reviewed": bool(self.cb_reviewed.value),
                     "flagged": bool(self.cb_flagged.value), "comment": str(self.t_comment.value)})

    def start_add(self) -> None:
        with self._lock:
            self.adding = []
            self.sel_md.content = "_click one jaw end of the new rectangle on the GT image_"

    def delete(self) -> None:
        rows = self.group_rows()
        op = ({"kind": "delete", "index": self.selected} if rows is None
              else {"kind": "delete_group", "indices": rows.tolist()})
        if self.selected is not None and self.commit(op):
            self.selected = None
            self._draw()

    def duplicate(self) -> None:
        if self.selected is None:
            return
        n = len(self.grasps())
        if self.commit({"kind": "duplicate", "index": self.selected, "offset": [6.0, 6.0]}):
            self.select(n)

    def accept_prediction(self) -> None:
        sel = self.session.view.selected
        if self.sample is None or sel is None or sel[0] == "gt":
            self._notify("No prediction selected", "click a predicted rectangle in a model panel first", "yellow")
            return
        model, i = sel
        pred = self.session.app.prediction(self.sample.id, model)
        if pred is None or i >= len(pred.grasps):
            return
        n = len(self.grasps())
        if self.commit({"kind": "accept", "grasp": pred.grasps[i].tolist(), "model": model,
                        "score": float(pred.scores[i])}):
            self.select(n)

    def undo(self) -> None:
        self._history("undo")

    def redo(self) -> None:
        self._history("redo")

    def _history(self, kind: str) -> None:
        try:
            ack = getattr(self.history, kind)(self.client_name)
        except NothingToUndo as exc:
            self._notify(f"Nothing to {kind}", str(exc), "gray")
            return
        except (UndoConflict, StaleEdit) as exc:
            self._notify(f"Cannot {kind}", str(exc), "yellow")
            return
        self._acked(ack)
        sid = ack.record.sample
        index = self.session.app.store.index_of(sid)
        if index is None:
            return
        if self.sample is not None and self.sample.id == sid:
            self._push(index, sid)
        else:
            self.session.app.labels_changed(index)
            self.session.show(index)  # jump to the sample the undo changed, so the user sees it

    def hotkey(self, action: str) -> None:
        """The keyboard review loop."""
        try:
            if action == "select_next":
                self.select_step(+1)
            elif action == "select_prev":
                self.select_step(-1)
            elif action in NUDGE and self.selected is not None:
                self.edit_selected(hg.nudge(self.selection_grasp(), *NUDGE[action]))
            elif action in ROTATE and self.selected is not None:
                self.edit_selected(hg.rotate_by(self.selection_grasp(), ROTATE[action]))
            elif action == "accept":
                if self.commit({"kind": "review", "reviewed": True}) is not None:
                    self.session.go(+1)
            elif action == "delete":
                self.delete()
            elif action == "flag" and self.sample is not None and self.store.has_labels(self.sample.id):
                flagged = self.store.snapshot(self.sample.id).state.flagged
                self.commit({"kind": "review", "flagged": not flagged})
            elif action == "duplicate":
                self.duplicate()
            elif action == "add":
                self.start_add()
            elif action == "accept_pred":
                self.accept_prediction()
            elif action == "undo":
                self.undo()
            elif action == "redo":
                self.redo()
            elif action == "target":
                self.cb_target.value = not self.cb_target.value
            elif action == "one_jaw":
                self.cb_one_jaw.value = not self.cb_one_jaw.value
        except Exception:
            traceback.print_exc()

    def set_target(self, on: bool) -> None:
        with self._lock:
            self.show_target = bool(on)
            self._draw()

    # -- drags ----------------------------------------------------------------------------
    def on_drag(self, event: Any) -> None:
        """Handle drags (``instance_index`` picks the handle; Shift snaps the angle)."""
        with self._lock:
            if self.plane is None or self.selected is None or self.sample is None:
                return
            uv = self.plane.world_to_pixel(np.asarray(event.end_position))
            if event.phase == "start":
                k = event.instance_index if event.instance_index is not None else 0
                self._drag = {"handle": hg.HANDLES[int(k)], "grasp": self.selection_grasp(),
                              "uv": uv, "version": self.version, "index": self.selected, "sample": self.sample.id}
                return
            d = self._drag
            if d is None or d["sample"] != self.sample.id:
                return
            new = hg.drag(d["grasp"], d["handle"], d["uv"], uv, snap=event.modifier == "shift")
            if event.phase == "update":
                self.saved_md.content = "_editing… (not saved yet)_"
                self._draw(preview=new)
                return
            self._drag = None  # "end" (also fires on cancel/disconnect): commit what was shown
            if d["index"] != self.selected:
                return
        self.edit_selected(new, base_version=d["version"], before=d["grasp"])

    # -- drawing --------------------------------------------------------------------------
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

    def _draw(self, preview: np.ndarray | None = None) -> None:
        plane = self.plane
        scene = self.scene
        prefix = "/panels/gt/edit"
        if plane is None or self.sample is None:
            return
        g = self.grasps()
        sel = None
        rows = self.group_rows()
        members = None
        if self.selected is not None and self.selected < len(g) and np.isfinite(g[self.selected]).all():
            sel = self.selection_grasp() if preview is None else preview
            if rows is not None:  # every jaw of the group, thin, around the thick outline
                members = g[rows] if preview is None else hg.group_preview(g[rows], self.selection_grasp(), preview)
        if members is not None:
            render.draw_rects(scene, f"{prefix}/jaws", members, plane, SELECTED_COLOR, thickness=1.0, z=Z_EDIT)
        else:
            scene.remove_by_name(f"{prefix}/jaws")
        if sel is not None:
            render.draw_rects(scene, f"{prefix}/selected", sel[None], plane, SELECTED_COLOR, thickness=3.0,
                              z=Z_EDIT)
            pts = plane.pixel_to_world(hg.handle_points(sel), plane.centre[2] + Z_EDIT - 0.001)
            self._ensure_handles(pts.astype(np.float32))
        else:
            scene.remove_by_name(f"{prefix}/selected")
            if self._handles is not None:
                self._handles.visible = False
        if self.adding:
            p = plane.pixel_to_world(self.adding[0], plane.centre[2] + Z_EDIT)
            scene.add_icosphere(f"{prefix}/first_click", radius=HANDLE_RADIUS * self.handle_scale, color=(255, 140, 0),
                                position=p)
        else:
            scene.remove_by_name(f"{prefix}/first_click")
        if self.show_target:
            shown = g.copy()
            if preview is not None and self.selected is not None:
                if members is not None and rows is not None:
                    shown[rows] = members
                else:
                    shown[self.selected] = preview
            rgba = target_preview(shown, self.sample.shape)
            scene.add_image(f"{prefix}/target", rgba, plane.width, plane.height, format="png",
                            position=(plane.centre[0], plane.centre[1], plane.centre[2] + Z_TARGET),
                            cast_shadow=False, receive_shadow=False)
        else:
            scene.remove_by_name(f"{prefix}/target")
        try:
            self.session.client.flush()
        except Exception:
            traceback.print_exc()

    def _ensure_handles(self, positions: np.ndarray) -> None:
        """One batched icosphere node for the five handles; moved by updating its positions
        (re-adding it mid-drag would end the drag)."""
        if self._handles is None:
            import trimesh

            sphere = trimesh.creation.icosphere(subdivisions=2, radius=HANDLE_RADIUS)
            n = len(positions)
            h = self.scene.add_batched_meshes_simple(
                "/panels/gt/edit/handles", np.asarray(sphere.vertices, dtype=np.float32),
                np.asarray(sphere.faces, dtype=np.uint32),
                batched_wxyzs=np.tile(np.array([1.0, 0.0, 0.0, 0.0], dtype=np.float32), (n, 1)),
                batched_positions=positions, batched_colors=HANDLE_COLORS, cast_shadow=False,
                receive_shadow=False, batched_scales=np.full(n, self.handle_scale, np.float32))
            h.on_drag("left")(self.on_drag)
            h.on_drag("left", modifier="shift")(self.on_drag)
            self._handles = h
        else:
            self._handles.batched_positions = positions
            scales = self._handles.batched_scales
            if scales is None or len(scales) != len(positions):
                self._handles.batched_scales = np.full(len(positions), self.handle_scale, np.float32)
            self._handles.visible = True

    def set_world_per_pixel(self, world_per_px: float) -> None:
        """The camera zoomed (navigator.py): keep the handles navigation.HANDLE_SCREEN_PX wide."""
        from cmacf_viz.app.navigation import handle_scale

        scale = handle_scale(world_per_px, HANDLE_RADIUS)
        if abs(scale - self.handle_scale) <= 0.02 * self.handle_scale:
            return
        self.handle_scale = scale
        if self._handles is not None:
            self._handles.batched_scales = np.full(len(self._handles.batched_positions), scale, np.float32)
            self.session.client.flush()

    # -- triage ---------------------------------------------------------------------------
    def evaluate_dataset(self) -> None:
        """The *evaluate dataset* button: runs off the UI thread, see :class:`DatasetEvaluation`."""
        if not self.session.app.models:
            self._notify("No models", "start the viewer with --model to evaluate", "yellow")
            return
        if not self.editing.evaluate_dataset(self.session.app, self):
            self._notify("Evaluation running", "the dataset is being evaluated already", "gray")

    def _rows(self, source: str = "auto") -> tuple[str, list[triage.EvalRow]] | None:
        """Rows from the CSV field when it names files (``source="auto"``), else from the
        dataset evaluation; ``source="evaluation"`` forces the latter. ("", []) when neither
        is given but the table has results already (``serve --results``)."""
        paths = [Path(p.strip()) for p in str(self.t_eval.value).split(",") if p.strip()]
        ev = self.editing.evaluation
        if source == "evaluation" or (not paths and ev is not None and ev.rows):
            if ev is None or not ev.rows:
                self._notify("No evaluation", "click 'evaluate dataset' first", "yellow")
                return None
            return "evaluation", list(ev.rows)
        rows: list[triage.EvalRow] = []
        for p in paths:
            csv_path = p / "per_sample.csv" if p.is_dir() else p
            try:
                rows += triage.read_per_sample_csv(csv_path)
            except (OSError, ValueError) as exc:
                self._notify("Cannot read evaluation", f"{csv_path}: {exc}", "red")
                return None
        if not rows and self.session.app.tables.has_results:
            return "", []
        if not rows:
            self._notify("No evaluation", "click 'evaluate dataset', or give one per_sample.csv per model "
                         "(cmacf-viz eval writes them), or start with --results DIR", "yellow")
            return None
        return "csv", rows

    def build_queue(self, source: str = "auto") -> None:
        """Put the chosen rows in the app's table, apply the view, open the head of the queue."""
        got = self._rows(source)
        if got is None:
            return
        name, rows = got
        tables = self.session.app.tables
        if name:
            tables.set_source(name, columns_from_rows(rows, tables.ids(), source=name))
        self.triage_table.refresh()
        if self.queue:  # the head of a fresh queue, even when the current sample is in it
            self.session.jump(self.queue[0])

    def _set_queue(self, ids: list[str]) -> None:
        self.queue = ids

    def queue_next(self) -> None:
        if not self.queue:
            return
        cur = self.sample.id if self.sample is not None else None
        nxt = self.queue[0] if cur not in self.queue else self.queue[(self.queue.index(cur) + 1) % len(self.queue)]
        self.session.jump(nxt)

    def save_view(self) -> None:
        """Save the table's current view (filters + sort) under the typed name."""
        if self.triage_table.save_view() is None:
            self._notify("Name the view", "type a name in 'save view as'", "yellow")
