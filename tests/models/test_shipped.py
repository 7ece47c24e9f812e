"""The shipped checkpoints in model/: present, small, safetensors only, honest cards, and they
reproduce their cards' accuracy on the bundled demo set; the demo set reads cleanly."""

from __future__ import annotations

import os
import pickle
import warnings
from pathlib import Path

import pytest
import torch
from safetensors import safe_open

from cmacf_viz.models.checkpoints import ACCURACY_KEYS, load_checkpoint
from cmacf_viz.pipeline.zoo import model_dir

SHIPPED = ("cmacf", "grconvnet3", "ggcnn", "se-resunet", "tf-grasp")
SIZE_LIMIT = 10_000_000


def shipped_stem(name: str) -> Path:
    """``model/<name>``; skip where it was not shipped (never under CI=true: then fail)."""
    stem = model_dir() / name
    if not stem.with_name(f"{name}.safetensors").is_file():
        msg = f"{stem}.safetensors not shipped (run model/ship.py after model/train.sh)"
        if os.environ.get("CI") == "true":
            pytest.fail(msg)
        pytest.skip(msg)
    return stem


@pytest.fixture
def one_thread():
    """Evaluate as model/ship.py did (1 thread), so the figures match bit for bit."""
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


@pytest.mark.parametrize("name", SHIPPED)
def test_files_and_card(name: str, monkeypatch: pytest.MonkeyPatch) -> None:
    stem = shipped_stem(name)
    weights, card_path = stem.with_name(f"{name}.safetensors"), stem.with_name(f"{name}.json")
    assert card_path.is_file()
    assert weights.stat().st_size <= SIZE_LIMIT and card_path.stat().st_size <= SIZE_LIMIT
    with safe_open(str(weights), framework="pt") as f:  # a safetensors file, not a pickle or zip
        meta = f.metadata()
        assert meta["model"] == name and len(list(f.keys())) > 0

    def no_unpickling(*a: object, **k: object) -> None:
        raise AssertionError("loading a shipped checkpoint must not unpickle")

    monkeypatch.setattr(pickle, "load", no_unpickling)
    monkeypatch.setattr(pickle, "loads", no_unpickling)
    monkeypatch.setattr(pickle, "Unpickler", no_unpickling)
    monkeypatch.setattr(torch, "load", no_unpickling)
    model, card = load_checkpoint(stem)
    monkeypatch.undo()
    assert card.model == name and getattr(model, "model_name", None) == name

    acc = card.metrics["accuracy"]
    assert tuple(acc) == ACCURACY_KEYS
    assert all(0.0 <= acc[k] <= 1.0 for k in ACCURACY_KEYS)
    assert acc == card.metrics["evaluations"]["synthetic-test"]["accuracy"]  # accuracy = the test split
    for key in ("synthetic-test", "demo", "jacquard-samples"):
        assert key in card.metrics["evaluations"]
    td = card.training_data
    assert td["command"].startswith("cmacf-viz train --model ") and f"--model {name} " in td["command"]
    assert td["synth_command"].startswith("cmacf-viz synth ")
    synth = td["data"]["synth"]
    assert synth["version"] and synth["seed"] == 1 and synth["scenes"] >= 2000
    assert td["split"]["test"] == card.metrics["test_samples"] > 0
    assert td["time_s"] > 0 and td["hardware"]["cpu"]
    assert td["epochs_at_checkpoint"] >= 1 and td["epochs_planned"] >= td["epochs_at_checkpoint"]
    if not td["finished"]:  # a partial run must say so
        assert "PARTIAL" in td["status"]
    storage = card.extra["storage"]
    assert storage == meta["storage"].replace("native", "fp32")
    fp32 = sum(t.numel() * 4 for t in model.state_dict().values() if t.is_floating_point())
    assert (storage == "fp16") == (fp32 > SIZE_LIMIT)


@pytest.mark.parametrize("name", SHIPPED)
def test_reproduces_card_demo_accuracy(name: str, one_thread: None) -> None:
    from cmacf_viz.data.jacquard import JacquardDataset
    from cmacf_viz.data.synth import demo_path
    from cmacf_viz.pipeline.evaluate import evaluate
    from cmacf_viz.pipeline.predictor import Predictor

    stem = shipped_stem(name)
    predictor = Predictor.load(name, stem)
    ev = predictor.card.metrics["evaluations"]["demo"]
    ds = JacquardDataset(demo_path())
    assert ev["samples"] == len(ds) == 40  # the whole demo set, not a subset
    res = evaluate(predictor, ds, iou_mode=ev["iou_mode"], top_n=ev["top_n"], batch_size=ev["batch_size"])
    assert res.samples == ev["samples"] and not res.extra.get("skipped")
    got = res.accuracy_dict()
    for k in ACCURACY_KEYS:
        assert abs(got[k] - ev["accuracy"][k]) <= 0.01, (name, k, got[k], ev["accuracy"][k])


def test_demo_set_reads_without_warnings() -> None:
    from cmacf_viz.data.jacquard import JacquardDataset
    from cmacf_viz.data.open import detect_format
    from cmacf_viz.data.synth import demo_path

    root = demo_path()
    assert detect_format(root) == "jacquard"
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        ds = JacquardDataset(root)
        assert len(ds) == 40
        for sample in ds:
            assert sample.warnings == [], (sample.id, sample.warnings)
            assert sample.format == "jacquard" and len(sample.valid_grasps) > 0
            assert sample.n_invalid == 0 and "mask" in sample.meta


OFFICIAL = {"grconvnet3-cornell": "grconvnet3", "ggcnn-cornell": "ggcnn", "ggcnn2-cornell": "ggcnn2"}


@pytest.mark.parametrize("name", OFFICIAL)
def test_official_card_states_provenance_and_preprocessing(name: str) -> None:
    """The official weights ship with where they came from, their licence and the upstream
    preprocessing rule (the same share of the frame as a Cornell crop, inpainted depth)."""
    stem = shipped_stem(name)
    model, card = load_checkpoint(stem)
    assert card.model == OFFICIAL[name] and card.extra["official"] is True
    for key in ("repository", "upstream_file", "file_sha256", "trained_on", "paper", "copyright"):
        assert card.extra[key], key
    assert card.extra["licence"] == "BSD-3-Clause"
    notice = (model_dir() / "NOTICE").read_text()
    assert card.extra["copyright"] in notice and card.extra["repository"] in notice
    pre = card.preprocessing
    assert pre["policy"] == "center-crop" and pre["depth_fill"] == "inpaint"
    assert pre["crop_fraction"] == round(card.input_size / 480, 4)
    for key in ("synthetic-test", "demo", "jacquard-samples"):
        assert key in card.metrics["evaluations"]


@pytest.mark.parametrize("name", ["ggcnn-cornell", "ggcnn2-cornell"])
def test_official_weights_are_the_published_ones(name: str, shared_data: Path) -> None:
    """Conversion changes the container only: every tensor equals the published state dict's."""
    import sys

    sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "model"))
    from official import OFFICIAL as SOURCES

    model, card = load_checkpoint(shipped_stem(name))
    src = shared_data / "checkpoints" / SOURCES[name].file
    published = torch.load(src, map_location="cpu", weights_only=True)
    ours = model.state_dict()
    assert set(published) <= set(ours)
    for k, v in published.items():
        assert torch.equal(ours[k], v), k


@pytest.mark.parametrize("name", OFFICIAL)
def test_official_reproduces_card_real_accuracy(name: str, jacquard_samples: Path, one_thread: None) -> None:
    from cmacf_viz.data.jacquard import JacquardDataset
    from cmacf_viz.pipeline.evaluate import evaluate
    from cmacf_viz.pipeline.predictor import Predictor

    predictor = Predictor.load(OFFICIAL[name], shipped_stem(name))
    ev = predictor.card.metrics["evaluations"]["jacquard-samples"]
    res = evaluate(predictor, JacquardDataset(jacquard_samples), iou_mode=ev["iou_mode"], top_n=ev["top_n"],
                   batch_size=ev["batch_size"])
    assert res.samples == ev["samples"] == 13
    got = res.accuracy_dict()
    for k in ACCURACY_KEYS:
        assert abs(got[k] - ev["accuracy"][k]) <= 0.01, (name, k, got[k], ev["accuracy"][k])
