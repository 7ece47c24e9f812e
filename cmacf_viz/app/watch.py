"""``serve --watch DIR``: follow a frames folder and tell the viewer when it grows or a frame
changes (:class:`WatchFollower`, one thread per app)."""

from __future__ import annotations

import os
import threading
import traceback
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

from cmacf_viz.data.base import DatasetBase

if TYPE_CHECKING:  # the app creates sessions and followers; only its type is needed here
    from cmacf_viz.app.viewer import ViewerApp


class WatchFollower(threading.Thread):
    """Polls a frames folder; when its listing changes, re-reads it and tells the app.

    A camera pipeline writes frames one after another, so every frame but the newest (in the
    folder's natural order) is complete as soon as a later one appears: those are shown at
    once, whatever the frame rate. The newest is taken once its files (names, sizes, mtimes)
    are unchanged over one polling interval, so a frame still being written (depth before RGB)
    is never read half-done."""

    def __init__(self, app: ViewerApp, folder: Path, reopen: Callable[[], DatasetBase], interval: float) -> None:
        super().__init__(name="cmacf-watch", daemon=True)
        self.app, self.folder, self.reopen, self.interval = app, folder, reopen, interval
        self._stop_event = threading.Event()
        self._signature: tuple[int, int] | None = None
        self._newest_state: tuple | None = None
        self._waiting_on_newest = False
        self.last_error: str | None = None

    def signature(self) -> tuple[int, int]:
        """(entries, newest mtime in ns) over the folder: a cheap "anything changed?" check."""
        n, newest = 0, 0
        try:
            with os.scandir(self.folder) as it:
                for e in it:
                    n += 1
                    st = e.stat(follow_symlinks=False)
                    newest = max(newest, st.st_mtime_ns)
        except FileNotFoundError:
            return (0, 0)
        return (n, newest)

    @staticmethod
    def files_state(dataset: DatasetBase, index: int) -> tuple:
        """What changes while a frame is being written: its files' names, sizes and mtimes."""
        state = []
        for role, path in sorted(dataset.files(index).items()):
            try:
                st = path.stat()
            except OSError:
                return ("vanished", role)
            state.append((role, path.name, st.st_size, st.st_mtime_ns))
        return tuple(state)

    def poll(self) -> bool:
        """One check; returns True when the app was given more frames."""
        sig = self.signature()
        if sig == self._signature and not self._waiting_on_newest:
            return False
        try:
            ds = self.reopen()
        except Exception as exc:  # a broken frame file: retry on the next change
            self.last_error = str(exc)
            return False
        self._signature = sig
        complete = len(ds)
        if complete:
            state = self.files_state(ds, complete - 1)
            if state != self._newest_state:  # changed since the last look: may be mid-write
                self._newest_state = state
                complete -= 1
        self._waiting_on_newest = complete < len(ds)
        ds = ds.head(complete)
        if complete <= len(self.app.store) and list(ds.ids) == self.app.store.ids[:complete]:
            return False
        self.app.dataset_grew(ds)
        return True

    def run(self) -> None:
        while not self._stop_event.wait(self.interval):
            try:
                self.poll()
            except Exception:
                traceback.print_exc()

    def stop(self) -> None:
        self._stop_event.set()
        self.join(timeout=5)


