"""Training on a tiny generated Jacquard-format dataset: the loss falls, a card is written,
resume continues exactly where it stopped (DDP: test_ddp.py)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from safetensors.numpy import load_file

from cmacf_viz.models.checkpoints import load_checkpoint
from cmacf_viz.pipeline.predictor import Predictor
from cmacf_viz.pipeline.train import TrainConfig, train

TINY = dict(model="grconvnet3", model_config={"channel_size": 8}, size=64, batch_size=4,
            steps_per_epoch=3, progress=False, patience=10)


def records(out: Path, kind: str) -> list[dict]:
    lines = (out / "metrics.jsonl").read_text().splitlines()
    return [r for r in map(json.loads, lines) if r["kind"] == kind]


def test_tiny_run_lowers_the_loss_and_writes_a_card(box_data: Path, tmp_path: Path) -> None:
    out = tmp_path / "run"
    res = train(TrainConfig(data=str(box_data), out=str(out), epochs=3, command="test", **TINY))
    epochs = records(out, "epoch")
    assert [e["epoch"] for e in epochs] == [0, 1, 2]
    assert epochs[-1]["train_loss"] < 0.7 * epochs[0]["train_loss"]
    steps = records(out, "step")
    assert len(steps) == 9 and steps[-1]["loss"] < steps[0]["loss"]
    assert epochs[1]["lr"] == pytest.approx(1e-3 * 0.98**2)  # ExponentialLR per epoch
    # the checkpoint and its card
    model, card = load_checkpoint(out / "grconvnet3")
    assert card.model == "grconvnet3" and card.config["channel_size"] == 8
    assert set(card.metrics["accuracy"]) == {"0.25", "0.30", "0.35", "0.40"}
    td = card.training_data
    assert td["command"] == "test" and td["epochs"] == 3 and td["data"]["samples"] == 8
    assert td["data"]["format"] == "jacquard" and td["split"]["kind"] == "image"
    assert td["split"]["train"] + td["split"]["val"] + td["split"]["test"] == 8
    assert td["time_s"] > 0 and "torch" in td["hardware"]
    assert card.preprocessing["size"] == 64 and card.preprocessing["policy"] == "resize"
    summary = json.loads((out / "test" / "summary.json").read_text())
    assert summary["accuracy"] == card.metrics["accuracy"]
    assert res.test is not None and res.test.samples == td["split"]["test"]
    # the trained checkpoint runs through the Predictor with the card's preprocessing
    p = Predictor.load("grconvnet3", out / "grconvnet3.safetensors")
    assert p.preprocess.size == 64


def test_resume_continues_from_the_last_state(box_data: Path, tmp_path: Path) -> None:
    a, b = tmp_path / "a", tmp_path / "b"
    train(TrainConfig(data=str(box_data), out=str(a), epochs=1, **TINY))
    resumed = train(TrainConfig(data=str(box_data), out=str(a), epochs=2, resume=True, **TINY))
    assert resumed.epochs_run == 1
    starts = records(a, "start")
    assert [s["resumed"] for s in starts] == [False, True] and starts[1]["start_epoch"] == 1
    assert [e["epoch"] for e in records(a, "epoch")] == [0, 1]
    # the same two epochs in one go give the same weights and optimizer state
    train(TrainConfig(data=str(box_data), out=str(b), epochs=2, **TINY))
    sa, sb = load_file(str(a / "last_state.safetensors")), load_file(str(b / "last_state.safetensors"))
    assert sa.keys() == sb.keys()
    for k in sa:
        np.testing.assert_allclose(sa[k], sb[k], rtol=1e-5, atol=1e-6, err_msg=k)
    meta = json.loads((a / "last_state.json").read_text())
    assert meta["epoch"] == 1 and meta["scheduler"]["last_epoch"] == 2
    with pytest.raises(ValueError, match="cannot resume.*size"):
        train(TrainConfig(data=str(box_data), out=str(a), epochs=3, resume=True, **{**TINY, "size": 32}))


def test_warm_start_goes_on_from_a_checkpoint(box_data: Path, tmp_path: Path) -> None:
    """``--init``: a lost resume state need not cost the epochs done; the card says what started it."""
    first, second = tmp_path / "first", tmp_path / "second"
    train(TrainConfig(data=str(box_data), out=str(first), epochs=2, command="first", **TINY))
    start, _ = load_checkpoint(first / "grconvnet3")
    res = train(TrainConfig(data=str(box_data), out=str(second), epochs=3, init=str(first / "grconvnet3.safetensors"),
                            **{**TINY, "steps_per_epoch": 1}))
    assert res.epochs_run == 1
    assert [e["epoch"] for e in records(second, "epoch")] == [2]
    assert records(second, "step")[0]["lr"] == pytest.approx(1e-3 * 0.98**2)  # the decay goes on
    # the first step started from the checkpoint's weights, not from a fresh init
    _, card = load_checkpoint(second / "grconvnet3")
    init = card.training_data["init"]
    assert init["epochs"] == 2 and init["command"] == "first" and len(init["sha256"]) == 64
    assert card.training_data["epochs"] == 3
    moved = [float((a - b).detach().abs().max()) for a, b in zip(start.parameters(), res.model.parameters(), strict=True)]
    assert 0 < max(moved) < 0.05  # one small Adam step away from the checkpoint
    with pytest.raises(ValueError, match="--epochs.*total"):
        train(TrainConfig(data=str(box_data), out=str(tmp_path / "c"), epochs=2, init=str(first / "grconvnet3.safetensors"), **TINY))
    with pytest.raises(ValueError, match="needs a grconvnet3 checkpoint with this run's config"):
        train(TrainConfig(data=str(box_data), out=str(tmp_path / "d"), epochs=5, init=str(first / "grconvnet3.safetensors"),
                          **{**TINY, "model_config": {"channel_size": 4}}))


def test_object_wise_kfold_split_is_recorded(box_data: Path, tmp_path: Path) -> None:
    from cmacf_viz.pipeline.splitting import SplitSpec

    out = tmp_path / "kf"
    cfg = dict(TINY, steps_per_epoch=1)
    train(TrainConfig(data=str(box_data), out=str(out), epochs=1,
                      split=SplitSpec(kind="object", folds=4, fold=1), **cfg))
    _, card = load_checkpoint(out / "grconvnet3")
    split = card.training_data["split"]
    assert split["kind"] == "object" and split["folds"] == 4 and split["fold"] == 1
    assert split["test"] == 2  # 8 scenes of 4 objects: one object (2 views) per fold


def test_a_sample_that_does_not_load_is_skipped(tmp_path: Path) -> None:
    from box_scenes import make_box_scenes

    from cmacf_viz.data.open import open_dataset
    from cmacf_viz.pipeline.augment import GraspTorchDataset
    from cmacf_viz.pipeline.preprocess import PreprocessConfig

    root = make_box_scenes(tmp_path / "d", n=3, size=64)
    bad = sorted(root.rglob("*_RGB.png"))[0]
    bad.write_bytes(b"not a png")
    ds = open_dataset(root)
    tds = GraspTorchDataset(ds, [0, 1, 2], PreprocessConfig(size=32))
    with pytest.warns(UserWarning, match="does not load"):
        x, y, index = tds[0]
    assert index == 1 and x.shape == (4, 32, 32) and y.shape == (4, 32, 32)
    assert list(tds.bad) == [0] and str(bad) in tds.bad[0]


def test_a_stereo_share_mixes_the_depth_of_training_examples(tmp_path: Path) -> None:
    from box_scenes import make_box_scenes

    from cmacf_viz.data.open import open_dataset
    from cmacf_viz.pipeline.augment import AugmentConfig, GraspTorchDataset
    from cmacf_viz.pipeline.preprocess import PreprocessConfig

    root = make_box_scenes(tmp_path / "d", n=4, size=64, stereo=True)
    perfect, stereo = open_dataset(root), open_dataset(root, "jacquard", depth="stereo")
    switched = perfect.with_depth("stereo")  # the same records, no second scan
    assert switched.ids == stereo.ids and perfect.depth == "perfect"
    assert np.array_equal(switched.load(0).depth, stereo.load(0).depth, equal_nan=True)
    pre, still = PreprocessConfig(size=32), AugmentConfig(enabled=False)
    positions = [0, 1, 2, 3] * 10

    def inputs(ds, **kw):  # noqa: ANN001, ANN003
        tds = GraspTorchDataset(ds, positions, pre, still, **kw)
        return tds, [tds[i][0].numpy() for i in range(len(positions))]

    _, only_perfect = inputs(perfect)
    _, only_stereo = inputs(stereo)
    assert not np.array_equal(only_perfect[0], only_stereo[0])  # the holes show in the input
    _, all_alt = inputs(perfect, alt_dataset=stereo, alt_share=1.0)
    assert all(np.array_equal(a, b) for a, b in zip(all_alt, only_stereo, strict=True))
    mixed, half = inputs(perfect, alt_dataset=stereo, alt_share=0.5)
    took = [mixed.uses_alt(i) for i in range(len(positions))]
    assert 8 <= sum(took) <= 32  # a drawn share, not all or nothing
    for i, alt in enumerate(took):
        assert np.array_equal(half[i], (only_stereo if alt else only_perfect)[i])
    mixed.set_epoch(1)
    assert [mixed.uses_alt(i) for i in range(len(positions))] != took  # redrawn each epoch
    # without a share the examples are byte for byte those of the plain dataset
    _, unused = inputs(perfect, alt_dataset=stereo, alt_share=0.0)
    assert all(np.array_equal(a, b) for a, b in zip(unused, only_perfect, strict=True))


def test_training_with_a_stereo_share_records_it(tmp_path: Path) -> None:
    from box_scenes import make_box_scenes

    from cmacf_viz.pipeline.train import stereo_reader

    root = make_box_scenes(tmp_path / "d", n=8, size=64, stereo=True)
    out = tmp_path / "run"
    train(TrainConfig(data=str(root), out=str(out), epochs=1, stereo_share=0.5, **TINY))
    _, card = load_checkpoint(out / "grconvnet3")
    assert card.training_data["stereo_share"] == 0.5
    with pytest.raises(ValueError, match="cannot resume.*stereo_share"):
        train(TrainConfig(data=str(root), out=str(out), epochs=2, resume=True, **TINY))
    with pytest.raises(ValueError, match="stereo share"):
        TrainConfig(model="ggcnn", data="d", out="o", stereo_share=1.5)

    class CornellLike:
        format = "cornell"

    with pytest.raises(ValueError, match="needs a Jacquard-format dataset"):
        stereo_reader(TrainConfig(model="ggcnn", data="c", out="o", stereo_share=0.5), CornellLike())


def test_paper_recipe_is_the_default_and_presets_resolve() -> None:
    from cmacf_viz.pipeline.train import PRESETS, preset_values

    cfg = TrainConfig(model="cmacf", data="d", out="o")
    paper = PRESETS["paper"]
    assert (cfg.preset, cfg.steps_per_epoch, cfg.batch_size, cfg.patience, cfg.lr, cfg.size) == (
        "paper", 1000, 32, 20, 1e-3, 224) == ("paper", paper["steps_per_epoch"], paper["batch_size"],
                                               paper["patience"], paper["lr"], paper["size"])
    fast = preset_values("cpu-fast", size=96)
    assert fast["steps_per_epoch"] is None and fast["batch_size"] == 8 and fast["size"] == 96
    assert preset_values("paper", steps_per_epoch=0)["steps_per_epoch"] is None  # 0 = one pass
    with pytest.raises(ValueError, match="preset"):
        preset_values("fastest")
