"""The editor's list of label lines that do not parse, and their fix in the browser.

A malformed line of a label file is kept verbatim in the file (see
:mod:`cmacf_viz.data.labelfile`) and listed here as ``file:line: what is wrong``. Picking one
puts its raw text in a text box; *replace line* turns the typed text into an edit through the
editor's normal commit, i.e. the store's journaled write: "saved ✓" appears only after the
journal record was fsync'd. Thin callbacks: the parsing is
:func:`~cmacf_viz.data.labelfile.parse_entry_text`, the op :meth:`LabelStore.fix_op`.
"""

from __future__ import annotations

from typing import Any

from cmacf_viz.labels.state import EditRejected

MAX_LISTED = 12


def findings_markdown(findings: list[tuple[int, Any]]) -> str:
    """The list the panel shows (pure text, tested without a browser)."""
    if not findings:
        return ""
    rows = [f"- `{f.path.name}:{f.line}` {f.message} (row {row})" for row, f in findings[:MAX_LISTED]]
    more = f"\n\n… and {len(findings) - MAX_LISTED} more" if len(findings) > MAX_LISTED else ""
    n = len(findings)
    return (f"**⚠ {n} label line{'s that do' if n != 1 else ' that does'} not parse** "
            "(kept as they are; pick one, correct it, *replace line*):\n" + "\n".join(rows) + more)


def choice_label(row: int, finding: Any) -> str:
    return f"line {finding.line} (row {row})"


class BadLinePanel:
    """Widgets in the editor's folder; :meth:`refresh` after every sample change or edit."""

    def __init__(self, editor: Any) -> None:
        self.editor = editor
        gui = editor.gui
        self.md = gui.add_markdown("")
        self.dd = gui.add_dropdown("bad line", options=("-",), visible=False)
        self.text = gui.add_text("raw line", "", multiline=True, visible=False,
                                 hint="the line as it is in the file: correct it, then 'replace line'")
        self.button = gui.add_button("replace line", visible=False, color="orange")
        self.findings: list[tuple[int, Any]] = []
        self._key: tuple | None = None
        self.dd.on_update(lambda _e: self._pick())
        self.button.on_click(lambda _e: self.fix())

    def refresh(self) -> None:
        ed = self.editor
        sample = ed.sample
        found = []
        if sample is not None and ed.store.has_labels(sample.id):
            found = ed.store.findings(sample.id)
        key = (sample.id if sample is not None else None, tuple((k, f.line) for k, f in found))
        if key == self._key:
            return
        self._key, self.findings = key, found
        self.md.content = findings_markdown(found)
        for w in (self.dd, self.text, self.button):
            w.visible = bool(found)
        if found:
            labels = tuple(choice_label(k, f) for k, f in found)
            self.dd.options = labels
            self.dd.value = labels[0]
            self._pick()

    def _selected(self) -> tuple[int, Any] | None:
        for k, f in self.findings:
            if choice_label(k, f) == self.dd.value:
                return k, f
        return None

    def _pick(self) -> None:
        sel = self._selected()
        if sel is not None:
            self.text.value = sel[1].text

    def fix(self) -> None:
        """Replace the picked line with the typed text (journaled; rejected text writes nothing)."""
        ed = self.editor
        sel = self._selected()
        if ed.sample is None or sel is None:
            return
        try:
            op = ed.store.fix_op(ed.sample.id, sel[0], str(self.text.value))
        except EditRejected as exc:
            ed._notify("Line not replaced", str(exc), "red")
            return
        if ed.commit(op) is not None:
            self.refresh()
