"""Failure triage over per-sample evaluation rows of several models (pure functions).

Input: one table per model, either ``per_sample.csv`` files (columns ``id``, ``success@T`` per
threshold, ``best_iou``, ``angle_error_deg``, ``reason``, scores …; unknown columns are kept
but not needed) or :class:`~cmacf_viz.pipeline.evaluate.SampleRow`-like objects. Output: ordered
sample ids for the app's queue. "Label suspects" are samples where the labels, not the models,
look wrong: models agree confidently but match no GT, GT no model comes near, lint findings.
Saved views (a named filter + sort) persist as JSON.
"""

from __future__ import annotations

import csv
import json
import math
import re
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from cmacf_viz.core.grasp import as_grasp_array, grasps_to_corners
from cmacf_viz.core.metric import REASON_TEXT
from cmacf_viz.labels.atomic import atomic_write_text

PRIMARY_THRESHOLD = 0.25
FAILURE_REASONS = ("no_prediction", "angle", "iou", "no_gt", "background")
SORTS = ("worst", "index", "disagreement", "angle_error", "score")
_SUCCESS_COL = re.compile(r"^success[@_]?(\d+(?:\.\d+)?)$")


@dataclass(frozen=True, slots=True)
class EvalRow:
    """What triage needs of one model's verdict on one sample."""

    id: str
    model: str
    success: bool
    best_iou: float
    angle_error_deg: float
    reason: str
    top_score: float = math.nan
    n_gt: int = -1
    index: int = -1


def _f(v: Any) -> float:
    try:
        return float(v)
    except (TypeError, ValueError):
        return math.nan


def _first_score(row: Mapping[str, str]) -> float:
    for key in ("top_score", "score", "score_1", "score0", "scores"):
        if row.get(key) not in (None, ""):
            return _f(re.split(r"[;\s|,]+", str(row[key]).strip("[] "))[0])
    return math.nan


def read_per_sample_csv(path: Path, model: str | None = None,
                        threshold: float = PRIMARY_THRESHOLD) -> list[EvalRow]:
    """Read one model's ``per_sample.csv`` (model name: ``model`` column, else the argument,
    else the parent directory's name)."""
    path = Path(path)
    with open(path, newline="", encoding="utf-8") as fh:
        reader = csv.DictReader(fh)
        cols = reader.fieldnames or []
        succ = {float(m.group(1)): c for c in cols if (m := _SUCCESS_COL.match(c))}
        if "id" not in cols:
            raise ValueError(f"{path}: no 'id' column (columns: {cols})")
        col = succ.get(threshold) or (succ[min(succ)] if succ else ("success" if "success" in cols else None))
        out = []
        for k, r in enumerate(reader):
            ok = str(r.get(col, "")).strip().lower() in ("1", "true", "yes") if col else r.get("reason") == "ok"
            out.append(EvalRow(
                id=r["id"], model=r.get("model") or model or path.parent.name, success=ok,
                best_iou=_f(r.get("best_iou")), angle_error_deg=_f(r.get("angle_error_deg")),
                reason=r.get("reason") or ("ok" if ok else "iou"), top_score=_first_score(r),
                n_gt=int(_f(r.get("n_gt"))) if math.isfinite(_f(r.get("n_gt"))) else -1,
                index=int(_f(r.get("index"))) if math.isfinite(_f(r.get("index"))) else k))
        return out


def rows_from_results(model: str, rows: Iterable[Any], threshold: float = PRIMARY_THRESHOLD) -> list[EvalRow]:
    """Adapt evaluation rows in memory (``SampleRow``-like: ``id, success{t: bool}, best_iou,
    angle_error_deg, reason, scores``)."""
    out = []
    for k, r in enumerate(rows):
        succ = r.success
        ok = bool(succ.get(threshold, next(iter(succ.values()), False))) if isinstance(succ, Mapping) else bool(succ)
        scores = list(getattr(r, "scores", []) or [])
        out.append(EvalRow(str(r.id), model, ok, float(r.best_iou), float(r.angle_error_deg), str(r.reason),
                           float(scores[0]) if scores else math.nan, int(getattr(r, "n_gt", -1)),
                           int(getattr(r, "index", k))))
    return out


@dataclass(slots=True)
class Table:
    """Rows by sample id, then by model; ``order`` keeps the dataset order of first sight."""

    rows: dict[str, dict[str, EvalRow]] = field(default_factory=dict)
    order: list[str] = field(default_factory=list)
    models: list[str] = field(default_factory=list)

    @classmethod
    def build(cls, per_model: Iterable[EvalRow]) -> Table:
        t = cls()
        for r in per_model:
            if r.id not in t.rows:
                t.rows[r.id] = {}
                t.order.append(r.id)
            if r.model not in t.models:
                t.models.append(r.model)
            t.rows[r.id][r.model] = r
        return t


def _nan_last(v: float, worst: float) -> float:
    return worst if not math.isfinite(v) else v


def worst_key(rows: Mapping[str, EvalRow]) -> tuple[float, float, float]:
    """Sort key, smallest = worst: fewest successes, lowest best IoU, largest angle error."""
    vals = list(rows.values())
    n_ok = sum(r.success for r in vals)
    best = max((_nan_last(r.best_iou, 0.0) for r in vals), default=0.0)
    ang = min((_nan_last(r.angle_error_deg, 90.0) for r in vals), default=90.0)
    return (n_ok / max(len(vals), 1), best, -ang)


def disagreement(rows: Mapping[str, EvalRow]) -> float:
    """0 when all models agree on success; up to 1 when half succeed and half fail, with
    the spread of best IoU breaking ties."""
    vals = list(rows.values())
    if len(vals) < 2:
        return 0.0
    frac = sum(r.success for r in vals) / len(vals)
    ious = [_nan_last(r.best_iou, 0.0) for r in vals]
    return 2 * min(frac, 1 - frac) + 0.1 * (max(ious) - min(ious))


def disagrees(rows: Mapping[str, EvalRow]) -> bool:
    """One model right, another wrong."""
    ok = {r.success for r in rows.values()}
    return len(ok) == 2


@dataclass(frozen=True, slots=True)
class Suspect:
    id: str
    kind: str  # "confident-miss" | "gt-unreached" | "lint"
    message: str


def label_suspects(table: Table, *, lint_by_sample: Mapping[str, Sequence[Any]] | None = None,
                   top_grasps: Mapping[str, Mapping[str, npt.ArrayLike]] | None = None,
                   confident: float = 0.8, agree_iou: float = 0.25, near_iou: float = 0.05,
                   min_models: int = 2) -> list[Suspect]:
    """Samples whose labels look wrong.

    * ``confident-miss``: at least ``min_models`` models fail with top score >= ``confident``
      and, when ``top_grasps[model][id]`` (the top-1 grasp) is given, their top grasps overlap
      each other (IoU > ``agree_iou``): they agree on a grasp the GT does not contain.
    * ``gt-unreached``: the sample has GT, and no model's best IoU reaches ``near_iou``.
    * ``lint``: the sample's label file has lint findings.
    """
    out: list[Suspect] = []
    for sid in table.order:
        rows = table.rows[sid]
        fails = [r for r in rows.values() if not r.success and r.reason != "no_gt"
                 and math.isfinite(r.top_score) and r.top_score >= confident]
        if len(fails) >= min(min_models, len(table.models)) and fails:
            if top_grasps is None or _agree([top_grasps.get(r.model, {}).get(sid) for r in fails], agree_iou):
                names = ", ".join(f"{r.model} ({r.top_score:.2f})" for r in fails)
                out.append(Suspect(sid, "confident-miss", f"confident models agree but match no GT: {names}"))
        has_gt = [r for r in rows.values() if r.reason != "no_gt" and r.n_gt != 0]
        if has_gt and all(_nan_last(r.best_iou, 0.0) < near_iou for r in has_gt):
            out.append(Suspect(sid, "gt-unreached", f"no model comes near any GT (best IoU < {near_iou})"))
    for sid, findings in (lint_by_sample or {}).items():
        if findings:
            kinds = sorted({getattr(f, "kind", None) or f["kind"] for f in findings})
            out.append(Suspect(sid, "lint", f"{len(findings)} lint findings: {', '.join(kinds)}"))
    return out


def _agree(grasps: list[npt.ArrayLike | None], agree_iou: float) -> bool:
    from cmacf_viz.core.iou import iou_matrix

    g = [np.asarray(x, dtype=np.float64).reshape(1, 5) for x in grasps if x is not None]
    if len(g) < 2:
        return len(g) == len(grasps)
    m = iou_matrix(np.concatenate(g), np.concatenate(g), mode="exact")
    return bool(np.all(m > agree_iou))


# -- background false positives ------------------------------------------------------------
def _patch(img: npt.NDArray[Any], x: float, y: float, r: int) -> npt.NDArray[Any]:
    h, w = img.shape[:2]
    xi, yi = int(round(x)), int(round(y))
    return img[max(yi - r, 0):min(yi + r + 1, h), max(xi - r, 0):min(xi + r + 1, w)]


def _rect_union(grasps: npt.NDArray[np.float64], shape: tuple[int, int]) -> npt.NDArray[np.bool_]:
    import cv2

    out = np.zeros(shape, dtype=np.uint8)
    g = grasps[np.isfinite(grasps).all(axis=1)]
    if len(g):
        cv2.fillPoly(out, [np.round(c).astype(np.int32) for c in grasps_to_corners(g)], 1)
    return out.astype(bool)


def background_false_positive(grasp: npt.ArrayLike | None, gt: npt.ArrayLike, *,
                              mask: npt.ArrayLike | None = None, depth: npt.ArrayLike | None = None,
                              radius: int = 2, level: float = 0.25, min_step_m: float = 0.01) -> bool:
    """Whether a prediction's centre lies off every object (a grasp on the table).

    With an object ``mask`` (Jacquard / synth ``sample.meta["mask"]``): no mask pixel within
    ``radius`` of the centre, or the centre outside the image. Else from ``depth`` (metres):
    the objects' level is the median depth inside the GT rectangles, the background's the
    median outside them; the centre (median over its patch) is a background hit when it is
    within ``level`` of the object-to-background step from the background, and the step is at
    least ``min_step_m`` (otherwise depth cannot tell, and the answer is False)."""
    if grasp is None:
        return False
    g = as_grasp_array(grasp)
    if not len(g) or not np.isfinite(g[0]).all():
        return False
    x, y = float(g[0, 0]), float(g[0, 1])
    ref = mask if mask is not None else depth
    if ref is None:
        return False
    h, w = np.asarray(ref).shape[:2]
    if not (0 <= x < w and 0 <= y < h):
        return True
    if mask is not None:
        return not bool(np.any(_patch(np.asarray(mask, dtype=bool), x, y, radius)))
    d = np.asarray(depth, dtype=np.float64)
    on_gt = _rect_union(as_grasp_array(gt), (h, w))
    ok = np.isfinite(d) & (d > 0)
    if not (on_gt & ok).any() or not (~on_gt & ok).any():
        return False
    d_obj, d_bg = float(np.median(d[on_gt & ok])), float(np.median(d[~on_gt & ok]))
    step = d_bg - d_obj  # the camera looks down: the table is farther than the objects
    p = _patch(d, x, y, radius)
    p = p[np.isfinite(p) & (p > 0)]
    if step < min_step_m or not len(p):
        return False
    return bool(float(np.median(p)) >= d_bg - level * step)


def with_background(rows: Iterable[EvalRow], off_object: Mapping[str, bool]) -> list[EvalRow]:
    """Rows whose failure (reason ``iou``) comes with a top prediction off every object get
    the more specific reason ``background`` (``off_object[sample id]``, see
    :func:`background_false_positive`)."""
    from dataclasses import replace

    return [replace(r, reason="background") if (not r.success and r.reason == "iou"
                                                and off_object.get(r.id, False)) else r for r in rows]


# -- views ----------------------------------------------------------------------------------
@dataclass(frozen=True, slots=True)
class View:
    """A named filter + sort. Empty fields mean "no filter"."""

    name: str
    sort: str = "worst"
    reasons: tuple[str, ...] = ()
    model: str | None = None  # reasons apply to this model (None: any model)
    failures_only: bool = False
    disagreement_only: bool = False
    suspects: tuple[str, ...] = ()  # suspect kinds to keep
    flagged_only: bool = False
    # The app's table (app/table_gui.py) on top: a column sort replaces ``sort`` when set.
    column: str = ""  # a table column key: "iou:<model>", "reason:<model>", "object", "best", …
    descending: bool = False
    object_id: str = ""  # exact object id, else a substring of it
    stale_only: bool = False  # only results flagged stale (serve --results)

    def to_json(self) -> dict[str, Any]:
        d = asdict(self)
        d["reasons"], d["suspects"] = list(self.reasons), list(self.suspects)
        return d

    @classmethod
    def from_json(cls, d: Mapping[str, Any]) -> View:
        sort = str(d.get("sort", "worst"))
        if sort not in SORTS:
            raise ValueError(f"view {d.get('name')!r}: unknown sort {sort!r}; choose from {SORTS}")
        return cls(name=str(d["name"]), sort=sort, reasons=tuple(d.get("reasons", ())),
                   model=d.get("model"), failures_only=bool(d.get("failures_only", False)),
                   disagreement_only=bool(d.get("disagreement_only", False)),
                   suspects=tuple(d.get("suspects", ())), flagged_only=bool(d.get("flagged_only", False)),
                   column=str(d.get("column", "") or ""), descending=bool(d.get("descending", False)),
                   object_id=str(d.get("object_id", "") or ""), stale_only=bool(d.get("stale_only", False)))


def apply_view(table: Table, view: View, *, suspects: Sequence[Suspect] = (),
               flagged: Iterable[str] = ()) -> list[str]:
    """The sample ids ``view`` selects, in its order."""
    by_kind: dict[str, set[str]] = {}
    for s in suspects:
        by_kind.setdefault(s.kind, set()).add(s.id)
    flagged = set(flagged)
    ids = []
    for sid in table.order:
        rows = table.rows[sid]
        chosen = [rows[view.model]] if view.model and view.model in rows else list(rows.values())
        if view.model and view.model not in rows:
            continue
        if view.reasons and not any(r.reason in view.reasons for r in chosen):
            continue
        if view.failures_only and all(r.success for r in chosen):
            continue
        if view.disagreement_only and not disagrees(rows):
            continue
        if view.suspects and not any(sid in by_kind.get(k, ()) for k in view.suspects):
            continue
        if view.flagged_only and sid not in flagged:
            continue
        ids.append(sid)
    pos = {sid: k for k, sid in enumerate(table.order)}
    if view.sort == "worst":
        ids.sort(key=lambda s: (*worst_key(table.rows[s]), pos[s]))
    elif view.sort == "disagreement":
        ids.sort(key=lambda s: (-disagreement(table.rows[s]), pos[s]))
    elif view.sort == "angle_error":
        ids.sort(key=lambda s: (-max(_nan_last(r.angle_error_deg, -1.0) for r in table.rows[s].values()), pos[s]))
    elif view.sort == "score":
        ids.sort(key=lambda s: (-max(_nan_last(r.top_score, -1.0) for r in table.rows[s].values()), pos[s]))
    return ids


BUILTIN_VIEWS = (
    View("worst first", sort="worst", failures_only=True),
    View("models disagree", sort="disagreement", disagreement_only=True),
    View("label suspects", sort="worst", suspects=("confident-miss", "gt-unreached", "lint")),
    # Named with the reasons' own words (core.metric.REASON_TEXT), as the viewer and eval say them.
    View(REASON_TEXT["angle"], sort="angle_error", reasons=("angle",)),
    View(REASON_TEXT["no_prediction"], sort="worst", reasons=("no_prediction",)),
    View(REASON_TEXT["iou"], sort="worst", reasons=("iou",)),
    View(REASON_TEXT["background"], sort="score", reasons=("background",)),
)


class SavedViews:
    """Named views in one JSON file, written atomically."""

    def __init__(self, path: Path) -> None:
        self.path = Path(path)
        self.views: dict[str, View] = {}
        if self.path.exists():
            data = json.loads(self.path.read_text(encoding="utf-8"))
            for d in data.get("views", []):
                v = View.from_json(d)
                self.views[v.name] = v

    def save(self, view: View) -> None:
        if not view.name.strip():
            raise ValueError("a saved view needs a name")
        self.views[view.name] = view
        self._write()

    def delete(self, name: str) -> None:
        self.views.pop(name, None)
        self._write()

    def get(self, name: str) -> View:
        return self.views[name]

    def names(self) -> list[str]:
        return sorted(self.views)

    def _write(self) -> None:
        data = {"views": [v.to_json() for v in self.views.values()]}
        atomic_write_text(self.path, json.dumps(data, indent=2) + "\n")
