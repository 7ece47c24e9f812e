"""Evaluation on known predictions gives the known accuracy; tables and plots round-trip."""

from __future__ import annotations

import json

import numpy as np
import pytest

from cmacf_viz.core.prediction import Prediction
from cmacf_viz.pipeline.evaluate import evaluate_predictions, kfold_summary, merge
from cmacf_viz.pipeline.plots import plot_accuracy_vs_threshold
from cmacf_viz.pipeline.report import (
    load_result,
    read_per_sample_csv,
    write_per_sample_csv,
    write_summary,
)

# Axis-aligned 60 x 30 rectangles with half-integer corners: raster and exact IoU agree exactly.
GT = np.array([[100.5, 100.5, 0.0, 60.0, 30.0]])


def known_case() -> tuple[list, list, dict[str, float]]:
    shifted = GT.copy()
    shifted[0, 0] += 30  # overlap 30 of 60 along x: IoU = 900 / 2700 = 1/3
    rotated = GT.copy()
    rotated[0, 2] = np.deg2rad(45)  # right place, wrong rotation
    far = GT.copy()
    far[0, :2] += 200
    preds = [
        (GT.copy(), [0.9]),                        # perfect: succeeds everywhere
        (shifted, [0.8]),                          # IoU 1/3: ok at 0.25 and 0.30, not 0.35 / 0.40
        (rotated, [0.7]),                          # angle: fails everywhere
        (np.zeros((0, 5)), []),                    # nothing predicted
        (np.vstack([far, GT]), [0.9, 0.5]),        # the right one is second: top-1 fails, top-2 ok
    ]
    gts = [GT] * 5
    return preds, gts, {"0.25": 2 / 5, "0.30": 2 / 5, "0.35": 1 / 5, "0.40": 1 / 5}


@pytest.mark.parametrize("mode", ["raster", "exact"])
def test_known_predictions_give_known_accuracy(mode: str) -> None:
    preds, gts, expected = known_case()
    res = evaluate_predictions(preds, gts, iou_mode=mode, top_n=1, ids=[f"s{i}" for i in range(5)])
    assert res.accuracy_dict() == pytest.approx(expected)
    assert [r.reason for r in res.rows] == ["ok", "ok", "angle", "no_prediction", "iou"]
    assert res.rows[1].best_iou == pytest.approx(1 / 3)
    assert res.rows[2].angle_error_deg == pytest.approx(45.0)
    assert res.rows[1].width_error_px == pytest.approx(0.0)
    # the summary keeps the codes and says them in the viewer's words
    s = res.summary()
    assert s["failure_reasons"] == {"angle": 1, "no_prediction": 1, "iou": 1}
    assert s["failure_reasons_text"] == {"angle off": 1, "no prediction": 1, "IoU too low": 1}
    # top-2 rescues the last image
    res2 = evaluate_predictions(preds, gts, iou_mode=mode, top_n=2)
    assert res2.accuracy_dict()["0.25"] == pytest.approx(3 / 5)
    # the dense curve agrees with the four reported thresholds
    t, acc = res.curve([0.25, 0.30, 0.35, 0.40])
    assert acc.tolist() == pytest.approx(list(expected.values()))


def test_prediction_objects_and_latency() -> None:
    p = Prediction("m", "a", GT, [0.5], timings_ms={"total": 12.5})
    res = evaluate_predictions([p], [GT])
    assert res.rows[0].id == "a" and res.rows[0].latency_ms == 12.5
    assert res.summary()["accuracy"]["0.25"] == 1.0
    with pytest.raises(ValueError):
        evaluate_predictions([p], [GT, GT])
    with pytest.raises(ValueError):
        evaluate_predictions([p], [GT], iou_mode="nope")


def test_writers_roundtrip(tmp_path) -> None:
    preds, gts, expected = known_case()
    res = evaluate_predictions(preds, gts, ids=[f"s{i}" for i in range(5)], model="toy")
    write_summary(res, tmp_path, extra={"note": "x"})
    write_per_sample_csv(res, tmp_path / "per_sample.csv")
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["model"] == "toy" and summary["samples"] == 5
    assert summary["accuracy"] == pytest.approx(expected)
    assert summary["iou_mode"] == "raster" and summary["top_n"] == 1 and summary["note"] == "x"
    rows = read_per_sample_csv(tmp_path / "per_sample.csv")
    assert [r["id"] for r in rows] == [f"s{i}" for i in range(5)]
    assert rows[1]["success"] == {"0.25": True, "0.30": True, "0.35": False, "0.40": False}
    assert rows[3]["reason"] == "no_prediction" and np.isnan(rows[3]["angle_error_deg"])
    back = load_result(tmp_path)
    assert back.accuracy_dict() == pytest.approx(expected)
    png = plot_accuracy_vs_threshold({"a": res, "b": back}, tmp_path / "acc.png")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_kfold_summary() -> None:
    preds, gts, _ = known_case()
    a = evaluate_predictions(preds[:2], gts[:2])  # 100 %
    b = evaluate_predictions(preds[2:], gts[2:])  # 0 %
    kf = kfold_summary([a, b])
    assert kf["accuracy_mean"]["0.25"] == pytest.approx(0.5)
    assert kf["accuracy_std"]["0.25"] == pytest.approx(0.5)
    assert merge([a, b]).accuracy_dict()["0.25"] == pytest.approx(2 / 5)


def test_evaluate_skips_a_sample_that_does_not_load(tmp_path) -> None:
    from box_scenes import make_box_scenes

    from cmacf_viz.data.open import open_dataset
    from cmacf_viz.pipeline.evaluate import evaluate
    from cmacf_viz.pipeline.predictor import Predictor
    from cmacf_viz.pipeline.preprocess import PreprocessConfig

    root = make_box_scenes(tmp_path / "d", n=3, size=64)
    bad = sorted(root.rglob("*_perfect_depth.tiff"))[1]
    bad.write_bytes(b"II*\x00garbage")
    p = Predictor.load("grconvnet3", init="random", preprocess=PreprocessConfig(size=64))
    res = evaluate(p, open_dataset(root), batch_size=2)
    assert res.samples == 2 and [r.index for r in res.rows] == [0, 2]
    assert len(res.extra["skipped"]) == 1 and str(bad) in res.extra["skipped"][0]["error"]
    assert set(res.extra["timing_s"]) == {"load", "forward", "preprocess_decode_metric"}
