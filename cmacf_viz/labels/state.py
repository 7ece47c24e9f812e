"""A sample's editable label state and the pure edit operations on it.

A state is a list of rows ``(origin, grasp)``: ``origin`` is the index of the entry in the
*base* label file the row came from (``None`` for a row added in the editor). Keeping the origin
is what lets a write touch only the lines of changed entries (see :func:`changes_against`).
Rows that came from the file stay in file order; added rows follow them, the order the label
codec appends in. Every operation returns a new state and never mutates its input; a bad
operation raises :class:`EditRejected` before anything is written.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
import numpy.typing as npt

from cmacf_viz.core.grasp import GRASP_FIELDS, wrap_angle

MAX_COORD = 1e6  # pixels; anything beyond is a typo, not a label


class EditRejected(ValueError):
    """An edit that would produce an invalid label; nothing was journaled or written."""


@dataclass(frozen=True, slots=True)
class Row:
    origin: int | None
    grasp: tuple[float, float, float, float, float]
    source: str = ""  # e.g. "pred:cmacf@0.93" for an accepted prediction

    def array(self) -> npt.NDArray[np.float64]:
        return np.array(self.grasp, dtype=np.float64)


@dataclass(frozen=True, slots=True)
class SampleState:
    rows: tuple[Row, ...] = ()
    reviewed: bool = False
    flagged: bool = False
    comment: str = ""
    meta: dict[str, Any] = field(default_factory=dict)

    # -- views ------------------------------------------------------------------------------
    def grasps(self) -> npt.NDArray[np.float64]:
        if not self.rows:
            return np.zeros((0, 5))
        return np.array([r.grasp for r in self.rows], dtype=np.float64)

    def __len__(self) -> int:
        return len(self.rows)

    def same_as(self, other: SampleState) -> bool:
        """Equal content (NaN rows equal NaN rows, unlike ``==`` on floats)."""
        return self.fingerprint() == other.fingerprint()

    def fingerprint(self) -> str:
        return json.dumps(self.to_json(), sort_keys=True, default=str).replace("NaN", "null")

    # -- (de)serialisation for the journal ----------------------------------------------------
    def to_json(self) -> dict[str, Any]:
        d: dict[str, Any] = {
            "rows": [[r.origin, list(r.grasp)] + ([r.source] if r.source else []) for r in self.rows],
            "reviewed": self.reviewed,
            "flagged": self.flagged,
            "comment": self.comment,
        }
        if self.meta:
            d["meta"] = self.meta
        return d

    @classmethod
    def from_json(cls, d: dict[str, Any]) -> SampleState:
        rows = []
        for item in d.get("rows", []):
            origin = None if item[0] is None else int(item[0])
            g = tuple(math.nan if v is None else float(v) for v in item[1])
            if len(g) != 5:
                raise ValueError(f"row needs 5 grasp fields, got {len(g)}")
            rows.append(Row(origin, g, str(item[2]) if len(item) > 2 else ""))  # type: ignore[arg-type]
        return cls(
            rows=tuple(rows),
            reviewed=bool(d.get("reviewed", False)),
            flagged=bool(d.get("flagged", False)),
            comment=str(d.get("comment", "")),
            meta=dict(d.get("meta", {})),
        )

    @classmethod
    def from_grasps(cls, grasps: npt.ArrayLike) -> SampleState:
        """The state of an untouched file: one row per entry, origin = entry index."""
        g = np.asarray(grasps, dtype=np.float64).reshape(-1, 5)
        return cls(rows=tuple(Row(i, _tuple(row)) for i, row in enumerate(g)))


def _tuple(g: npt.ArrayLike) -> tuple[float, float, float, float, float]:
    a = np.asarray(g, dtype=np.float64).reshape(-1)
    if a.shape != (5,):
        raise EditRejected(f"a grasp has 5 fields {GRASP_FIELDS}, got {a.shape[0]}")
    return (float(a[0]), float(a[1]), float(a[2]), float(a[3]), float(a[4]))


def same_grasp(a: tuple[float, ...], b: tuple[float, ...]) -> bool:
    """Bitwise-equal values (NaN equals NaN): an entry counts as touched only if a value changed."""
    return all((x == y) or (math.isnan(x) and math.isnan(y)) for x, y in zip(a, b, strict=True))


def check_grasp(g: npt.ArrayLike) -> tuple[float, float, float, float, float]:
    """Validate a grasp an edit wants to store; returns it with the angle wrapped."""
    t = _tuple(g)
    if not all(math.isfinite(v) for v in t):
        raise EditRejected(f"grasp has non-finite values: {t}")
    x, y, a, o, j = t
    if abs(x) > MAX_COORD or abs(y) > MAX_COORD or o > MAX_COORD or j > MAX_COORD:
        raise EditRejected(f"grasp is far outside any image: {t}")
    if o <= 0 or j <= 0:
        raise EditRejected(f"opening and jaw size must be positive, got opening={o}, jaw={j}")
    return (x, y, float(wrap_angle(a)), o, j)


# -- operations ------------------------------------------------------------------------------
def _index(state: SampleState, index: Any) -> int:
    if isinstance(index, bool) or not isinstance(index, int | np.integer):
        raise EditRejected(f"row index must be an integer, got {index!r}")
    if not 0 <= int(index) < len(state.rows):
        raise EditRejected(f"no row {index} (sample has {len(state.rows)})")
    return int(index)


def op_set(state: SampleState, index: int, fields: dict[str, float]) -> SampleState:
    """Change some of ``x, y, angle, opening, jaw`` of one row (move, rotate, resize)."""
    i = _index(state, index)
    if not fields:
        raise EditRejected("set needs at least one field")
    unknown = set(fields) - set(GRASP_FIELDS)
    if unknown:
        raise EditRejected(f"unknown grasp fields {sorted(unknown)}; known: {GRASP_FIELDS}")
    g = list(state.rows[i].grasp)
    for k, v in fields.items():
        try:
            g[GRASP_FIELDS.index(k)] = float(v)
        except (TypeError, ValueError) as exc:
            raise EditRejected(f"field {k}={v!r} is not a number") from exc
    rows = list(state.rows)
    rows[i] = replace(rows[i], grasp=check_grasp(g))
    return replace(state, rows=tuple(rows))


def op_replace(state: SampleState, index: int, grasp: npt.ArrayLike) -> SampleState:
    i = _index(state, index)
    rows = list(state.rows)
    rows[i] = replace(rows[i], grasp=check_grasp(grasp))
    return replace(state, rows=tuple(rows))


def op_add(state: SampleState, grasp: npt.ArrayLike, source: str = "") -> SampleState:
    return replace(state, rows=(*state.rows, Row(None, check_grasp(grasp), source)))


def op_delete(state: SampleState, index: int) -> SampleState:
    i = _index(state, index)
    return replace(state, rows=state.rows[:i] + state.rows[i + 1 :])


def op_duplicate(state: SampleState, index: int, offset: tuple[float, float] = (5.0, 5.0)) -> SampleState:
    i = _index(state, index)
    g = list(state.rows[i].grasp)
    g[0] += float(offset[0])
    g[1] += float(offset[1])
    return op_add(state, g, source=f"dup:{i}")


def _indices(state: SampleState, indices: Any) -> list[int]:
    """The distinct rows a group op names (a jaw group: see :mod:`cmacf_viz.core.jawgroups`)."""
    if isinstance(indices, str | bytes) or not hasattr(indices, "__iter__"):
        raise EditRejected(f"a group op needs a list of row indices, got {indices!r}")
    out = [_index(state, i) for i in indices]
    if not out:
        raise EditRejected("a group op needs at least one row")
    if len(set(out)) != len(out):
        raise EditRejected(f"row indices repeat: {out}")
    return out


def op_set_group(state: SampleState, indices: Any, fields: dict[str, float],
                 jaw_scale: float | None = None) -> SampleState:
    """Move, turn or resize a jaw group: set the shared ``x, y, angle, opening`` fields of every
    row in ``indices`` and multiply each row's jaw by ``jaw_scale`` (their ratios stay).

    One op, so one journal record, one write and one undo step for the whole group."""
    rows_i = _indices(state, indices)
    fields = dict(fields or {})
    if "jaw" in fields:
        raise EditRejected("a group keeps one jaw per row: use jaw_scale, or set one row")
    unknown = set(fields) - set(GRASP_FIELDS)
    if unknown:
        raise EditRejected(f"unknown grasp fields {sorted(unknown)}; known: {GRASP_FIELDS}")
    if not fields and jaw_scale is None:
        raise EditRejected("set_group needs fields or jaw_scale")
    try:
        vals = {k: float(v) for k, v in fields.items()}
        scale = None if jaw_scale is None else float(jaw_scale)
    except (TypeError, ValueError) as exc:
        raise EditRejected(f"set_group values must be numbers: {exc}") from exc
    if scale is not None and not (math.isfinite(scale) and scale > 0):
        raise EditRejected(f"jaw_scale must be a positive number, got {jaw_scale!r}")
    rows = list(state.rows)
    for i in rows_i:
        g = list(rows[i].grasp)
        for k, v in vals.items():
            g[GRASP_FIELDS.index(k)] = v
        if scale is not None:
            g[4] = g[4] * scale
        rows[i] = replace(rows[i], grasp=check_grasp(g))
    return replace(state, rows=tuple(rows))


def op_delete_group(state: SampleState, indices: Any) -> SampleState:
    """Delete every row of a jaw group in one op."""
    drop = set(_indices(state, indices))
    return replace(state, rows=tuple(r for k, r in enumerate(state.rows) if k not in drop))


def op_review(state: SampleState, reviewed: bool | None = None, flagged: bool | None = None,
              comment: str | None = None) -> SampleState:
    if comment is not None and not isinstance(comment, str):
        raise EditRejected("comment must be text")
    if comment is not None and len(comment) > 10_000:
        raise EditRejected("comment longer than 10,000 characters")
    return replace(
        state,
        reviewed=state.reviewed if reviewed is None else bool(reviewed),
        flagged=state.flagged if flagged is None else bool(flagged),
        comment=state.comment if comment is None else comment,
    )


def apply_op(state: SampleState, op: dict[str, Any]) -> SampleState:
    """Apply one journal op dict (``{"kind": ..., ...}``) to ``state``."""
    if not isinstance(op, dict):
        raise EditRejected(f"an op is a dict, got {type(op).__name__}")
    kind = op.get("kind")
    try:
        if kind == "set":
            return op_set(state, op["index"], dict(op["fields"]))
        if kind == "replace":
            return op_replace(state, op["index"], op["grasp"])
        if kind == "add":
            return op_add(state, op["grasp"], str(op.get("source", "")))
        if kind == "accept":
            src = f"pred:{op.get('model', '?')}"
            if op.get("score") is not None:
                src += f"@{float(op['score']):.3f}"
            return op_add(state, op["grasp"], src)
        if kind == "delete":
            return op_delete(state, op["index"])
        if kind == "set_group":
            return op_set_group(state, op["indices"], dict(op.get("fields") or {}), op.get("jaw_scale"))
        if kind == "delete_group":
            return op_delete_group(state, op["indices"])
        if kind == "duplicate":
            return op_duplicate(state, op["index"], tuple(op.get("offset", (5.0, 5.0))))  # type: ignore[arg-type]
        if kind == "review":
            return op_review(state, op.get("reviewed"), op.get("flagged"), op.get("comment"))
    except KeyError as exc:
        raise EditRejected(f"op {kind!r} is missing {exc}") from exc
    except (TypeError, ValueError) as exc:
        if isinstance(exc, EditRejected):
            raise
        raise EditRejected(f"bad {kind!r} op: {exc}") from exc
    raise EditRejected(f"unknown op kind {kind!r}")


@dataclass(frozen=True, slots=True)
class Changes:
    """What a label file write must do relative to the base file."""

    replace: dict[int, npt.NDArray[np.float64]]
    delete: set[int]
    append: list[npt.NDArray[np.float64]]

    @property
    def empty(self) -> bool:
        return not (self.replace or self.delete or self.append)


def changes_against(base: SampleState, state: SampleState) -> Changes:
    """Entry-level changes turning the base file's rows into ``state``'s rows."""
    base_by_origin = {r.origin: r for r in base.rows if r.origin is not None}  # a file's rows all have one
    kept: dict[int, Row] = {}
    append = []
    for r in state.rows:
        if r.origin is None:
            append.append(r.array())
        else:
            kept[r.origin] = r
    rep = {
        o: r.array()
        for o, r in kept.items()
        if o in base_by_origin and not same_grasp(r.grasp, base_by_origin[o].grasp)
    }
    delete = {o for o in base_by_origin if o not in kept}
    return Changes(rep, delete, append)
