"""The editor's keyboard review loop: the hotkey table (viser commands), its cheat sheet and the
dispatch of a key to an edit (a mixin of :class:`cmacf_viz.app.editing.Editor`)."""

from __future__ import annotations

import traceback
from typing import TYPE_CHECKING, Any

from cmacf_viz.labels import handles as hg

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


class HotkeyMixin:
    """The hotkeys of one tab's :class:`~cmacf_viz.app.editing.Editor`."""

    if TYPE_CHECKING:  # the rest of the editor's state and methods: app/editing.py's Editor
        def __getattr__(self, name: str) -> Any: ...

    def _build_commands(self) -> None:
        self.commands = []
        for action, key, mod, desc in HOTKEYS:
            cmd = self.gui.add_command(f"GT: {desc}", hotkey=key, modifier=mod, description=desc)
            cmd.on_trigger(lambda _e, a=action: self.hotkey(a))
            self.commands.append(cmd)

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
