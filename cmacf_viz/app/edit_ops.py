"""The editor's edits: one op committed through the store (conflicts and rejections told to the
user, other tabs redrawn), the edit buttons, undo and redo (a mixin of
:class:`cmacf_viz.app.editing.Editor`; edit semantics in :mod:`cmacf_viz.labels.state`)."""

from __future__ import annotations

import math
import threading
import time
import traceback
from typing import TYPE_CHECKING, Any

import numpy as np

from cmacf_viz.data.sample import DataError
from cmacf_viz.labels import handles as hg
from cmacf_viz.labels.diff import describe_record
from cmacf_viz.labels.history import NothingToUndo, UndoConflict
from cmacf_viz.labels.overlay import with_store_labels
from cmacf_viz.labels.state import EditRejected
from cmacf_viz.labels.store import Ack, StaleEdit


class EditOpsMixin:
    """The edits of one tab's :class:`~cmacf_viz.app.editing.Editor`."""

    if TYPE_CHECKING:  # the rest of the editor's state and methods: app/editing.py's Editor
        selected: int | None
        adding: list[np.ndarray] | None
        def __getattr__(self, name: str) -> Any: ...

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
