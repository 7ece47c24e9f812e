"""The samples/triage table: every sample of the dataset, one set of columns per model instance,
built from evaluation results as numpy arrays (no per-row Python objects), and the saved
:class:`~cmacf_viz.labels.triage.View` applied to it with masks and one sort.

Sources: a results folder (``per_sample.parquet`` via :mod:`cmacf_viz.results`), the app's own
dataset evaluation or ``per_sample.csv`` files (:class:`~cmacf_viz.labels.triage.EvalRow`).
The semantics of views, worst-first, disagreement and label suspects are those of
:mod:`cmacf_viz.labels.triage` (``apply_view`` on the same rows gives the same ids in the same
order; tested), vectorised so that 55,000 samples take well under a second.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from cmacf_viz.app.table import Column, TableModel, fmt_float, fmt_int
from cmacf_viz.core.metric import reason_text
from cmacf_viz.labels import triage

SUSPECT_KINDS = ("confident-miss", "gt-unreached", "lint")


@dataclass(slots=True)
class ModelColumns:
    """One model instance's verdicts aligned to the dataset: arrays of length ``n_samples``
    (``has`` says which samples have a result). ``stale`` holds why a sample's result may be
    out of date ("" when it is not); ``top1`` the best stored grasp (NaN when none)."""

    label: str
    has: npt.NDArray[np.bool_]
    success: npt.NDArray[np.bool_]
    best_iou: npt.NDArray[np.float64]
    dtheta: npt.NDArray[np.float64]
    reason: npt.NDArray[np.str_]
    top_score: npt.NDArray[np.float64]
    n_gt: npt.NDArray[np.float64]
    stale: npt.NDArray[np.str_]
    top1: npt.NDArray[np.float64] | None = None
    source: str = ""

    @classmethod
    def empty(cls, label: str, n: int, source: str = "") -> ModelColumns:
        return cls(label, np.zeros(n, bool), np.zeros(n, bool), np.full(n, np.nan), np.full(n, np.nan),
                   np.full(n, "", dtype="<U16"), np.full(n, np.nan), np.full(n, np.nan),
                   np.full(n, "", dtype="<U32"), None, source)


def columns_from_rows(rows: Iterable[triage.EvalRow], ids: Sequence[str], source: str = "") -> list[ModelColumns]:
    """EvalRows (the app's evaluation, ``per_sample.csv``) -> one :class:`ModelColumns` per model.
    Rows whose id is not in ``ids`` are ignored."""
    pos = {s: i for i, s in enumerate(ids)}
    out: dict[str, ModelColumns] = {}
    for r in rows:
        i = pos.get(r.id)
        if i is None:
            continue
        m = out.get(r.model)
        if m is None:
            m = out[r.model] = ModelColumns.empty(r.model, len(ids), source)
        m.has[i], m.success[i], m.best_iou[i], m.dtheta[i] = True, r.success, r.best_iou, r.angle_error_deg
        m.reason[i], m.top_score[i], m.n_gt[i] = r.reason, r.top_score, r.n_gt
    return list(out.values())


def _max_over(models: Sequence[ModelColumns], values: Sequence[npt.NDArray[np.float64]],
              n: int) -> npt.NDArray[np.float64]:
    """Per sample, the largest of ``values`` (one array per model) over the models that have a
    result: a non-finite value counts as -1, a sample no model has is -inf (-1 with no models)."""
    if not models:
        return np.full(n, -1.0)
    v = [np.where(m.has, np.where(np.isfinite(x), x, -1.0), -np.inf) for m, x in zip(models, values, strict=True)]
    return np.max(np.stack(v, 1), axis=1, initial=-np.inf)


def _view_of(sid: str, obj: str) -> str:
    """The view part of an id that contains its object id (Jacquard ``<view>_<hash>``)."""
    if obj and obj in sid:
        return sid.replace(obj, "", 1).strip("_-/ ")
    return ""


@dataclass(slots=True)
class TriageTable:
    """The table plus the per-sample arrays the views need (see the module docstring)."""

    table: TableModel
    models: list[ModelColumns]
    has_any: npt.NDArray[np.bool_]
    frac_ok: npt.NDArray[np.float64]
    best: npt.NDArray[np.float64]
    min_angle: npt.NDArray[np.float64]
    max_angle: npt.NDArray[np.float64]
    max_score: npt.NDArray[np.float64]
    disagreement: npt.NDArray[np.float64]
    disagrees: npt.NDArray[np.bool_]
    suspect: dict[str, npt.NDArray[np.bool_]] = field(default_factory=dict)
    flagged: npt.NDArray[np.bool_] | None = None

    @property
    def labels(self) -> list[str]:
        return [m.label for m in self.models]

    def model(self, label: str) -> ModelColumns:
        return next(m for m in self.models if m.label == label)

    # -- building ------------------------------------------------------------------------------
    @classmethod
    def build(cls, ids: Sequence[str], models: Sequence[ModelColumns], *,
              object_ids: Sequence[str | None] | None = None, splits: Mapping[str, Iterable[int]] | None = None,
              lint: Mapping[str, Sequence[object]] | None = None, flagged: Iterable[str] = (),
              confident: float = 0.8, agree_iou: float = 0.25, near_iou: float = 0.05,
              min_models: int = 2) -> TriageTable:
        n = len(ids)
        ids_arr = np.asarray(list(ids), dtype=str)
        objs = np.asarray(["" if o is None else str(o) for o in (object_ids or [None] * n)], dtype=str)
        cols = [Column("index", "#", np.arange(n, dtype=np.float64), fmt_int),
                Column("id", "id", ids_arr), Column("object", "object", objs),
                Column("view", "view", np.asarray([_view_of(s, o) for s, o in zip(ids_arr.tolist(), objs.tolist(),
                                                                                   strict=True)], dtype=str))]
        if splits:
            sp = np.full(n, "", dtype="<U16")
            for name, idx in splits.items():
                sp[np.asarray(list(idx), dtype=np.int64)] = name
            cols.append(Column("split", "split", sp))
        k = len(models)
        has = np.stack([m.has for m in models], 1) if k else np.zeros((n, 0), bool)
        ok = np.stack([m.success & m.has for m in models], 1) if k else np.zeros((n, 0), bool)
        iou = np.stack([np.where(m.has, np.nan_to_num(m.best_iou, nan=0.0), np.nan) for m in models], 1) \
            if k else np.zeros((n, 0))
        n_with = has.sum(1)
        frac = np.where(n_with > 0, ok.sum(1) / np.maximum(n_with, 1), 0.0)
        best = np.nanmax(np.where(has, iou, -np.inf), axis=1, initial=-np.inf) if k else np.zeros(n)
        best = np.where(n_with > 0, best, 0.0)
        ang = [np.where(m.has, np.where(np.isfinite(m.dtheta), m.dtheta, 90.0), np.inf) for m in models]
        min_ang = np.min(np.stack(ang, 1), axis=1, initial=np.inf) if k else np.full(n, 90.0)
        min_ang = np.where(np.isfinite(min_ang), min_ang, 90.0)
        max_ang = _max_over(models, [m.dtheta for m in models], n)
        max_score = _max_over(models, [m.top_score for m in models], n)
        worst_iou = np.nanmin(np.where(has, iou, np.inf), axis=1, initial=np.inf) if k else np.zeros(n)
        spread = np.where(n_with > 0, best - np.where(np.isfinite(worst_iou), worst_iou, 0.0), 0.0)
        dis = np.where(n_with >= 2, 2 * np.minimum(frac, 1 - frac) + 0.1 * spread, 0.0)
        fails_any = (has & ~ok).any(1)
        disagrees = ok.any(1) & fails_any
        has_any = n_with > 0

        for m in models:
            key = m.label
            cols += [Column(f"iou:{key}", f"IoU {key}", np.where(m.has, m.best_iou, np.nan), fmt_float(2)),
                     Column(f"dtheta:{key}", f"Δθ {key}", np.where(m.has, m.dtheta, np.nan), fmt_float(0, "°")),
                     Column(f"reason:{key}", f"reason {key}", np.where(m.has, m.reason, ""), _fmt_reason),
                     Column(f"pass:{key}", f"pass {key}", np.where(m.has, m.success.astype(float), np.nan),
                            _fmt_pass),
                     Column(f"score:{key}", f"score {key}", np.where(m.has, m.top_score, np.nan), fmt_float(2))]
        self = cls(TableModel(ids_arr, cols), list(models), has_any, frac, best, min_ang, max_ang, max_score,
                   dis, disagrees)
        self.suspect = self._suspects(ids_arr, lint or {}, confident, agree_iou, near_iou, min_models)
        flagged_set = set(flagged)
        self.flagged = np.isin(ids_arr, np.asarray(sorted(flagged_set), dtype=str)) if flagged_set \
            else np.zeros(n, bool)
        sus_text = np.full(n, "", dtype=object)
        for kind in SUSPECT_KINDS:
            hit = self.suspect[kind]
            sus_text[hit] = np.where(sus_text[hit] == "", kind, sus_text[hit] + ", " + kind)
        stale = np.full(n, "", dtype=object)
        for m in models:
            s = m.has & (m.stale != "")
            if s.any():
                tag = np.char.add(f"{m.label}: ", m.stale[s].astype(str)).astype(object)
                stale[s] = np.where(stale[s] == "", tag, stale[s] + "; " + tag)
        self.table.add(Column("best", "best IoU (any model)", np.where(has_any, best, np.nan), fmt_float(2)))
        self.table.add(Column("n_ok", "models passing", np.where(has_any, ok.sum(1), np.nan), fmt_int))
        self.table.add(Column("disagreement", "disagreement", np.where(has_any, dis, np.nan), fmt_float(2)))
        self.table.add(Column("suspect", "label suspect", sus_text.astype(str)))
        self.table.add(Column("stale", "stale", stale.astype(str)))
        return self

    def _suspects(self, ids: npt.NDArray[np.str_], lint: Mapping[str, Sequence[object]], confident: float,
                  agree_iou: float, near_iou: float, min_models: int) -> dict[str, npt.NDArray[np.bool_]]:
        """:func:`triage.label_suspects`, vectorised; the top-1 agreement check runs only on the
        candidates (samples where enough models fail confidently)."""
        n = len(ids)
        k = len(self.models)
        out = {kind: np.zeros(n, bool) for kind in SUSPECT_KINDS}
        if k:
            conf = np.stack([m.has & ~m.success & (m.reason != "no_gt") & np.isfinite(m.top_score)
                             & (m.top_score >= confident) for m in self.models], 1)
            need = min(min_models, k)
            cand = np.flatnonzero(conf.sum(1) >= max(need, 1))
            if len(cand) and all(m.top1 is not None for m in self.models):
                cand = cand[self._agree(cand, conf[cand], agree_iou)]
            out["confident-miss"][cand] = True
            has_gt = np.stack([m.has & (m.reason != "no_gt") & (m.n_gt != 0) for m in self.models], 1)
            near = np.stack([np.nan_to_num(m.best_iou, nan=0.0) >= near_iou for m in self.models], 1)
            out["gt-unreached"] = has_gt.any(1) & ~(has_gt & near).any(1)
        if lint:
            bad = [s for s, f in lint.items() if f]
            out["lint"] = np.isin(ids, np.asarray(bad, dtype=str)) if bad else out["lint"]
        return out

    def _agree(self, cand: npt.NDArray[np.int64], conf: npt.NDArray[np.bool_],
               agree_iou: float) -> npt.NDArray[np.bool_]:
        """For each candidate sample: do the top-1 grasps of its confidently failing models
        overlap pairwise (IoU > ``agree_iou``)? One batched IoU per pair of models."""
        from cmacf_viz.core.iou import RectSet, pair_ious

        tops = [m.top1[cand] for m in self.models]  # type: ignore[index]
        fin = np.stack([np.isfinite(t).all(1) for t in tops], 1) & conf
        ok = np.ones(len(cand), bool)
        k = len(self.models)
        for a in range(k):
            for b in range(a + 1, k):
                sel = np.flatnonzero(fin[:, a] & fin[:, b])
                if len(sel):
                    r = np.arange(len(sel))
                    iou = pair_ious(RectSet.of(tops[a][sel]), RectSet.of(tops[b][sel]), r, r)
                    ok[sel] &= iou > agree_iou
        n_fin = fin.sum(1)
        return ok & ((n_fin >= 2) | (n_fin == conf.sum(1)))

    def suspects(self) -> list[triage.Suspect]:
        """The suspects as :class:`triage.Suspect` (for code that wants the list)."""
        out = []
        for kind in SUSPECT_KINDS:
            for i in np.flatnonzero(self.suspect[kind]):
                out.append(triage.Suspect(str(self.table.ids[i]), kind, kind))
        return out

    # -- views ---------------------------------------------------------------------------------
    def mask(self, view: triage.View, *, results_only: bool = True) -> npt.NDArray[np.bool_]:
        """The rows ``view`` selects (as :func:`triage.apply_view`, plus the table's own
        filters: object, stale)."""
        n = len(self.table)
        keep = self.has_any.copy() if results_only else np.ones(n, bool)
        if view.model:
            if view.model not in self.labels:
                return np.zeros(n, bool)
            chosen = [self.model(view.model)]
            keep &= chosen[0].has
        else:
            chosen = self.models
        if view.reasons:
            want = np.asarray(list(view.reasons), dtype=str)
            keep &= np.any(np.stack([m.has & np.isin(m.reason, want) for m in chosen], 1), axis=1) if chosen \
                else False
        if view.failures_only and chosen:
            keep &= np.any(np.stack([m.has & ~m.success for m in chosen], 1), axis=1)
        if view.disagreement_only:
            keep &= self.disagrees
        if view.suspects:
            keep &= np.any(np.stack([self.suspect.get(k, np.zeros(n, bool)) for k in view.suspects], 1), axis=1)
        if view.flagged_only and self.flagged is not None:
            keep &= self.flagged
        obj = getattr(view, "object_id", "")
        if obj:
            exact = self.table.equals("object", obj)
            keep &= exact if exact.any() else self.table.contains("object", obj)
        if getattr(view, "stale_only", False):
            keep &= self.table.column("stale").values != ""
        return keep

    def sort_rows(self, view: triage.View) -> npt.NDArray[np.int64]:
        """Every row in ``view``'s order (a column sort when ``view.column`` is set)."""
        col = getattr(view, "column", "")
        if col:
            return self.table.sorted_rows(col, getattr(view, "descending", False))
        n = len(self.table)
        pos = np.arange(n)
        if view.sort == "worst":
            return np.lexsort((pos, -self.min_angle, self.best, self.frac_ok)).astype(np.int64)
        if view.sort == "disagreement":
            return np.lexsort((pos, -self.disagreement)).astype(np.int64)
        if view.sort == "angle_error":
            return np.lexsort((pos, -self.max_angle)).astype(np.int64)
        if view.sort == "score":
            return np.lexsort((pos, -self.max_score)).astype(np.int64)
        return pos.astype(np.int64)

    def order(self, view: triage.View, *, results_only: bool = True) -> npt.NDArray[np.int64]:
        rows = self.sort_rows(view)
        m = self.mask(view, results_only=results_only)
        return rows[m[rows]]

    def ids_of(self, rows: npt.NDArray[np.int64]) -> list[str]:
        return self.table.ids[rows].tolist()

    def describe(self, row: int) -> str:
        """One line per sample: each model's verdict (the words of the metrics table)."""
        bits = []
        for m in self.models:
            if m.has[row]:
                mark = "✓" if m.success[row] else "✗"
                ang = "–" if not math.isfinite(m.dtheta[row]) else f"{m.dtheta[row]:.0f}°"
                bits.append(f"{m.label} {mark} {reason_text(m.reason[row])} {m.best_iou[row]:.2f} Δθ {ang}")
        return " · ".join(bits)


def _fmt_reason(v: object) -> str:
    """Reason codes stay the values (filters, sorting); rows show their words (REASON_TEXT)."""
    return reason_text(str(v)) if v else ""


def _fmt_pass(v: object) -> str:
    x = float(v)  # type: ignore[arg-type]
    return "–" if not math.isfinite(x) else ("✓" if x else "✗")
