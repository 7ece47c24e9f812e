"""The editor's triage folder: evaluate the dataset, build the queue from an evaluation or
``per_sample.csv`` files, step through it (a mixin of :class:`cmacf_viz.app.editing.Editor`;
the table itself is :mod:`cmacf_viz.app.table_gui`)."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

from cmacf_viz.app.table_gui import TablePanel
from cmacf_viz.app.triage_table import columns_from_rows
from cmacf_viz.labels import triage


class TriageMixin:
    """The triage queue of one tab's :class:`~cmacf_viz.app.editing.Editor`."""

    if TYPE_CHECKING:  # the rest of the editor's state and methods: app/editing.py's Editor
        def __getattr__(self, name: str) -> Any: ...

    def _build_triage_gui(self) -> None:
        gui = self.gui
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
        self.b_evaluate.on_click(lambda _e: self.evaluate_dataset())
        self.b_queue.on_click(lambda _e: self.build_queue())
        self.b_qnext.on_click(lambda _e: self.queue_next())

    def evaluate_dataset(self) -> None:
        """The *evaluate dataset* button: runs off the UI thread, see :class:`~cmacf_viz.app.triage_eval.DatasetEvaluation`."""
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
