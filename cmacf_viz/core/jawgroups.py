"""Jaw groups: the lines of a label file that are one grasp tried with several jaw sizes.

Jacquard writes each grasp once per jaw (plate) size it was simulated with: the same
``x;y;theta;opening`` on consecutive lines and jaws of about 1, 2, 3, 4 and 6 times ~13 px
(in the shared real samples: 1,607 lines form 425 groups of 1-5 lines, every group contiguous,
no two groups closer than the printed precision). A person reads and edits such a group as ONE
grasp with N jaws, so the viewer draws one outline per group and the editor moves, turns and
deletes every line of it together.

Two rows are in one group when ``x, y, angle, opening`` agree after rounding to the file's
printed precision (:data:`PRECISION`: Jacquard prints x, y with 5 decimals, theta and opening
with 4). Values read from the same printed text are bit-identical, so rounding never splits a
real group; rows written by a group edit get identical values and stay together. Invalid (NaN
or non-positive) rows are never grouped: each is a group of its own, so it stays selectable
and fixable by itself. Pure numpy.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

#: Decimals of ``(x, y, angle in degrees, opening)`` a format prints (see data/labelwrite.py).
PRECISION: dict[str, tuple[int, int, int, int]] = {
    "jacquard": (5, 5, 4, 4),
    "frames": (3, 3, 4, 3),
    # Cornell stores corners (3 decimals): centre, angle and opening are derived, so coarser.
    "cornell": (2, 2, 2, 2),
}


@dataclass(frozen=True, slots=True)
class JawGroups:
    """A partition of ``N`` grasp rows into groups.

    ``members[k]`` are the row indices of group ``k`` in file order; groups are ordered by
    their first row. ``group_of[i]`` is the group of row ``i``.
    """

    members: tuple[npt.NDArray[np.int64], ...]
    group_of: npt.NDArray[np.int64]

    def __len__(self) -> int:
        return len(self.members)

    def of(self, row: int) -> npt.NDArray[np.int64]:
        """The rows in the group of ``row`` (``row`` included)."""
        return self.members[int(self.group_of[row])]

    @property
    def sizes(self) -> npt.NDArray[np.int64]:
        return np.array([len(m) for m in self.members], dtype=np.int64)

    def first_rows(self) -> npt.NDArray[np.int64]:
        return np.array([int(m[0]) for m in self.members], dtype=np.int64)


def group_keys(grasps: npt.ArrayLike, precision: tuple[int, int, int, int] = PRECISION["jacquard"]
               ) -> npt.NDArray[np.float64]:
    """``(N, 4)`` keys: ``x, y, angle (deg), opening`` rounded to ``precision`` decimals."""
    g = np.asarray(grasps, dtype=np.float64).reshape(-1, 5)
    vals = np.column_stack([g[:, 0], g[:, 1], np.degrees(g[:, 2]), g[:, 3]])
    scale = 10.0 ** np.asarray(precision, dtype=np.float64)
    return np.round(vals * scale)


def jaw_groups(grasps: npt.ArrayLike, precision: tuple[int, int, int, int] | str = "jacquard") -> JawGroups:
    """Group ``(N, 5)`` grasps (our convention) that differ only in jaw size."""
    if isinstance(precision, str):
        precision = PRECISION.get(precision, PRECISION["jacquard"])
    g = np.asarray(grasps, dtype=np.float64).reshape(-1, 5)
    n = len(g)
    if n == 0:
        return JawGroups((), np.zeros(0, dtype=np.int64))
    ok = np.all(np.isfinite(g), axis=1) & (g[:, 3] > 0) & (g[:, 4] > 0)
    keys = group_keys(g, precision)
    # Invalid rows get a unique key of their own (their row number in an extra column).
    tag = np.where(ok, -1.0, np.arange(n, dtype=np.float64))
    keys = np.column_stack([np.where(ok[:, None], keys, 0.0), tag])
    _, first, inverse = np.unique(keys, axis=0, return_index=True, return_inverse=True)
    inverse = inverse.reshape(-1)
    # Renumber the groups by their first row, so group order follows the file.
    order = np.argsort(first, kind="stable")
    rank = np.empty_like(order)
    rank[order] = np.arange(len(order))
    group_of = rank[inverse].astype(np.int64)
    members = tuple(np.flatnonzero(group_of == k).astype(np.int64) for k in range(len(order)))
    return JawGroups(members, group_of)


def group_outlines(grasps: npt.ArrayLike, groups: JawGroups, jaw: str = "max") -> npt.NDArray[np.float64]:
    """One ``(5,)`` rectangle per group: its shared centre, angle and opening, with the
    largest (``"max"``, the outline around every jaw of the group) or smallest jaw (``"min"``)."""
    g = np.asarray(grasps, dtype=np.float64).reshape(-1, 5)
    if len(groups) == 0:
        return np.zeros((0, 5), dtype=np.float64)
    pick = np.argmax if jaw == "max" else np.argmin
    rows = []
    for m in groups.members:
        jaws = g[m, 4]
        k = int(pick(np.where(np.isfinite(jaws), jaws, -np.inf if jaw == "max" else np.inf)))
        rows.append(g[m[k]])
    return np.asarray(rows, dtype=np.float64)


def members_of(groups: JawGroups, rows: npt.ArrayLike) -> npt.NDArray[np.int64]:
    """Every row of the groups that contain any of ``rows`` (sorted; negatives ignored)."""
    r = [int(i) for i in np.asarray(rows, dtype=np.int64).reshape(-1) if 0 <= int(i) < len(groups.group_of)]
    if not r:
        return np.zeros(0, dtype=np.int64)
    ks = np.unique(groups.group_of[r])
    return np.sort(np.concatenate([groups.members[int(k)] for k in ks]))


__all__ = ["PRECISION", "JawGroups", "group_keys", "group_outlines", "jaw_groups", "members_of"]
