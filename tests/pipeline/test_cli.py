"""``cmacf-viz predict`` and ``cmacf-viz eval`` on the real shared Jacquard samples."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import pytest
from typer.testing import CliRunner

from cmacf_viz.cli import app
from cmacf_viz.models.checkpoints import ModelCard, save_checkpoint
from cmacf_viz.models.registry import create_model

runner = CliRunner()


@pytest.fixture(scope="module")
def ckpt(tmp_path_factory: pytest.TempPathFactory) -> Path:
    import torch

    torch.manual_seed(0)
    model = create_model("grconvnet3", channel_size=8)
    stem = tmp_path_factory.mktemp("ckpt") / "grconvnet3"
    save_checkpoint(model, ModelCard.for_model(model, notes="random init (test)"), stem)
    return stem


def test_predict_on_a_dataset_folder(jacquard_samples: Path, ckpt: Path, tmp_path: Path) -> None:
    folder = next(p for p in sorted(jacquard_samples.iterdir()) if p.is_dir())
    out = tmp_path / "pred"
    r = runner.invoke(app, ["predict", "--model", "grconvnet3", "--checkpoint", f"{ckpt}.safetensors",
                            str(folder), "--out", str(out), "--top-k", "3", "--min-quality", "-1e9"])
    assert r.exit_code == 0, r.output
    docs = sorted(out.glob("*.json"))
    assert len(docs) == len(list(folder.glob("*_RGB.png"))) >= 1
    doc = json.loads(docs[0].read_text())
    assert doc["model"] == "grconvnet3" and doc["id"] == docs[0].stem
    assert len(doc["grasps"]) == 3
    for g in doc["grasps"]:
        assert set(g) == {"x", "y", "angle_deg", "opening", "jaw", "score"}
        assert 0 <= g["x"] < 1024 and 0 <= g["y"] < 1024 and -90 <= g["angle_deg"] < 90
    assert {"preprocess", "forward", "decode", "total"} <= set(doc["timings_ms"])
    png = cv2.imread(str(docs[0].with_suffix(".png")))
    assert png is not None and png.shape == (1024, 1024, 3)


def test_predict_one_sample_file_and_errors(jacquard_samples: Path, ckpt: Path, tmp_path: Path) -> None:
    rgb = sorted(jacquard_samples.rglob("*_RGB.png"))[0]
    out = tmp_path / "one"
    r = runner.invoke(app, ["predict", "-m", "grconvnet3", "-c", str(ckpt), str(rgb), "-o", str(out)])
    assert r.exit_code == 0, r.output
    sample_id = rgb.name[: -len("_RGB.png")]
    assert [p.name for p in sorted(out.iterdir())] == [f"{sample_id}.json", f"{sample_id}.png"]
    r = runner.invoke(app, ["predict", "-m", "grconvnet3", "-c", str(tmp_path / "nope"), str(rgb), "-o", str(out)])
    assert r.exit_code != 0 and "not found" in r.output
    r = runner.invoke(app, ["predict", "-m", "ggcnn", "-c", str(ckpt), str(rgb), "-o", str(out)])
    assert r.exit_code != 0 and "not 'ggcnn'" in r.output


def test_eval_runs_unchanged_on_real_jacquard(jacquard_samples: Path, ckpt: Path, tmp_path: Path) -> None:
    out = tmp_path / "eval"
    r = runner.invoke(app, ["eval", "--model", "grconvnet3", "--checkpoint", str(ckpt),
                            "--data", str(jacquard_samples), "--out", str(out), "--json", "--no-progress"])
    assert r.exit_code == 0, r.output
    summary = json.loads((out / "summary.json").read_text())
    printed = json.loads(r.output[r.output.index("{"):])
    assert printed["accuracy"] == summary["accuracy"]
    assert summary["model"] == "grconvnet3" and summary["checkpoint"].endswith("grconvnet3.safetensors")
    assert summary["samples"] == 13 and summary["iou_mode"] == "raster" and summary["top_n"] == 1
    assert set(summary["accuracy"]) == {"0.25", "0.30", "0.35", "0.40"}
    assert summary["data"]["format"] == "jacquard"
    # failure reasons by code and in the viewer's words (core.metric.REASON_TEXT)
    from cmacf_viz.core.metric import REASON_TEXT

    assert summary["failure_reasons_text"] == {REASON_TEXT[k]: v for k, v in summary["failure_reasons"].items()}
    lines = (out / "per_sample.csv").read_text().splitlines()
    assert len(lines) == 14 and lines[0].startswith("id,index,object_id,success@0.25")
    assert (out / "accuracy_vs_threshold.png").stat().st_size > 1000


def test_eval_kfold_object_wise_and_plot(jacquard_samples: Path, ckpt: Path, tmp_path: Path) -> None:
    out = tmp_path / "kfold"
    r = runner.invoke(app, ["eval", "-m", "grconvnet3", "-c", str(ckpt), "-d", str(jacquard_samples),
                            "-o", str(out), "--split", "object", "--folds", "3", "--iou-mode", "exact",
                            "--top-n", "2", "--no-progress"])
    assert r.exit_code == 0, r.output
    summary = json.loads((out / "summary.json").read_text())
    assert summary["kfold"]["folds"] == 3 and set(summary["accuracy_std"]) == set(summary["accuracy"])
    assert summary["iou_mode"] == "exact" and summary["top_n"] == 2 and summary["samples"] == 13
    if summary["failure_reasons"]:  # the console says why, in words
        assert "failures @0.25: " in r.output
        assert all(w in r.output for w in summary["failure_reasons_text"])
    fold_objects = []
    for k in range(3):
        rows = (out / f"fold_{k}" / "per_sample.csv").read_text().splitlines()[1:]
        fold_objects.append({row.split(",")[2] for row in rows})
    assert all(len(f) == 1 for f in fold_objects) and len(set.union(*fold_objects)) == 3
    png = tmp_path / "both.png"
    r = runner.invoke(app, ["eval-plot", str(out), str(out / "fold_0"), "--out", str(png)])
    assert r.exit_code == 0, r.output
    assert png.read_bytes()[:4] == b"\x89PNG"


def test_predict_raw_cornell_frame_with_center_crop(shared_data: Path, ckpt: Path, tmp_path: Path) -> None:
    out = tmp_path / "cornell"
    r = runner.invoke(app, ["predict", "-m", "grconvnet3", "-c", str(ckpt), str(shared_data / "cornell-images"),
                            "-o", str(out), "--policy", "center-crop", "--min-quality", "-1e9", "--top-k", "2"])
    assert r.exit_code == 0, r.output
    doc = json.loads(next(out.glob("*.json")).read_text())
    assert doc["window"] == {"top": 0.0, "left": 80.0, "height": 480.0, "width": 480.0, "map_size": 224}
    assert all(80 < g["x"] < 560 and 0 < g["y"] < 480 for g in doc["grasps"]) and len(doc["grasps"]) == 2
    r = runner.invoke(app, ["predict", "-m", "grconvnet3", "-c", str(ckpt), str(shared_data / "cornell-images"),
                            "-o", str(out), "--policy", "squash"])
    assert r.exit_code != 0 and "unknown crop policy" in r.output


def test_train_runs_unchanged_on_real_jacquard(jacquard_samples: Path, tmp_path: Path) -> None:
    """The real samples train like generated ones: an object-wise split (3 objects), a card."""
    out = tmp_path / "run"
    r = runner.invoke(app, ["train", "-m", "ggcnn", "-d", str(jacquard_samples), "-o", str(out),
                            "--size", "96", "--epochs", "1", "--steps-per-epoch", "2", "--batch-size", "2",
                            "--split", "object", "--test-fraction", "0.34", "--no-progress"])
    assert r.exit_code == 0, r.output
    card = json.loads((out / "ggcnn.json").read_text())
    split = card["training_data"]["split"]
    assert split["kind"] == "object" and split["train"] + split["val"] + split["test"] == 13
    assert set(card["metrics"]["accuracy"]) == {"0.25", "0.30", "0.35", "0.40"}
    td = card["training_data"]  # the paper preset, with the options given on the command line
    assert (td["preset"], td["steps_per_epoch"], td["batch_size"], td["patience"]) == ("paper", 2, 2, 20)
