"""The pieces of a sharded evaluation on disk: deterministic parts, one file per part.

A run's test samples (per model instance and fold) are cut into *parts*: consecutive runs of
``part_size`` samples, a multiple of the batch size, so every batch holds the same samples as in
a single-process run and the numbers are the same to the bit. Part ``p`` belongs to rank
``p % world_size``. Each part is written as one JSON file, atomically (tmp file, fsync, rename),
under ``OUT/.parts/<label>-<key>/``: ``key`` hashes everything that decides the numbers (data and
its ids, label source and edits, checkpoint bytes, preprocessing, decoding, split, metric
settings), so a rerun with the same arguments finds its parts and skips them, a rerun with
anything changed starts afresh, and the world size may change between runs. A part file that is
missing, torn or made under another key is simply not trusted: it is computed again.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import re
import signal
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from cmacf_viz.pipeline.evaluate import THRESHOLDS, SampleRow

PART_VERSION = 1
PARTS_DIR = ".parts"
#: test hook, ``N`` or ``RANK:N``: the process (of that rank) SIGKILLs itself while writing its
#: (N+1)-th part (tmp written, not renamed), as a rank killed mid-run dies; the resume tests use it
KILL_ENV = "CMACF_VIZ_EVAL_KILL_AFTER_PARTS"
_written = 0


def _kill_now() -> bool:
    value = os.environ.get(KILL_ENV)
    if not value:
        return False
    rank, _, n = value.rpartition(":")
    if rank and rank != os.environ.get("RANK", "0"):
        return False
    return _written >= int(n)


def safe_name(label: str) -> str:
    """A label as a folder name (labels may hold ``·``, ``=``, spaces)."""
    return re.sub(r"[^A-Za-z0-9._-]+", "_", label).strip("_") or "model"


def run_key(fields: dict[str, Any]) -> str:
    """Hash of everything that decides a unit's numbers (JSON with sorted keys)."""
    text = json.dumps(fields, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:12]


def part_ranges(n: int, part_size: int, batch_size: int) -> list[tuple[int, int]]:
    """``[start, stop)`` of every part over ``n`` test samples; parts hold whole batches."""
    size = max(batch_size, math.ceil(part_size / batch_size) * batch_size)
    return [(s, min(s + size, n)) for s in range(0, n, size)]


def mine(n_parts: int, rank: int, world: int) -> list[int]:
    return [p for p in range(n_parts) if p % world == rank]


def part_path(unit_dir: Path, p: int) -> Path:
    return unit_dir / f"part_{p:06d}.json"


def _num(v: float) -> float | None:
    return None if v is None or (isinstance(v, float) and math.isnan(v)) else v


def row_to_json(r: SampleRow, thresholds: Sequence[float] = THRESHOLDS) -> dict[str, Any]:
    g = r.grasps if r.grasps is not None else np.zeros((0, 5))
    return {"id": r.id, "index": r.index, "success": [bool(r.success[t]) for t in thresholds],
            "best_iou": r.best_iou, "best_iou_any": r.best_iou_any, "angle_error_deg": r.angle_error_deg,
            "width_error_px": r.width_error_px, "reason": r.reason, "scores": list(r.scores),
            "latency_ms": r.latency_ms, "n_gt": r.n_gt, "n_pred": r.n_pred, "best_gt": r.best_gt,
            "best_pred": r.best_pred, "object_id": r.object_id, "grasps": np.asarray(g).tolist()}


def row_from_json(d: dict[str, Any], thresholds: Sequence[float] = THRESHOLDS) -> SampleRow:
    return SampleRow(
        id=d["id"], index=int(d["index"]), success=dict(zip(thresholds, d["success"], strict=True)),
        best_iou=float(d["best_iou"]), best_iou_any=float(d["best_iou_any"]),
        angle_error_deg=float(d["angle_error_deg"]), width_error_px=float(d["width_error_px"]),
        reason=d["reason"], scores=[float(s) for s in d["scores"]], latency_ms=float(d["latency_ms"]),
        n_gt=int(d["n_gt"]), n_pred=int(d["n_pred"]), best_gt=int(d["best_gt"]),
        best_pred=int(d["best_pred"]), object_id=d["object_id"],
        grasps=np.asarray(d["grasps"], dtype=np.float64).reshape(-1, 5))


@dataclass(slots=True)
class Part:
    p: int
    indices: list[int]
    rows: list[SampleRow]
    skipped: list[dict[str, Any]]
    timing_s: dict[str, float]
    meta: dict[str, Any]


def write_part(unit_dir: Path, key: str, part: Part) -> Path:
    """One part, atomically; the file is trusted only once renamed into place."""
    global _written
    unit_dir.mkdir(parents=True, exist_ok=True)
    doc = {"version": PART_VERSION, "key": key, "part": part.p, "indices": part.indices,
           "rows": [row_to_json(r) for r in part.rows], "skipped": part.skipped,
           "timing_s": part.timing_s, "meta": part.meta}
    text = json.dumps(doc, separators=(",", ":"))  # NaN allowed: json reads it back
    path = part_path(unit_dir, part.p)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    with open(tmp, "w") as fh:
        fh.write(text)
        fh.flush()
        os.fsync(fh.fileno())
    if _kill_now():
        os.kill(os.getpid(), signal.SIGKILL)  # as a killed rank: a tmp file, no part
    os.replace(tmp, path)
    _written += 1
    return path


def read_part(unit_dir: Path, key: str, p: int, indices: Sequence[int]) -> Part | None:
    """Part ``p`` if a complete one for this key and these samples is on disk, else None."""
    path = part_path(unit_dir, p)
    try:
        doc = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    if (doc.get("version") != PART_VERSION or doc.get("key") != key or doc.get("part") != p
            or doc.get("indices") != list(indices)):
        return None
    try:
        rows = [row_from_json(d) for d in doc["rows"]]
    except (KeyError, TypeError, ValueError):
        return None
    return Part(p, list(indices), rows, list(doc.get("skipped", [])), dict(doc.get("timing_s", {})),
                dict(doc.get("meta", {})))


def remove_temps(unit_dir: Path) -> int:
    """Drop tmp files dead writers left (never trusted; this only tidies). Call only when no
    process of the run is still writing."""
    n = 0
    if unit_dir.is_dir():
        for t in unit_dir.glob(".part_*.tmp"):
            t.unlink(missing_ok=True)
            n += 1
    return n
