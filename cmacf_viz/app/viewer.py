"""The viser app: a sample browser over a dataset with live predictions in 2D and 3D.

:class:`ViewerApp` holds what all tabs share (dataset, models, prediction cache, worker) and
creates one :class:`ClientSession` per connected tab; a session owns that tab's GUI
(``client.gui``) and scene (``client.scene``) and its :class:`~cmacf_viz.app.state.ViewState`.
Callbacks are thin: they update the view state and call the session's draw methods, which call
the pure modules (:mod:`layout`, :mod:`colormaps`, :mod:`space3d`, :mod:`summary`).

Hooks for the other parts of the app:

* ``editor_factory(session) -> editor``: called once per tab; the editor (GT editing) gets
  ``editor.show(index, sample, plane)`` after each draw of the GT panel, and
  ``editor.on_click(uv, event)`` for clicks on the GT image (``uv`` in image pixels), and
  ``editor.close()`` when the tab goes. After changing labels it calls
  ``app.labels_changed(index, sample)`` so every tab redraws.
* ``recorder.log_sample(index, sample, predictions, verdicts)`` once every model has a result
  for a sample; ``recorder.close()`` from :meth:`ViewerApp.stop`.
"""

from __future__ import annotations

import threading
import time
import traceback
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

from cmacf_viz.app import (
    layout,
    table_gui,
)
from cmacf_viz.app.session import (  # noqa: F401 - re-exported: the tab's names live there
    FOV,
    GUI_WIDTH_PX,
    MAX_GT_ON_MODEL_PANEL,
    ClientSession,
    _splits,
    intrinsics_of,
    split_indices,
    split_options,
    viewport_size,
)
from cmacf_viz.app.state import (
    ModelEntry,
    PredictionCache,
    PredictionWorker,
    SampleLoadError,
    SampleStore,
)
from cmacf_viz.app.textures import DisplayCache
from cmacf_viz.app.viser_patches import memoise_prop_hints
from cmacf_viz.app.watch import WatchFollower
from cmacf_viz.core.matches import GraspMatches, match_grasps
from cmacf_viz.core.metric import ImageVerdict, evaluate_image
from cmacf_viz.core.prediction import Prediction
from cmacf_viz.data.base import DatasetBase
from cmacf_viz.data.sample import Dataset, Sample


def model_entries(predictors: Sequence[Any]) -> list[ModelEntry]:
    """Wrap predictors (``.label`` else ``.name``, ``.checkpoint``, ``.title``) with colours,
    keyed by label (two checkpoints of one network are two entries); a predictor without a
    checkpoint is a freshly initialised, untrained model."""
    out = []
    for i, p in enumerate(predictors):
        if isinstance(p, ModelEntry):
            out.append(p)
            continue
        ckpt = getattr(p, "checkpoint", None)
        label = getattr(p, "label", None) or p.name
        out.append(ModelEntry(label, p, None if ckpt is None else str(ckpt), layout.model_color(i),
                              untrained=ckpt is None, network=p.name, title=getattr(p, "title", None)))
    labels = [m.name for m in out]
    if len(set(labels)) != len(labels):
        raise ValueError(f"model labels must be unique; got {labels}")
    return out


class ViewerApp:
    """The server-wide part of the viewer (see the module docstring)."""

    def __init__(self, server, dataset: Dataset, predictors: Sequence[Any], *, recorder=None,
                 editor_factory: Callable[[ClientSession], Any] | None = None,
                 watch_dir: str | Path | None = None,
                 reopen: Callable[[], DatasetBase] | None = None, top_k: int = 5,
                 notice: str = "", watch_interval: float = 0.1, results: Any = None) -> None:
        memoise_prop_hints()  # viser handles: type hints once per class, not per node (viser_patches.py)
        self.server = server
        self.models = model_entries(predictors)
        # The samples/triage table (built lazily, shared by the tabs); ``results``: serve --results.
        self.tables = table_gui.TableSource.for_app(self, results)
        self.store = SampleStore(dataset)
        self.textures = DisplayCache()
        self.cache = PredictionCache()
        self.recorder = recorder
        self.editor_factory = editor_factory
        self.notice = notice
        self.max_top_k = top_k
        self.sessions: dict[int, ClientSession] = {}
        self.queue_ms: dict[tuple[str, str], float] = {}
        self.verdicts: dict[tuple[str, str], ImageVerdict] = {}
        self.matches: dict[tuple[str, str], GraspMatches] = {}  # per-grasp verdicts (verdict_view)
        self._logged: set[str] = set()
        self._lock = threading.RLock()
        self._draw_thread = ThreadPoolExecutor(max_workers=1, thread_name_prefix="cmacf-draw")
        self.worker = PredictionWorker(self.store, self.models, self.cache, self._on_result, top_k=top_k)
        self.watch: WatchFollower | None = None
        server.scene.set_up_direction("-y")
        # Nothing here casts a shadow (images, lines, points); viser's default cascaded shadow
        # maps still cost a render pass per frame, the largest part of a frame in software GL.
        server.scene.configure_default_lights(enabled=True, cast_shadow=False)
        server.on_client_connect(self._connect)
        server.on_client_disconnect(self._disconnect)
        if watch_dir is not None:
            if reopen is None:
                raise ValueError("watch_dir needs reopen= (how to re-read the folder)")
            self.watch = WatchFollower(self, Path(watch_dir), reopen, watch_interval)
            self.watch.start()
        if len(self.store):
            self.worker.submit(0, [m.name for m in self.models])

    def prepare_in_background(self) -> threading.Thread:
        """Build what every tab shares (splits, the samples table) now, while nobody waits, not
        when the first tab connects (0.7 s of GIL time there on 55,000 Jacquard scenes). The
        server calls it once it has printed its URL, so it does not delay that line either; a
        tab that connects meanwhile waits for this build instead of starting a second one."""
        thread = threading.Thread(target=self._prepare_shared, name="cmacf-prepare", daemon=True)
        thread.start()
        return thread

    def _prepare_shared(self) -> None:
        try:
            _splits(self.store.dataset)
            self.tables.get()
        except Exception:  # a tab that connects computes it again and reports what fails
            traceback.print_exc()

    # -- shared state ----------------------------------------------------------------------
    @property
    def model_names(self) -> list[str]:
        return [m.name for m in self.models]

    def entry(self, name: str) -> ModelEntry:
        return next(m for m in self.models if m.name == name)

    def prediction(self, sample_id: str, model: str) -> Prediction | None:
        return self.cache.get((sample_id, model, self.entry(model).cache_tag))

    def prediction_error(self, sample_id: str, model: str) -> str | None:
        return self.cache.error((sample_id, model, self.entry(model).cache_tag))

    def best_ious(self) -> dict[tuple[str, str], float]:
        with self._lock:
            return {k: v.best_iou for k, v in self.verdicts.items()}

    def verdict(self, sample: Sample, model: str) -> ImageVerdict | None:
        """The metric for ``model`` on ``sample`` (top-1), computed once per labels version."""
        pred = self.prediction(sample.id, model)
        if pred is None:
            return None
        key = (sample.id, model)
        with self._lock:
            if key in self.verdicts:
                return self.verdicts[key]
        v = evaluate_image(pred.grasps, sample.grasps, top_n=1)
        with self._lock:
            self.verdicts[key] = v
        return v

    def grasp_matches(self, sample: Sample, model: str) -> GraspMatches | None:
        """Every predicted grasp's verdict (and every GT rectangle's) for ``model`` on
        ``sample``, computed once per labels version; None before the prediction exists."""
        pred = self.prediction(sample.id, model)
        if pred is None:
            return None
        key = (sample.id, model)
        with self._lock:
            if key in self.matches:
                return self.matches[key]
        m = match_grasps(pred.grasps, sample.grasps)
        with self._lock:
            self.matches[key] = m
        return m

    def _on_result(self, index: int, sample_id: str, model: str, pred: Prediction | None,
                   error: str | None, queue_ms: float) -> None:
        """Worker thread: a model finished on a sample. Drawing goes to the draw thread, so the
        worker starts the next inference at once (``--watch`` throughput)."""
        self.queue_ms[(sample_id, model)] = queue_ms
        self._draw_thread.submit(self._deliver, index, sample_id, model)

    def wait_idle(self, timeout: float = 120.0) -> bool:
        """True once no inference is queued or running and every result has been drawn."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if not self.worker.wait_idle(max(0.0, deadline - time.monotonic())):
                return False
            self._draw_thread.submit(lambda: None).result(max(0.0, deadline - time.monotonic()))
            if self.worker.idle():
                return True
        return False

    def _deliver(self, index: int, sample_id: str, model: str) -> None:
        """Draw thread: redraw the tabs looking at the sample, record it once complete."""
        for session in list(self.sessions.values()):
            try:
                session.on_prediction(index, sample_id, model)
                session.prepare(index, sample_id)
            except Exception:
                traceback.print_exc()
        self._maybe_record(index, sample_id)

    def _maybe_record(self, index: int, sample_id: str) -> None:
        if self.recorder is None or sample_id in self._logged:
            return
        preds = {m: self.prediction(sample_id, m) for m in self.model_names}
        if any(p is None and self.prediction_error(sample_id, m) is None for m, p in preds.items()):
            return
        try:
            sample = self.store.get(index)
        except SampleLoadError:
            return
        got = {m: p for m, p in preds.items() if p is not None}
        verdicts = {m: self.verdict(sample, m) for m in got}
        with self._lock:
            if sample_id in self._logged:
                return
            self._logged.add(sample_id)
        try:
            self.recorder.log_sample(index, sample, got, verdicts)
        except Exception:
            traceback.print_exc()

    def labels_changed(self, index: int, sample: Sample | None = None) -> None:
        """GT of sample ``index`` changed: drop cached verdicts and redraw every tab on it."""
        if sample is None:
            self.store.invalidate(index)
        else:
            self.store.put(index, sample)
        sid = self.store.sample_id(index)
        with self._lock:
            for m in self.model_names:
                self.verdicts.pop((sid, m), None)
                self.matches.pop((sid, m), None)
        for session in list(self.sessions.values()):
            if session.view.index == index:
                session.show(index, keep_selection=True)

    def dataset_grew(self, dataset: Dataset) -> None:
        """``--watch``: a re-read folder has new frames. Predict the newest, let tabs follow."""
        self.store.replace_dataset(dataset)
        newest = len(dataset) - 1
        if newest < 0:
            return
        newest_id = self.store.sample_id(newest)
        self.worker.drop_pending(lambda j: j.sample_id == newest_id)
        self.worker.submit(newest, self.model_names)
        for session in list(self.sessions.values()):
            session.dataset_grew(newest)

    # -- clients ---------------------------------------------------------------------------
    def _connect(self, client) -> None:
        try:
            session = ClientSession(self, client)
            self.sessions[client.client_id] = session
            session.start()
        except Exception:
            traceback.print_exc()

    def _disconnect(self, client) -> None:
        session = self.sessions.pop(client.client_id, None)
        if session is not None:
            session.close()

    def stop(self) -> None:
        if self.watch is not None:
            self.watch.stop()
        self.worker.stop()
        self._draw_thread.shutdown(wait=True)
        if self.recorder is not None:
            try:
                self.recorder.close()
            except Exception:
                traceback.print_exc()


