"""Model instances from --model specs: names resolved (network or shipped checkpoint), files
opened by content, labels/kinds/titles, one message per kind of failure. Real files and models."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from cmacf_viz.models.anyfile import detect_format, open_checkpoint
from cmacf_viz.pipeline.instances import load_instance, load_instances, resolve_name, shipped_stems
from cmacf_viz.pipeline.predictor import PredictorError
from cmacf_viz.pipeline.zoo import ENV_VAR

GGCNN = "checkpoints/ggcnn-cornell/ggcnn_epoch_23_cornell_statedict.pt"
GGCNN2 = "checkpoints/ggcnn2-cornell/epoch_50_cornell_statedict.pt"
GRCONVNET = "checkpoints/grconvnet3-cornell-rgbd-ch16/epoch_17_iou_0.96"
ROOT = Path(__file__).resolve().parents[2]


def test_formats_are_told_from_content_not_suffix(shared_data, tmp_path) -> None:
    assert detect_format(shared_data / GGCNN) == "torch-legacy"
    assert detect_format(shared_data / GRCONVNET) == "torch-legacy"  # no suffix at all
    assert detect_format(ROOT / "model" / "ggcnn.safetensors") == "safetensors"
    assert detect_format(ROOT / "model" / "ggcnn.json") == "card"
    # our weights under a misleading name still open, with their card beside them
    odd = tmp_path / "weights.pt"
    shutil.copy(ROOT / "model" / "ggcnn.safetensors", odd)
    shutil.copy(ROOT / "model" / "ggcnn.json", tmp_path / "weights.json")
    opened = open_checkpoint(odd, "ggcnn")
    assert opened.format == "safetensors" and opened.network == "ggcnn" and not opened.upstream
    text = tmp_path / "notes.pt"
    text.write_text("not a checkpoint\n")
    with pytest.raises(ValueError, match="not a checkpoint this tool reads"):
        open_checkpoint(text)


def test_official_files_load_with_kind_and_title(shared_data) -> None:
    specs = [f"ggcnn={shared_data / GGCNN}", f"ggcnn2={shared_data / GGCNN2}@g2",
             f"grconvnet3={shared_data / GRCONVNET}", "ggcnn"]
    ps = load_instances(specs, trust_pickle=True, untrained="fallback")
    assert [p.label for p in ps] == ["ggcnn", "g2", "grconvnet3", "ggcnn·2"]
    assert [p.name for p in ps] == ["ggcnn", "ggcnn2", "grconvnet3", "ggcnn"]
    assert [p.kind for p in ps[:3]] == ["official"] * 3
    assert ps[0].title == "ggcnn · ggcnn_epoch_23_cornell_statedict.pt · official"
    assert ps[2].model.config["channel_size"] == 16  # the official 16-channel GR-ConvNet
    assert ps[3].kind in ("shipped", "untrained") and ps[3].title.endswith(ps[3].kind)


def test_each_failure_has_its_own_message(shared_data, tmp_path) -> None:
    with pytest.raises(PredictorError, match="checkpoint not found"):
        load_instance(f"ggcnn={tmp_path / 'gone.pt'}")
    with pytest.raises(PredictorError, match="holds a 'ggcnn2' checkpoint, not 'ggcnn'"):
        load_instance(f"ggcnn={shared_data / GGCNN2}")
    with pytest.raises(PredictorError) as e:
        load_instance(f"grconvnet3={shared_data / GRCONVNET}")
    msg = str(e.value)
    assert "\n" not in msg and str(shared_data / GRCONVNET) in msg and "pickled torch module" in msg
    assert "--trust-pickle" in msg and "cmacf-viz convert" in msg
    with pytest.raises(PredictorError, match="unknown model 'nosuch'"):
        load_instance("nosuch")


def test_a_shipped_checkpoint_name_resolves_to_its_network(shared_data, tmp_path, monkeypatch) -> None:
    """``--model grconvnet3-cornell``: the card in model/ names the network; a card marked
    official is titled official, another shipped one shipped."""
    from cmacf_viz.models.legacy import convert

    convert(shared_data / GGCNN, tmp_path / "ggcnn-cornell")
    shutil.copy(ROOT / "model" / "ggcnn.safetensors", tmp_path / "ggcnn.safetensors")
    shutil.copy(ROOT / "model" / "ggcnn.json", tmp_path / "ggcnn.json")
    monkeypatch.setenv(ENV_VAR, str(tmp_path))
    assert shipped_stems() == ["ggcnn", "ggcnn-cornell"]
    assert resolve_name("ggcnn-cornell") == ("ggcnn", tmp_path / "ggcnn-cornell")
    official, shipped = load_instances(["ggcnn-cornell", "ggcnn"])
    assert (official.label, official.name, official.kind) == ("ggcnn-cornell", "ggcnn", "official")
    assert official.title == "ggcnn-cornell · ggcnn-cornell.safetensors · official"
    assert (shipped.label, shipped.kind) == ("ggcnn", "shipped")
    with pytest.raises(PredictorError, match="ggcnn-cornell"):  # the error lists what is shipped
        load_instance("ggcnn-cornel")
