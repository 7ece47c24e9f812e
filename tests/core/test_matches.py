"""Per-grasp verdicts (core/matches.py) agree with the image metric and explain each rectangle."""

from __future__ import annotations

import numpy as np
import pytest

from cmacf_viz.core.matches import match_grasps, pair_text
from cmacf_viz.core.metric import (
    DEFAULT_THRESHOLDS,
    REASON_HELP,
    REASON_TEXT,
    evaluate_image,
    reason_text,
)

GT = np.array([[50, 50, 0.0, 40, 20], [100, 60, np.pi / 2, 30, 15]], float)


def test_each_prediction_gets_its_match_and_reason() -> None:
    pred = np.array([[52, 50, 0.1, 40, 20],  # on GT 0, 6° off: passes
                     [100, 60, 0.0, 30, 15],  # on GT 1, but 90° off: "angle"
                     [10, 10, 0.0, 10, 5],  # on nothing: "iou"
                     [np.nan] * 5])  # an invalid row
    m = match_grasps(pred, GT)
    assert list(m.pred_match) == [0, 1, -1, -1]
    a = m.pred(0, 0.25)
    assert a.passed and a.reason == "ok" and a.other == 0 and a.iou > 0.7
    assert a.pair_text == pair_text(a.iou, a.angle_error) == f"IoU {a.iou:.2f} · Δθ 6°"
    b = m.pred(1, 0.25)
    assert not b.passed and b.reason == "angle" and b.other == 1 and b.angle_error_deg == pytest.approx(90)
    assert b.reason_text == "angle off"
    c = m.pred(2, 0.25)
    assert not c.passed and c.reason == "iou" and c.other == -1 and c.pair_text == "no overlap"
    assert m.pred(3, 0.25).reason == "no_prediction"
    # Seen from the GT side: GT 0 is matched by prediction 0, GT 1 only at the wrong angle.
    g0, g1 = m.gt(0, 0.25), m.gt(1, 0.25)
    assert (g0.other, g0.passed, g0.reason) == (0, True, "ok")
    assert (g1.other, g1.passed, g1.reason) == (1, False, "angle")
    assert m.matched_gt_rows() == [0, 1] and m.matched_gt_rows(top_n=1) == [0]


def test_threshold_decides_strictly_and_per_column() -> None:
    pred = np.array([[52, 50, 0.1, 40, 20]])
    m = match_grasps(pred, GT)
    iou = m.pred(0, 0.25).iou
    ths = (round(iou - 0.01, 4), round(iou + 0.01, 4))
    m2 = match_grasps(pred, GT, thresholds=ths)
    assert m2.pred(0, ths[0]).passed and not m2.pred(0, ths[1]).passed
    assert m2.pred(0, ths[1]).reason == "iou"
    with pytest.raises(KeyError):
        m2.pred(0, 0.5)


def test_gt_side_counts_only_the_drawn_predictions() -> None:
    pred = np.array([[10, 10, 0.0, 10, 5], [52, 50, 0.1, 40, 20]])  # the match is second
    m = match_grasps(pred, GT)
    assert m.gt(0, 0.25).passed and m.gt(0, 0.25).other == 1
    top1 = m.gt(0, 0.25, top_n=1)
    assert not top1.passed and top1.other == -1 and top1.reason == "iou"


def test_no_gt_and_no_prediction() -> None:
    m = match_grasps(np.array([[52, 50, 0.1, 40, 20]]), np.full((1, 5), np.nan))
    assert m.pred(0, 0.25).reason == "no_gt" and m.gt(0, 0.25).reason == "no_gt"
    e = match_grasps(np.zeros((0, 5)), GT)
    assert e.n_pred == 0 and e.gt(0, 0.30).reason == "no_prediction" and not e.image_success(0.30)
    assert match_grasps(np.zeros((0, 5)), np.zeros((0, 5))).iou.shape == (0, 0)


@pytest.mark.parametrize("seed", range(12))
def test_agrees_with_the_image_metric(seed: int) -> None:
    """On random scenes the image passes at top-n exactly when one of its first n predictions
    passes; for top-1 the reason, best IoU and matched GT are the image metric's."""
    rng = np.random.default_rng(seed)
    n_gt = int(rng.integers(1, 12))
    gt = np.c_[rng.uniform(40, 200, n_gt), rng.uniform(40, 200, n_gt), rng.uniform(-1.6, 1.6, n_gt),
               rng.uniform(15, 60, n_gt), rng.uniform(8, 25, n_gt)]
    pred = gt[rng.integers(0, n_gt, 5)] + rng.normal(0, [6, 6, 0.5, 6, 3], (5, 5))
    pred[rng.random(5) < 0.3] = rng.uniform(0, 240, 5) * [1, 1, 0.01, 0.2, 0.1]
    m = match_grasps(pred, gt)
    for top_n in (1, 2, 5):
        v = evaluate_image(pred, gt, top_n=top_n)
        for t in DEFAULT_THRESHOLDS:
            assert v.success_at(t) == m.image_success(t, top_n)
    v = evaluate_image(pred, gt, top_n=1)
    for t in DEFAULT_THRESHOLDS:
        assert v.reasons[v.thresholds.index(t)] == m.pred(0, t).reason
    ok = m.angle_error[0] <= np.pi / 6
    assert v.best_iou == pytest.approx(float(np.max(np.where(ok, m.iou[0], 0.0))))
    assert v.best_gt == m.pred_match[0]


def test_one_vocabulary_for_every_reason_code() -> None:
    from cmacf_viz.labels.triage import BUILTIN_VIEWS, FAILURE_REASONS

    codes = {"ok", *FAILURE_REASONS}
    assert codes <= set(REASON_TEXT) and codes <= set(REASON_HELP)
    assert len(set(REASON_TEXT.values())) == len(REASON_TEXT)  # no two reasons read the same
    assert reason_text("angle") == "angle off" and reason_text("weird") == "weird"
    # The triage's reason views are named with the same words.
    by_reason = {v.reasons[0]: v.name for v in BUILTIN_VIEWS if len(v.reasons) == 1}
    for code, name in by_reason.items():
        assert name == REASON_TEXT[code]
