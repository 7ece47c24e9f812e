"""A dataset's health report (what ``cmacf-viz inspect`` prints): counts, bad samples, warnings.

Labels are read for every sample on their own, so a scene whose image is broken still has its
grasps counted and its label warnings listed; the sample is then listed as bad too.

Why parallel and how it stays identical: each sample gives a :class:`SampleReport` on its own
(in worker processes, in chunks of indices); the reports are merged in index order with the
same first-seen de-duplication of warnings, so any number of workers prints the same report.
Labels-only reads of Jacquard files take a fast path (:func:`clean_jacquard_count`): a file of
well-formed, valid lines only needs its lines counted; anything else goes through the lossless
:class:`~cmacf_viz.data.labelfile.LabelFile` parser for its exact warnings and errors.
"""

from __future__ import annotations

import gc
import os
import re
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import asdict, dataclass, field

import numpy as np

from cmacf_viz.data.base import DatasetBase
from cmacf_viz.data.sample import DataError

#: Below this many samples a process pool costs more than it saves.
PARALLEL_MIN = 64


@dataclass(slots=True)
class Summary:
    format: str
    root: str
    samples: int = 0
    grasps: int = 0
    invalid_grasps: int = 0
    labelled: int = 0
    bad_samples: list[dict[str, str]] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)

    def to_json_dict(self) -> dict[str, object]:
        """The CLI contract: exactly these keys."""
        d = asdict(self)
        return {k: d[k] for k in ("format", "samples", "grasps", "invalid_grasps", "bad_samples", "warnings")}


@dataclass(frozen=True, slots=True)
class SampleReport:
    """What one sample adds to the summary."""

    labelled: bool = False
    grasps: int = 0
    invalid: int = 0
    warnings: tuple[str, ...] = ()
    bad: dict[str, str] | None = None


# A Jacquard file of well-formed lines only: every non-blank line is 5 fields of number
# characters separated by ';' (spaces, tabs and CR around them, as LabelFile strips them).
_FIELD = r"[ \t\r]*[0-9.eE+\-]+[ \t\r]*"
_LINE = rf"(?:{_FIELD};){{4}}{_FIELD}"
_CLEAN_JACQUARD = re.compile(rf"(?:(?:{_LINE})?[ \t\r]*\n)*(?:{_LINE})?[ \t\r]*")


# The common case without any conversion: plain decimals (no exponent, at most 30 digits each
# side: always finite) and an opening and jaw with a non-zero digit and no minus sign (> 0).
_DEC = rb"(?:\d{1,30}(?:\.\d{0,30})?|\.\d{1,30})"
_POS = rb"\+?(?=[0-9.]*[1-9])" + _DEC
_W = rb"[ \t\r]*"
_PLAIN_LINE = (_W + rb"[+-]?" + _DEC + _W + b";") * 3 + (_W + _POS + _W + b";") + _W + _POS + _W
_PLAIN_JACQUARD = re.compile(rb"(?:(?:" + _PLAIN_LINE + rb")?[ \t\r]*\n)*(?:" + _PLAIN_LINE + rb")?[ \t\r]*")


def clean_jacquard_count(data: bytes) -> int | None:
    """The number of grasps of a Jacquard ``grasps.txt`` (its bytes) when every non-blank line
    is 5 finite numbers ``x;y;theta;opening;jaw`` with positive opening and jaw, i.e. when
    :class:`~cmacf_viz.data.labelfile.LabelFile` would give exactly that many valid grasps and
    no warning; None for anything else (the caller then parses it losslessly). One regular
    expression and one numpy conversion per file, ~20x faster than the lossless parse."""
    if _PLAIN_JACQUARD.fullmatch(data) is not None:
        rows = data.count(b";") // 4  # each non-blank line has exactly four
        return rows or None  # an empty file: LabelFile's error
    text = data.decode("latin-1")  # any other byte than the expression's fails it below
    if _CLEAN_JACQUARD.fullmatch(text) is None:
        return None
    fields = text.replace(";", " ").split()
    if not fields:
        return None  # empty: LabelFile's error
    try:
        # numpy converts each string as float() does (what LabelFile uses): "1e" fails both.
        values = np.array(fields, dtype=np.float64).reshape(-1, 5)
    except ValueError:
        return None
    if not (np.isfinite(values).all() and (values[:, 3] > 0).all() and (values[:, 4] > 0).all()):
        return None  # NaN/inf or zero size: LabelFile warns about those rows
    return len(values)


def _plain_labels(ds: DatasetBase) -> bool:
    """True when ``ds`` reads labels from its label files (no overlay or store in between)."""
    return getattr(type(ds), "load_labels", None) is DatasetBase.load_labels and hasattr(ds, "records")


def report_sample(ds: DatasetBase, i: int, images: bool, fast: bool = True) -> SampleReport:
    """Sample ``i``'s share of the summary (labels, then the images unless ``images=False``)."""
    warnings: list[str] = []
    labelled, grasps, invalid = False, 0, 0
    failed: DataError | None = None
    counted = None
    if fast and _plain_labels(ds):
        counted = _fast_label_count(ds, i)
    if counted is not None:
        labelled, grasps = counted >= 0, max(counted, 0)
    else:
        try:
            lf = ds.load_labels(i)
        except DataError as exc:
            failed = exc
        else:
            if lf is not None:
                labelled, grasps, invalid = True, lf.n_valid, lf.n_invalid
                warnings.extend(lf.warnings)
    if failed is None and images:
        try:
            warnings.extend(ds.load(i).warnings)
        except DataError as exc:
            failed = exc
    bad = None
    if failed is not None:
        sid = ds.records[i].id if hasattr(ds, "records") else ds.ids[i]  # ids is a fresh list
        bad = {"id": sid, "path": str(failed.path), "error": str(failed)}
    return SampleReport(labelled, grasps, invalid, tuple(warnings), bad)


def _fast_label_count(ds: DatasetBase, i: int) -> int | None:
    """A clean Jacquard label file's grasp count; -1 when the sample has no label file; None
    when the lossless parser must read it (other formats, any irregularity)."""
    r = ds.records[i]
    if r.label_format != "jacquard":
        return None
    if r.label_path is None:
        return -1
    try:
        with open(r.label_path, "rb") as fh:
            data = fh.read()
    except FileNotFoundError:
        return -1  # load_labels: no label file (or a broken link to one)
    except OSError:
        return None  # unreadable: LabelFile words the error
    return clean_jacquard_count(data)


# -- the process pool: the dataset goes to each worker once (fork: no copy at all) ------------
_WORKER_DS: DatasetBase | None = None


def _init_worker(ds: DatasetBase) -> None:
    global _WORKER_DS
    _WORKER_DS = ds


def _report_chunk(lo: int, hi: int, images: bool) -> tuple[int, list[SampleReport]]:
    assert _WORKER_DS is not None
    return lo, [report_sample(_WORKER_DS, i, images) for i in range(lo, hi)]


def default_workers() -> int:
    """Every core this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1


def iter_reports(ds: DatasetBase, images: bool = True, workers: int | None = None,
                 progress: Callable[[int], None] | None = None) -> list[SampleReport]:
    """One :class:`SampleReport` per sample, in index order; ``workers`` processes (None: every
    core; 1 or a small dataset: in this process). ``progress(n)`` after each ``n`` samples."""
    n = len(ds)
    workers = default_workers() if workers is None else max(1, workers)
    if workers == 1 or n < PARALLEL_MIN:
        out = []
        for i in range(n):
            out.append(report_sample(ds, i, images))
            if progress is not None:
                progress(1)
        return out
    # Chunks small enough for a live progress bar and an even spread, large enough that the
    # per-task overhead (a few ms) stays far below the work (~0.1 ms/label file, ~50 ms/image).
    chunk = max(1, min(2000 if not images else 64, n // (workers * 16) or 1))
    results: list[list[SampleReport] | None] = [None] * ((n + chunk - 1) // chunk)
    # Forked workers share the dataset's pages until something writes to them; the cyclic GC
    # walking 55,000 inherited records would copy them all into each worker. Frozen objects
    # are skipped by it (what the gc docs advise before a fork).
    gc.freeze()  # until the workers are forked (on the first submit)
    try:
        pool = ProcessPoolExecutor(workers, initializer=_init_worker, initargs=(ds,))
        futures = [pool.submit(_report_chunk, lo, min(n, lo + chunk), images) for lo in range(0, n, chunk)]
    finally:
        gc.unfreeze()
    with pool:
        for fut in as_completed(futures):
            lo, reports = fut.result()
            results[lo // chunk] = reports
            if progress is not None:
                progress(len(reports))
    return [r for part in results if part is not None for r in part]


def merge_reports(ds: DatasetBase, reports: Sequence[SampleReport]) -> Summary:
    """The summary of per-sample reports (warnings de-duplicated, first seen first)."""
    out = Summary(ds.format, str(ds.root), samples=len(ds))
    seen: set[str] = set()
    for r in reports:
        if r.labelled:
            out.labelled += 1
            out.grasps += r.grasps
            out.invalid_grasps += r.invalid
        for m in r.warnings:
            if m not in seen:
                seen.add(m)
                out.warnings.append(m)
        if r.bad is not None:
            out.bad_samples.append(r.bad)
    return out


def summarize(ds: DatasetBase, images: bool = True, workers: int | None = 1,
              progress: Callable[[int], None] | None = None) -> Summary:
    """Count valid/invalid GT grasps and list bad samples (``images=False``: labels only).

    ``workers``: processes to read with (1: this one; None: every core); the result does not
    depend on it. ``progress(n)`` is called as samples are done (for a progress bar)."""
    return merge_reports(ds, iter_reports(ds, images, workers, progress))
