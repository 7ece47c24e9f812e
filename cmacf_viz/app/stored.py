"""Results computed elsewhere (``serve --results DIR``): triage columns, stale flags and the
stored top-k grasps as the viewer's "predictions", with the real model loaded only on demand.

A results folder is ``cmacf-viz eval --out DIR``'s ``per_sample.parquet`` + ``summary.json``
(read with :mod:`cmacf_viz.results`, no torch). Each model instance in it becomes a
:class:`StoredModelEntry`: its predictor answers from the file at once (no inference), marked
as coming from the results; when a tab asks for heatmaps, :func:`request_live` loads the real
network (``model_name`` + ``checkpoint`` of the results) in the background and the entry's cache
tag changes, so the worker recomputes live predictions with maps.

Stale results are flagged per sample and model, never silently mixed in (see
:func:`load_results`): ``dataset`` (the results' ``ids_hash`` differs from the open dataset's),
``checkpoint`` (a loaded model of the same label has other weights), ``labels`` (the sample's
GT was edited after, or is read from another label source than, the results).
"""

from __future__ import annotations

import threading
import time
import traceback
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from cmacf_viz.app.state import ModelEntry
from cmacf_viz.app.triage_table import ModelColumns
from cmacf_viz.core.prediction import Prediction


@dataclass(slots=True)
class StoredModel:
    """One model instance of a results folder, aligned to the open dataset."""

    label: str
    model_name: str
    checkpoint: str | None
    checkpoint_hash: str
    folder: Path
    results: Any  # app.results_columns.ResultsColumns
    row_of: npt.NDArray[np.int64]  # dataset index -> row in ``results`` (-1: none)
    columns: ModelColumns
    label_source: str = "original"
    written: float = 0.0  # mtime of the results table (epoch s)

    def grasps(self, index: int) -> npt.NDArray[np.float32] | None:
        """Stored top-k of dataset sample ``index`` as (k, 6) (x, y, angle, width, length,
        quality), or None when the results have no row for it."""
        if not 0 <= index < len(self.row_of) or self.row_of[index] < 0:
            return None
        return self.results.grasps(int(self.row_of[index]))


@dataclass(slots=True)
class LoadedResults:
    models: list[StoredModel] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    seconds: float = 0.0

    @property
    def columns(self) -> list[ModelColumns]:
        return [m.columns for m in self.models]

    def stale_count(self) -> int:
        return int(sum(int((m.columns.has & (m.columns.stale != "")).sum()) for m in self.models))


def _same_overlay(label_source: str, overlay: Path | None) -> bool:
    if overlay is None or not label_source.startswith("overlay:"):
        return False
    try:
        return Path(label_source.split(":", 1)[1]).resolve() == Path(overlay).resolve()
    except OSError:
        return False


def load_results(folders: Sequence[str | Path], ids: Sequence[str], *,
                 loaded: Mapping[str, tuple[str | None, bool]] | None = None) -> LoadedResults:
    """Read results folders and align them to the dataset ``ids`` (stale ``dataset`` and
    ``checkpoint`` flags; :func:`flag_edited` adds ``labels``).

    ``loaded``: label -> (checkpoint path or None, untrained) of the models the viewer runs, to
    compare checkpoint hashes. Raises ``ResultsError`` naming the file for a bad folder."""
    import pyarrow as pa

    from cmacf_viz.app.results_columns import matches, read_columns
    from cmacf_viz.results import file_hash, ids_hash

    t0 = time.perf_counter()
    out = LoadedResults()
    ids = list(ids)
    n = len(ids)
    ids_pa = pa.array(ids, type=pa.string())
    here = ids_hash(ids)
    pos: dict[str, int] | None = None
    loaded = dict(loaded or {})
    hashes: dict[str, str] = {}
    taken: set[str] = set()
    for folder in folders:
        res = read_columns(folder)
        folder = Path(res.path)
        summary = res.summary
        mtime = (folder / "per_sample.parquet").stat().st_mtime if (folder / "per_sample.parquet").exists() else 0.0
        other_data = bool(summary.get("ids_hash")) and summary.get("ids_hash") != here
        if other_data:
            out.notes.append(f"{folder}: computed on another dataset (ids hash {summary.get('ids_hash')} ≠ "
                             f"{here}): its rows are flagged stale")
        src = str(summary.get("label_source", "original"))
        idx = res.index.copy()
        good = matches(ids_pa, idx, res.sample_ids)
        if not good.all():  # another listing: match those rows by id
            if pos is None:
                pos = {s: i for i, s in enumerate(ids)}
            bad = np.flatnonzero(~good)
            idx[bad] = [pos.get(str(s), -1) for s in res.sample_ids.take(pa.array(bad)).to_pylist()]
        missing = int((idx < 0).sum())
        if missing:
            out.notes.append(f"{folder}: {missing} rows name samples this dataset does not have (ignored)")
        for label in res.labels:
            rows = res.rows_of(label)
            rows = rows[idx[rows] >= 0]
            name = label if label not in taken else f"{label}·{folder.name}"
            taken.add(name)
            c = res.numbers
            first = int(rows[0]) if len(rows) else None
            model_name = str(res.string("model_name", first)) if first is not None else label
            ckpt = res.string("checkpoint", first) if first is not None else None
            chash = res.checkpoint_hash(label) or (str(res.string("checkpoint_hash", first))
                                                   if first is not None else "")
            cols = ModelColumns.empty(name, n, source=str(folder))
            at = idx[rows]
            cols.has[at] = True
            cols.success[at] = c["pass@0.25"][rows]
            cols.best_iou[at] = c["best_iou"][rows]
            cols.dtheta[at] = c["delta_theta_deg"][rows]
            cols.reason = cols.reason.astype("<U16")
            cols.reason[at] = res.reason[rows]
            cols.top_score[at] = c["top_score"][rows]
            cols.n_gt[at] = c["n_gt"][rows]
            top1 = np.full((n, 5), np.nan)
            off = res.top_k_offsets
            nonempty = off[rows + 1] > off[rows]
            first_of = off[rows][nonempty]
            top1[at[nonempty]] = np.stack([res.top_k[f][first_of] for f in ("x", "y", "angle", "width", "length")],
                                          1)
            cols.top1 = top1
            stale = np.full(n, "", dtype=object)

            def flag(where: npt.NDArray[np.bool_], why: str, stale: npt.NDArray = stale) -> None:
                stale[where] = np.where(stale[where] == "", why, stale[where] + "," + why)

            if other_data:
                flag(cols.has.copy(), "dataset")
            if name in loaded:
                path, untrained = loaded[name]
                if path is not None and Path(path).is_file():
                    if path not in hashes:
                        hashes[path] = file_hash(path)
                    now = hashes[path]
                else:
                    now = "untrained"
                differs = (now != chash) if not (untrained and chash.startswith("untrained:")) else False
                if differs:
                    flag(cols.has.copy(), "checkpoint")
                    out.notes.append(f"{name}: the loaded checkpoint ({now}) is not the one of {folder} "
                                     f"({chash}): its results are flagged stale")
            cols.stale = stale.astype(str)
            row_of = np.full(n, -1, dtype=np.int64)
            row_of[at] = rows
            out.models.append(StoredModel(name, model_name, None if ckpt is None else str(ckpt), chash, folder,
                                          res, row_of, cols, src, mtime))
    out.seconds = time.perf_counter() - t0
    return out


def flag_edited(loaded: LoadedResults, ids: Sequence[str], edited: Mapping[str, float],
                overlay: Path | None) -> int:
    """Mark ``labels`` stale where a sample's GT differs from what the results were judged on:
    ``edited`` maps sample id -> time of its last edit in the viewer's label ``overlay``. Results
    judged on the original labels (or another overlay) are stale for every edited sample;
    results judged on this overlay, for samples edited after the results were written.
    Returns the number of (sample, model) results flagged."""
    if not edited:
        return 0
    ids_arr = np.asarray(list(ids), dtype=str)
    n = 0
    for m in loaded.models:
        same = _same_overlay(m.label_source, overlay)
        touched = [s for s, t in edited.items() if not same or t > m.written]
        if not touched:
            continue
        hit = np.isin(ids_arr, np.asarray(touched, dtype=str)) & m.columns.has
        st = m.columns.stale.astype(object)
        st[hit] = np.where(st[hit] == "", "labels", st[hit] + ",labels")
        m.columns.stale = st.astype(str)
        n += int(hit.sum())
    if n:
        loaded.notes.append(f"{n} results judged on other labels than the current overlay's: flagged stale (labels)")
    return n


def results_for_serve(folders: Sequence[str | Path], dataset: Any, predictors: Sequence[Any],
                      colors: Callable[[int], tuple[int, int, int]]) -> tuple[list[StoredModelEntry], LoadedResults]:
    """``serve --results``: the results aligned to ``dataset``, checked against the loaded
    ``predictors``, and one stored entry per model instance that is not loaded live."""
    loaded = {getattr(p, "label", None) or p.name: (None if p.checkpoint is None else str(p.checkpoint),
                                                    p.checkpoint is None) for p in predictors}
    res = load_results(folders, dataset.ids, loaded=loaded)
    return stored_entries(res, colors, start=len(predictors), skip=list(loaded)), res


def label_edits(editing: Any) -> tuple[dict[str, float], Path | None]:
    """The editor's edited samples (id -> mtime of its label file in the overlay) and overlay."""
    if editing is None:
        return {}, None
    store = editing.store
    out = {}
    for sid in store.touched():
        try:
            out[sid] = store.target_path(sid).stat().st_mtime
        except OSError:
            out[sid] = time.time()
    return out, store.overlay


class StoredPredictor:
    """A predictor that answers from a results file; ``live`` (set by :func:`request_live`) is
    the real network once loaded, and then answers instead (with maps)."""

    def __init__(self, stored: StoredModel, ids_of: Callable[[], Sequence[str]] | None = None) -> None:
        self.stored = stored
        self.name = stored.label
        self.label = stored.label
        self.checkpoint = stored.checkpoint
        self.live: Any = None
        self.live_error: str | None = None
        self.calls = 0  # stored answers given
        self.live_calls = 0
        self._pos: dict[str, int] | None = None
        self._ids_of = ids_of

    def _index(self, sample: Any) -> int:
        i = getattr(sample, "index", None)
        res = self.stored.results
        if isinstance(i, int) and 0 <= i < len(self.stored.row_of) and self.stored.row_of[i] >= 0 \
                and res.sample_id(int(self.stored.row_of[i])) == sample.id:
            return i
        if self._pos is None:
            rows = np.flatnonzero(self.stored.row_of >= 0)
            sids = res.sample_ids.take(self.stored.row_of[rows]).to_pylist()
            self._pos = {str(s): int(j) for s, j in zip(sids, rows, strict=True)}
        return self._pos.get(sample.id, -1)

    def predict(self, sample: Any, top_k: int = 5) -> Prediction:
        live = self.live
        if live is not None:
            self.live_calls += 1
            return live.predict(sample, top_k)
        self.calls += 1
        g = self.stored.grasps(self._index(sample))
        if g is None:
            raise ValueError(f"no stored result for {sample.id} in {self.stored.folder}")
        g = np.asarray(g, dtype=np.float64)[:top_k]
        return Prediction(self.name, sample.id, g[:, :5], g[:, 5], timings_ms={"stored": 0.0},
                          checkpoint=f"results:{self.stored.folder}")


class StoredModelEntry(ModelEntry):
    """A model panel fed from a results file; its cache tag changes when it goes live."""

    @property
    def cache_tag(self) -> str:
        p = self.predictor
        return f"results:{p.stored.folder}" + (":live" if p.live is not None else "")

    @property
    def label(self) -> str:
        return self.name


def stored_entries(loaded: LoadedResults, colors: Callable[[int], tuple[int, int, int]], start: int = 0,
                   skip: Sequence[str] = ()) -> list[StoredModelEntry]:
    """One entry per stored model not in ``skip`` (labels the viewer loads as live models)."""
    out = []
    for m in loaded.models:
        if m.label in skip:
            continue
        untrained = m.checkpoint_hash.startswith("untrained:")
        ck = Path(m.checkpoint).name if m.checkpoint else ("untrained" if untrained else "")
        out.append(StoredModelEntry(m.label, StoredPredictor(m), m.checkpoint, colors(start + len(out)),
                                    untrained=untrained, network=m.model_name,
                                    title=" · ".join(x for x in (m.label, ck, f"results {m.folder.name}") if x)))
    return out


def is_stored(prediction: Prediction | None) -> bool:
    return prediction is not None and "stored" in prediction.timings_ms


def source_mark(prediction: Prediction | None) -> str:
    """The text drawn under a panel whose grasps come from a results file ("" otherwise)."""
    if not is_stored(prediction):
        return ""
    ck = str(prediction.checkpoint or "")
    return "◆ stored top-k from results " + Path(ck.removeprefix("results:")).name


_live_lock = threading.Lock()


def request_live(app: Any, models: Sequence[str], on_ready: Callable[[str, str | None], None] | None = None,
                 load: Callable[[StoredModel], Any] | None = None) -> list[str]:
    """Load the real networks of the stored ``models`` (heatmaps were asked for) in the
    background; when one is ready, every tab's current sample is predicted again, live.
    Returns the models whose loading started."""
    started = []
    for name in models:
        entry = next((m for m in app.models if m.name == name), None)
        if not isinstance(entry, StoredModelEntry):
            continue
        p: StoredPredictor = entry.predictor
        with _live_lock:
            if p.live is not None or getattr(p, "_loading", False) or p.live_error:
                continue
            p._loading = True  # type: ignore[attr-defined]
        started.append(name)
        threading.Thread(target=_load_live, args=(app, p, on_ready, load), name=f"cmacf-live-{name}",
                         daemon=True).start()
    return started


def _load_live(app: Any, p: StoredPredictor, on_ready: Callable[[str, str | None], None] | None,
               load: Callable[[StoredModel], Any] | None) -> None:
    err = None
    print(f"live: loading the network behind {p.name} (heatmaps asked for)", flush=True)
    try:
        if load is not None:
            live = load(p.stored)
        else:
            from cmacf_viz.pipeline.predictor import Predictor

            s = p.stored
            if s.checkpoint is None:
                raise ValueError(f"{s.label}: the results were made by an untrained model; its weights "
                                 "cannot be recreated here")
            live = Predictor.load(s.model_name, s.checkpoint)
        s = p.stored
        if s.checkpoint is not None and Path(s.checkpoint).is_file() and s.checkpoint_hash:
            from cmacf_viz.results import file_hash

            now = file_hash(s.checkpoint)
            if now != s.checkpoint_hash:  # the file changed since the results were computed
                st = s.columns.stale.astype(object)
                hit = s.columns.has & np.array(["checkpoint" not in str(x) for x in st], dtype=bool)
                st[hit] = np.where(st[hit] == "", "checkpoint", st[hit] + ",checkpoint")
                s.columns.stale = st.astype(str)
                tables = getattr(app, "tables", None)
                if tables is not None:
                    tables.labels_changed()
                print(f"results: {s.checkpoint} ({now}) is not the checkpoint of {s.folder} "
                      f"({s.checkpoint_hash}): {s.label}'s stored results flagged stale", flush=True)
        p.live = live
        for session in list(app.sessions.values()):
            app.worker.submit(session.view.index, session.view.models)
    except Exception as exc:  # the stored grasps stay; the tab is told why
        traceback.print_exc()
        err = f"{type(exc).__name__}: {exc}"
        p.live_error = err
    finally:
        p._loading = False  # type: ignore[attr-defined]
    if on_ready is not None:
        on_ready(p.name, err)


def any_stored(models: Sequence[ModelEntry]) -> bool:
    return any(isinstance(m, StoredModelEntry) for m in models)


def wants_maps(session: Any) -> None:
    """A tab picked a heatmap: load the real networks behind its stored models (once)."""
    if session.view.heatmap == "none":
        return

    def ready(name: str, err: str | None) -> None:
        try:
            if err is None:
                session.client.add_notification(f"{name}: live", "the network is loaded; maps follow",
                                                color="green", auto_close_seconds=4.0)
            else:
                session.client.add_notification(f"{name}: stored grasps only",
                                                f"cannot run the network live: {err}"[:300], color="yellow",
                                                auto_close_seconds=8.0)
        except Exception:
            traceback.print_exc()

    request_live(session.app, session.view.models, on_ready=ready)


def draw_source_mark(scene: Any, name: str, panel: Any, prediction: Prediction | None) -> None:
    """Under a model panel's title: that its grasps come from a results file (or nothing)."""
    text = source_mark(prediction)
    if not text:
        scene.remove_by_name(name)
        return
    x, _y, z = panel.title_position
    top = panel.plane.centre[1] - panel.plane.height / 2  # inside the image, at its top-left corner
    scene.add_label(name, text, position=(x, top + 0.02 * panel.plane.height, z), anchor="top-left",
                    font_screen_scale=0.7)
