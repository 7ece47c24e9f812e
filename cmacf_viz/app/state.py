"""The viewer's state, split the way viser splits it.

* Server-wide and shared by every browser tab: the dataset (:class:`SampleStore`), the models
  (:class:`ModelEntry`), the prediction cache (:class:`PredictionCache`, keyed by sample id, model
  and checkpoint) and the background :class:`PredictionWorker` that fills it off the UI thread.
* Per client: :class:`ViewState`, what one tab looks at (sample, toggles, heatmap choice). Tabs
  therefore see the same data and results but keep their own view choices.

No viser import here: the worker reports through a plain callback, which the app turns into
scene updates.
"""

from __future__ import annotations

import collections
import threading
import time
import traceback
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

from cmacf_viz.core.prediction import Prediction
from cmacf_viz.data.sample import Dataset, Sample


@dataclass(slots=True)
class ModelEntry:
    """A loaded model instance as the app shows it: ``name`` is the instance's unique label (the
    key of every cache, panel and table; the network name when the instance is unlabelled),
    predictor, checkpoint path (None for a freshly initialised, untrained model), overlay colour,
    the network it runs and the panel title (label, checkpoint file name, kind)."""

    name: str
    predictor: Any
    checkpoint: str | None
    color: tuple[int, int, int]
    untrained: bool = False
    network: str | None = None
    title: str | None = None

    def __post_init__(self) -> None:
        if self.network is None:
            self.network = self.name
        if self.title is None:
            self.title = self.name + (" · untrained" if self.untrained else "")

    @property
    def cache_tag(self) -> str:
        return self.checkpoint or "untrained"


class SampleLoadError(Exception):
    """A sample that failed to load; carries the message the GUI shows."""

    def __init__(self, index: int, sample_id: str, message: str) -> None:
        self.index, self.sample_id, self.message = index, sample_id, message
        super().__init__(f"sample {index} ({sample_id}): {message}")


class SampleStore:
    """Thread-safe, size-bounded cache of loaded samples over a (replaceable) dataset.

    Load failures are remembered per index so the browser can mark and skip them; any exception
    from a reader is caught here, so bad data never reaches the server loop."""

    def __init__(self, dataset: Dataset, capacity: int = 24) -> None:
        self._dataset = dataset
        self._capacity = capacity
        self._lock = threading.RLock()
        self._cache: collections.OrderedDict[str, Sample] = collections.OrderedDict()
        self.errors: dict[str, str] = {}
        self.load_ms: dict[str, float] = {}
        # ``dataset.ids`` builds a new list on each call (55,000 ids: ~1 ms); listed once per
        # dataset object and length, and a reverse index built on the first lookup by id.
        self._ids: tuple[tuple[int, int], list[str]] | None = None
        self._index: tuple[object, dict[str, int]] | None = None

    def _id_list(self) -> list[str]:
        ds = self._dataset
        key = (id(ds), len(ds))
        cached = self._ids
        if cached is None or cached[0] != key:
            cached = (key, list(ds.ids))
            self._ids = cached
        return cached[1]

    @property
    def dataset(self) -> Dataset:
        return self._dataset

    def replace_dataset(self, dataset: Dataset) -> None:
        """Swap in a re-opened dataset (``--watch``); cached samples stay valid by id."""
        with self._lock:
            self._dataset = dataset
            self._ids = self._index = None

    @property
    def ids(self) -> list[str]:
        """The dataset's ids (one shared list: do not modify it)."""
        return self._id_list()

    def index_of(self, sample_id: str) -> int | None:
        """The index of ``sample_id``, None if the dataset has no such sample (O(1))."""
        ids = self._id_list()
        key = self._ids[0] if self._ids is not None else None
        index = self._index
        if index is None or index[0] != key:
            index = (key, {sid: i for i, sid in enumerate(ids)})
            self._index = index
        return index[1].get(sample_id)

    def cached_ids(self) -> list[str]:
        """Ids of the samples held in memory (at most ``capacity``)."""
        with self._lock:
            return list(self._cache)

    def invalidate_id(self, sample_id: str) -> None:
        """Forget one cached sample by id (no index needed)."""
        with self._lock:
            self._cache.pop(sample_id, None)

    def __len__(self) -> int:
        return len(self._dataset)

    def sample_id(self, index: int) -> str:
        return self._id_list()[index]

    def get(self, index: int) -> Sample:
        """The sample at ``index`` (cached); raises :class:`SampleLoadError` on any failure."""
        with self._lock:
            if not 0 <= index < len(self._dataset):
                raise SampleLoadError(index, "?", f"index out of range 0..{len(self._dataset) - 1}")
            sid = self._id_list()[index]
            if sid in self._cache:
                self._cache.move_to_end(sid)
                return self._cache[sid]
            dataset = self._dataset
        t0 = time.perf_counter()
        try:
            sample = dataset.load(index)
            if sample.rgb is None and sample.depth is None:
                raise ValueError("sample has neither RGB nor depth")
        except Exception as exc:  # any reader failure is reported, never fatal
            msg = str(exc) or type(exc).__name__
            with self._lock:
                self.errors[sid] = msg
            raise SampleLoadError(index, sid, msg) from exc
        with self._lock:
            self.load_ms[sid] = (time.perf_counter() - t0) * 1e3
            self.errors.pop(sid, None)
            self._cache[sid] = sample
            while len(self._cache) > self._capacity:
                self._cache.popitem(last=False)
        return sample

    def invalidate(self, index: int) -> None:
        """Forget a cached sample (its labels changed on disk) so the next get re-reads it."""
        with self._lock:
            if 0 <= index < len(self._dataset):
                self._cache.pop(self._id_list()[index], None)

    def put(self, index: int, sample: Sample) -> None:
        """Replace the cached sample (e.g. after a label edit held in memory)."""
        with self._lock:
            self._cache[self._id_list()[index]] = sample


CacheKey = tuple[str, str, str]


class PredictionCache:
    """Predictions keyed by ``(sample id, model name, checkpoint tag)``; thread-safe."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._items: dict[CacheKey, Prediction] = {}
        self._errors: dict[CacheKey, str] = {}

    def get(self, key: CacheKey) -> Prediction | None:
        with self._lock:
            return self._items.get(key)

    def error(self, key: CacheKey) -> str | None:
        with self._lock:
            return self._errors.get(key)

    def put(self, key: CacheKey, prediction: Prediction) -> None:
        with self._lock:
            self._items[key] = prediction
            self._errors.pop(key, None)

    def put_error(self, key: CacheKey, message: str) -> None:
        with self._lock:
            self._errors[key] = message

    def __contains__(self, key: CacheKey) -> bool:
        with self._lock:
            return key in self._items or key in self._errors

    def __len__(self) -> int:
        with self._lock:
            return len(self._items)


@dataclass(slots=True)
class Job:
    index: int
    sample_id: str
    model: str
    submitted: float = field(default_factory=time.perf_counter)


ResultCallback = Callable[[int, str, str, "Prediction | None", "str | None", float], None]


class PredictionWorker:
    """One background thread that runs models on samples and fills the cache.

    Requests are served newest first (the sample the user just moved to matters more than the
    one they left); a request already cached or queued is not repeated. ``on_result(index,
    sample_id, model, prediction, error, queue_ms)`` is called from the worker thread."""

    def __init__(self, store: SampleStore, models: Sequence[ModelEntry], cache: PredictionCache,
                 on_result: ResultCallback, *, top_k: int = 5, max_pending: int = 256) -> None:
        self.store = store
        self.models = {m.name: m for m in models}
        self.cache = cache
        self.on_result = on_result
        self.top_k = top_k
        self._pending: collections.deque[Job] = collections.deque(maxlen=max_pending)
        self._cond = threading.Condition()
        self._stop = False
        self._busy: Job | None = None
        self._thread = threading.Thread(target=self._run, name="cmacf-predict", daemon=True)
        self._thread.start()

    def key(self, sample_id: str, model: str) -> CacheKey:
        return (sample_id, model, self.models[model].cache_tag)

    def submit(self, index: int, models: Sequence[str], *, front: bool = True) -> list[str]:
        """Queue ``models`` on sample ``index``, in front of older requests (or, for a prefetch,
        ``front=False``, behind them); returns the models actually queued (the others are
        cached, queued or running already; a prefetch never displaces a queued job)."""
        sid = self.store.sample_id(index)
        queued = []
        with self._cond:
            for name in reversed(list(models)):
                if name not in self.models or self.key(sid, name) in self.cache:
                    continue
                busy = self._busy
                if busy is not None and (busy.sample_id, busy.model) == (sid, name):
                    continue
                dup = [j for j in self._pending if (j.sample_id, j.model) == (sid, name)]
                if dup and not front:
                    continue
                for job in dup:
                    self._pending.remove(job)
                queued.append(name)
            if front:
                self._pending.extendleft(Job(index, sid, n) for n in queued)
            else:
                self._pending.extend(Job(index, sid, n) for n in reversed(queued))
            self._cond.notify()
        return queued[::-1]

    def drop_pending(self, keep: Callable[[Job], bool]) -> None:
        """Forget queued jobs that ``keep`` rejects (``--watch`` drops frames it fell behind on)."""
        with self._cond:
            self._pending = collections.deque((j for j in self._pending if keep(j)),
                                              maxlen=self._pending.maxlen)

    def idle(self) -> bool:
        with self._cond:
            return not self._pending and self._busy is None

    def wait_idle(self, timeout: float = 60.0) -> bool:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if self.idle():
                return True
            time.sleep(0.01)
        return self.idle()

    def stop(self) -> None:
        with self._cond:
            self._stop = True
            self._cond.notify_all()
        self._thread.join(timeout=10)

    def _run(self) -> None:
        while True:
            with self._cond:
                while not self._pending and not self._stop:
                    self._cond.wait()
                if self._stop:
                    return
                job = self._pending.popleft()
                self._busy = job
            try:
                self._do(job)
            finally:
                with self._cond:
                    self._busy = None

    def _do(self, job: Job) -> None:
        queue_ms = (time.perf_counter() - job.submitted) * 1e3
        entry = self.models[job.model]
        key = (job.sample_id, job.model, entry.cache_tag)
        pred: Prediction | None = None
        err: str | None = None
        try:
            if self.store.sample_id(job.index) != job.sample_id:
                raise SampleLoadError(job.index, job.sample_id, "dataset changed before inference")
            sample = self.store.get(job.index)
            pred = entry.predictor.predict(sample, self.top_k)
            self.cache.put(key, pred)
        except SampleLoadError as exc:
            err = exc.message
            self.cache.put_error(key, err)
        except Exception as exc:  # a model failing on one input must not stop the worker
            err = f"{type(exc).__name__}: {exc}"
            self.cache.put_error(key, err)
            traceback.print_exc()
        try:
            self.on_result(job.index, job.sample_id, job.model, pred, err, queue_ms)
        except Exception:
            traceback.print_exc()


HEATMAP_KINDS = ("none", "quality", "angle", "width")


@dataclass(slots=True)
class ViewState:
    """What one browser tab looks at; changed only by that tab's GUI."""

    index: int = 0
    models: list[str] = field(default_factory=list)
    heatmap: str = "quality"
    cmap: str = "viridis"
    opacity: float = 0.6
    top_k: int = 3
    show_gt: bool = True
    gt_mode: str = "auto"  # GT panel display mode, see app/gtdisplay.py (GT_MODES)
    show_negatives: bool = True
    show_scores: bool = True
    show_cloud: bool = True
    show_grippers: bool = True
    cloud_color: str = "rgb"
    split: str = "all"
    follow_live: bool = True
    selected: tuple[str, int] | None = None  # ("gt" | model name, rectangle index)
    threshold: float = 0.25  # the IoU threshold the panels' pass/fail marks are drawn at
    seq: int = 0  # bumps on every sample change so late results for an old sample are ignored
