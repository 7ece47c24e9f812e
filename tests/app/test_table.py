"""The table model (app/table.py) and the triage table over it (app/triage_table.py): sort,
filter, page, jump, and the same views as labels/triage.apply_view on the same rows."""

from __future__ import annotations

import math
import random

import numpy as np
import pytest

from cmacf_viz.app import browse
from cmacf_viz.app.table import Column, TableModel, fmt_float
from cmacf_viz.app.triage_table import TriageTable, columns_from_rows
from cmacf_viz.labels import triage


def small() -> TableModel:
    ids = ["0_aa", "1_aa", "0_bb", "12", "x_12"]
    return TableModel(ids, [Column("index", "#", np.arange(5.0)),
                            Column("iou", "IoU", np.array([0.3, np.nan, 0.1, 0.3, 0.9]), fmt_float(2)),
                            Column("reason", "reason", np.array(["iou", "", "angle", "ok", "iou"]))])


def test_sort_is_stable_with_empty_values_last_both_ways() -> None:
    t = small()
    assert t.sorted_rows("iou").tolist() == [2, 0, 3, 4, 1]
    assert t.sorted_rows("iou", descending=True).tolist() == [4, 0, 3, 2, 1]  # ties keep row order
    assert t.sorted_rows("reason").tolist() == [2, 0, 4, 3, 1]  # text by rank, "" last
    assert t.sorted_rows("reason", True).tolist() == [3, 0, 4, 2, 1]
    assert t.sorted_rows(None).tolist() == [0, 1, 2, 3, 4]


def test_filter_in_sort_order_and_live_update() -> None:
    t = small()
    m = t.equals("reason", "iou")
    assert t.order("iou", True, m).tolist() == [4, 0]
    assert t.contains("reason", "AN").tolist() == [False, False, True, False, False]
    assert t.isin("reason", ["ok", "angle"]).tolist() == [False, False, True, True, False]
    t.set_value("iou", 1, 0.95)  # a live result: that column's sort is redone
    assert t.sorted_rows("iou", True).tolist()[:2] == [1, 4]
    with pytest.raises(ValueError):
        t.order("iou", mask=np.ones(3, bool))
    with pytest.raises(KeyError, match="no column"):
        t.sorted_rows("nope")


def test_pages_format_only_their_rows_and_clamp() -> None:
    t = small()
    order = t.sorted_rows("iou")
    p = t.page(order, 0, 2, ["reason", "iou"])
    assert p.rows == (2, 0) and p.cells == (("angle", "0.10"), ("iou", "0.30")) and p.count == 3 and p.total == 5
    last = t.page(order, 99, 2, ["iou"])
    assert last.number == 2 and last.rows == (1,) and last.cells == (("–",),)
    assert t.page(order[:0], 0, 2, ["iou"]).count == 1
    assert t.page_of(order, 4, 2) == 1 and t.page_of(order[:2], 4, 2) is None


def test_find_prefers_exact_id_then_index_then_substring() -> None:
    t = small()
    assert t.find("12") == 3  # an id that is also a number: the exact id wins
    assert t.find("1") == 1  # a number: the row whose index is 1 (not the first id containing "1")
    assert t.find("bb") == 2 and t.find("X_1") == 4 and t.find("zz") is None and t.find("  ") is None
    ids = ["0_aa", "1_aa", "0_bb", "12", "x_12"]
    assert browse.find_id(ids, "12") == 3 and browse.find_id(ids, "1") == 1
    assert browse.find_id(ids, "bb") == 2 and browse.find_id(ids, "99") is None


def random_rows(n: int, models: list[str], seed: int = 0) -> list[triage.EvalRow]:
    rng = random.Random(seed)
    rows = []
    for i in range(n):
        for m in models:
            if rng.random() < 0.1:
                continue  # some samples lack a model's result
            reason = rng.choice(["ok", "iou", "angle", "no_prediction", "no_gt", "background"])
            iou = math.nan if reason == "no_prediction" else round(rng.random(), 2)
            rows.append(triage.EvalRow(f"s{i:03d}", m, reason == "ok", iou,
                                       math.nan if rng.random() < 0.2 else round(rng.uniform(0, 90)), reason,
                                       rng.choice([math.nan, rng.random(), 0.9, 0.95]),
                                       rng.choice([0, 3, 5]), i))
    return rows


def test_views_match_labels_triage_apply_view() -> None:
    models = ["a", "b", "c"]
    rows = random_rows(300, models)
    ids = [f"s{i:03d}" for i in range(300)]
    dict_table = triage.Table.build(rows)
    assert dict_table.order == sorted(dict_table.order)  # dataset order: the same tie-break
    lint = {"s007": [{"kind": "nan"}]}
    flagged = ["s010", "s011"]
    suspects = triage.label_suspects(dict_table, lint_by_sample=lint)
    t = TriageTable.build(ids, columns_from_rows(rows, ids), lint=lint, flagged=flagged)
    got_sus = {(s.id, s.kind) for s in t.suspects()}
    assert got_sus == {(s.id, s.kind) for s in suspects} and got_sus
    views = list(triage.BUILTIN_VIEWS) + [
        triage.View("m", sort="index", model="b", failures_only=True),
        triage.View("f", sort="worst", flagged_only=True),
        triage.View("r", sort="disagreement", reasons=("iou", "angle"), model="c"),
    ]
    for v in views:
        want = triage.apply_view(dict_table, v, suspects=suspects, flagged=flagged)
        assert t.ids_of(t.order(v)) == want, v.name


def test_column_sort_object_and_stale_filters() -> None:
    ids = ["0_o1", "1_o1", "0_o2", "0_o3"]
    rows = [triage.EvalRow(s, "m", i % 2 == 0, [0.5, 0.1, 0.9, 0.2][i], 10.0 * i, "ok" if i % 2 == 0 else "iou",
                           index=i) for i, s in enumerate(ids)]
    cols = columns_from_rows(rows, ids + ["9_none"])
    cols[0].stale[2] = "labels"
    t = TriageTable.build(ids + ["9_none"], cols, object_ids=["o1", "o1", "o2", "o3", "o4"])
    assert t.table.column("view").values.tolist() == ["0", "1", "0", "0", ""]  # o4 is not in its id
    v = triage.View("x", column="iou:m", descending=True)
    assert t.ids_of(t.order(v)) == ["0_o2", "0_o1", "0_o3", "1_o1"]  # the sample without results is not triage
    assert t.ids_of(t.order(v, results_only=False))[-1] == "9_none"
    assert t.ids_of(t.order(triage.View("o", object_id="o1"))) == ["1_o1", "0_o1"]  # worst first
    assert t.ids_of(t.order(triage.View("o", object_id="o", sort="index"))) == ids  # substring when none exact
    assert t.ids_of(t.order(triage.View("s", stale_only=True))) == ["0_o2"]
    assert t.table.column("stale").values[2] == "m: labels"
    back = triage.View.from_json(triage.View("saved", column="reason:m", descending=True, object_id="o1",
                                             stale_only=True).to_json())
    assert (back.column, back.descending, back.object_id, back.stale_only) == ("reason:m", True, "o1", True)


def test_confident_miss_agreement_matches_label_suspects() -> None:
    """With the models' top-1 grasps, a confident miss needs them to agree (as label_suspects)."""
    models = ["a", "b", "c"]
    ids = [f"s{i:03d}" for i in range(200)]
    rng = np.random.default_rng(3)
    rows = [triage.EvalRow(sid, m, False, 0.1, 20.0, "iou", float(rng.choice([0.5, 0.9, 0.95])), 4, i)
            for i, sid in enumerate(ids) for m in models]
    base = rng.uniform(40, 60, (200, 2))
    top: dict[str, dict[str, np.ndarray]] = {}
    cols = columns_from_rows(rows, ids)
    for c in cols:  # near one another (agree) or scattered (disagree), sample by sample
        jitter = np.where(rng.random((200, 1)) < 0.5, 1.0, 40.0) * rng.normal(size=(200, 2))
        g = np.concatenate([base + jitter, np.zeros((200, 1)), np.full((200, 1), 20.0), np.full((200, 1), 8.0)], 1)
        c.top1 = g
        top[c.label] = {sid: g[i] for i, sid in enumerate(ids)}
    t = TriageTable.build(ids, cols)
    want = {s.id for s in triage.label_suspects(triage.Table.build(rows), top_grasps=top) if s.kind == "confident-miss"}
    got = set(t.table.ids[t.suspect["confident-miss"]].tolist())
    assert got == want and 0 < len(want) < 200
