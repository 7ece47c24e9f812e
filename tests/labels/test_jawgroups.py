"""Jaw groups on the real Jacquard files, and group edits through the LabelStore (journal,
atomic write, undo): every line of a group changes, every other line stays byte-identical."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from labelhelp import JACQUARD_OBJECT

from cmacf_viz.core.jawgroups import group_outlines, jaw_groups, members_of
from cmacf_viz.data.labelfile import LabelFile
from cmacf_viz.labels import handles as hg
from cmacf_viz.labels.history import History
from cmacf_viz.labels.journal import read_records
from cmacf_viz.labels.state import EditRejected, SampleState, apply_op
from cmacf_viz.labels.store import LabelStore
from cmacf_viz.labels.tree import LabelTree

JAC = f"{JACQUARD_OBJECT}/0_{JACQUARD_OBJECT}"


def _string_groups(path: Path) -> list[int]:
    """Group ids straight from the text: lines with the same first four fields."""
    seen: dict[tuple[str, ...], int] = {}
    return [seen.setdefault(tuple(f.strip() for f in line.split(";")[:4]), len(seen))
            for line in path.read_text().splitlines() if line.strip()]


def test_groups_of_every_real_file_match_the_printed_text(jacquard_samples: Path) -> None:
    files = sorted(jacquard_samples.glob("*/*_grasps.txt"))
    assert len(files) == 13
    sizes: dict[int, int] = {}
    for f in files:
        g = LabelFile.read(f).grasps()
        groups = jaw_groups(g)
        assert groups.group_of.tolist() == _string_groups(f), f
        for m in groups.members:
            assert np.all(np.diff(m) == 1), f"{f}: a group is not contiguous"  # true of the real files
            assert np.ptp(g[m, :4], axis=0).max() == 0.0  # shared x, y, angle, opening exactly
            assert len(np.unique(g[m, 4])) == len(m)  # ... and distinct jaws
            sizes[len(m)] = sizes.get(len(m), 0) + 1
    # 1,607 lines, 425 grasps; most are tried with 5 jaws (about 13, 26, 39, 52, 78 px).
    assert sum(k * v for k, v in sizes.items()) == 1607 and sum(sizes.values()) == 425
    assert sizes == {5: 197, 2: 84, 4: 70, 3: 50, 1: 24}


def test_five_jaw_group_has_the_jacquard_jaw_ladder(jacquard_grasps_src: Path) -> None:
    g = LabelFile.read(jacquard_grasps_src).grasps()
    groups = jaw_groups(g)
    five = next(m for m in groups.members if len(m) == 5)
    jaws = np.sort(g[five, 4])
    assert np.allclose(jaws / jaws[0], [1, 2, 3, 4, 6], atol=0.02)
    assert 12 < jaws[0] < 14
    out = group_outlines(g, groups)
    assert len(out) == len(groups) and out[groups.group_of[five[0]], 4] == jaws[-1]


def test_grouping_rules_on_edge_cases() -> None:
    g = np.array([[10, 20, 0.3, 25, 13], [10, 20, 0.3, 25, 26],
                  [10.00001, 20, 0.3, 25, 39],  # differs in the 5th decimal: another grasp
                  [np.nan] * 5, [np.nan] * 5,  # invalid rows: never grouped
                  [10, 20, 0.3, 25, 52]])  # same values later in the file: same group
    groups = jaw_groups(g)
    assert [m.tolist() for m in groups.members] == [[0, 1, 5], [2], [3], [4]]
    assert members_of(groups, [1]).tolist() == [0, 1, 5]
    assert members_of(groups, [-1]).tolist() == []
    assert len(jaw_groups(np.zeros((0, 5)))) == 0


def test_group_ops_are_validated() -> None:
    st = SampleState.from_grasps(np.array([[10, 20, 0.3, 25, 13], [10, 20, 0.3, 25, 26]]))
    for bad in ({"kind": "set_group", "indices": [], "fields": {"x": 1}},
                {"kind": "set_group", "indices": [0, 0], "fields": {"x": 1}},
                {"kind": "set_group", "indices": [0, 7], "fields": {"x": 1}},
                {"kind": "set_group", "indices": 0, "fields": {"x": 1}},
                {"kind": "set_group", "indices": [0, 1], "fields": {"jaw": 3}},
                {"kind": "set_group", "indices": [0, 1], "fields": {}},
                {"kind": "set_group", "indices": [0, 1], "jaw_scale": -2},
                {"kind": "set_group", "indices": [0, 1], "fields": {"opening": 0}},
                {"kind": "delete_group", "indices": ["a"]}):
        with pytest.raises(EditRejected):
            apply_op(st, bad)
    out = apply_op(st, {"kind": "set_group", "indices": [0, 1], "fields": {"x": 12}, "jaw_scale": 2})
    assert out.grasps()[:, 0].tolist() == [12, 12] and out.grasps()[:, 4].tolist() == [26, 52]


def _lines(p: Path) -> list[bytes]:
    return p.read_bytes().split(b"\n")


def test_group_move_turn_delete_through_the_store(dataset_copy: Path, tmp_path: Path) -> None:
    src = dataset_copy / f"{JAC}_grasps.txt"
    orig = _lines(src)
    with LabelStore(LabelTree(dataset_copy), tmp_path / "ov") as s:
        h = History(s)
        g = s.grasps(JAC)
        groups = jaw_groups(g)
        rows = groups.of(3)  # lines 3-7 of the real file: one grasp, 5 jaws
        assert rows.tolist() == [2, 3, 4, 5, 6]
        before = group_outlines(g, groups)[groups.group_of[3]]
        after = hg.drag(before, "centre", before[:2], before[:2] + [12.5, -4.25])
        op = hg.group_op(rows, before, after)
        assert op == {"kind": "set_group", "indices": [2, 3, 4, 5, 6],
                      "fields": {"x": after[0], "y": after[1]}}
        n_records = len(read_records(s.journal_path)[0])
        ack = s.edit(JAC, op, 0, "a")
        # One journaled step, acknowledged durable, for the whole group.
        assert len(read_records(s.journal_path)[0]) == n_records + 1 and ack.snapshot.version == 1
        out = _lines(s.target_path(JAC))
        changed = [k for k in range(len(orig)) if orig[k] != out[k]]
        assert changed == rows.tolist()
        for k in rows:  # only x and y differ; theta, opening and each line's jaw are as written
            a, b = orig[k].split(b";"), out[k].split(b";")
            assert b[0] == b"535.65383" and b[1] == b"396.64325" and a[2:] == b[2:]
        assert len(jaw_groups(s.grasps(JAC)).of(3)) == 5  # still one group

        # Turn the group by dragging its rotate knob: the angle of all five lines.
        g = s.grasps(JAC)
        before = group_outlines(g, jaw_groups(g))[jaw_groups(g).group_of[3]]
        knob = hg.handle_points(before)[4]
        after = hg.drag(before, "rotate", knob, before[:2] + [0, -30])  # straight up: 90 deg
        s.edit(JAC, hg.group_op(rows, before, after), 1, "a")
        out = _lines(s.target_path(JAC))
        assert [k for k in range(len(orig)) if orig[k] != out[k]] == rows.tolist()
        assert {out[k].split(b";")[2] for k in rows} == {b"90.0"}  # Jacquard theta is -angle

        # Scale the jaws of the group: ratios stay.
        g = s.grasps(JAC)
        s.edit(JAC, {"kind": "set_group", "indices": rows.tolist(), "jaw_scale": 0.5}, 2, "a")
        assert np.allclose(s.grasps(JAC)[rows, 4], g[rows, 4] * 0.5, atol=1e-4)

        # Delete the group: exactly its lines go.
        s.edit(JAC, {"kind": "delete_group", "indices": rows.tolist()}, 3, "a")
        out = _lines(s.target_path(JAC))
        assert out == orig[:2] + orig[7:]

        # One undo per group step; undoing all four gives the original bytes back.
        for _ in range(4):
            h.undo("a")
        assert s.target_path(JAC).read_bytes() == src.read_bytes()
        assert math.isclose(s.grasps(JAC)[3, 0], 523.15383)
