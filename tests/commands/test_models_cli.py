"""``cmacf-viz models`` and ``cmacf-viz convert`` through the real Typer app."""

from __future__ import annotations

import json
from pathlib import Path

from typer.testing import CliRunner

from cmacf_viz.cli import app
from cmacf_viz.models import list_models
from cmacf_viz.models.checkpoints import load_checkpoint

runner = CliRunner()
GRCONVNET = "checkpoints/grconvnet3-cornell-rgbd-ch16/epoch_17_iou_0.96"
GGCNN = "checkpoints/ggcnn-cornell/ggcnn_epoch_23_cornell_statedict.pt"


def test_models_json_lists_every_registered_name() -> None:
    res = runner.invoke(app, ["models", "--json"])
    assert res.exit_code == 0, res.output
    entries = json.loads(res.stdout)
    assert [e["name"] for e in entries] == list_models()
    by_name = {e["name"]: e for e in entries}
    assert by_name["grconvnet3"]["params"] == 1_900_900
    assert by_name["ggcnn"]["params"] == 62_420 and by_name["ggcnn"]["input_channels"] == 1
    assert by_name["cmacf"]["input_channels"] == 4 and by_name["cmacf-no-lgcr"]["stride"] == 4


def test_models_table() -> None:
    res = runner.invoke(app, ["models"])
    assert res.exit_code == 0
    lines = res.stdout.splitlines()
    assert lines[0].split()[:3] == ["name", "params", "in"]
    assert any(line.startswith("tf-grasp") and "6,812,112" in line for line in lines)


def test_convert_refuses_a_pickle_without_trust(shared_data: Path, tmp_path: Path) -> None:
    res = runner.invoke(app, ["convert", str(shared_data / GRCONVNET), str(tmp_path / "gr")])
    assert res.exit_code == 2
    assert (
        "refused" in res.stderr
        and "arbitrary code" in res.stderr
        and "--trust-pickle" in res.stderr
    )
    assert not list(tmp_path.iterdir())


def test_convert_writes_our_format(shared_data: Path, tmp_path: Path) -> None:
    res = runner.invoke(
        app, ["convert", str(shared_data / GRCONVNET), str(tmp_path / "gr"), "--trust-pickle"]
    )
    assert res.exit_code == 0, res.output
    assert (tmp_path / "gr.safetensors").is_file() and (tmp_path / "gr.json").is_file()
    model, card = load_checkpoint(tmp_path / "gr")
    assert card.model == "grconvnet3" and card.config["channel_size"] == 16
    res = runner.invoke(
        app, ["convert", str(shared_data / GGCNN), str(tmp_path / "gg.safetensors")]
    )
    assert res.exit_code == 0, res.output
    assert load_checkpoint(tmp_path / "gg")[1].model == "ggcnn"
    res = runner.invoke(
        app, ["convert", str(shared_data / GGCNN), str(tmp_path / "x"), "--model", "cmacf"]
    )
    assert res.exit_code == 1 and "not 'cmacf'" in res.stderr


def test_models_lists_the_checkpoints_usable_as_names(shared_data: Path, tmp_path: Path, monkeypatch) -> None:
    from cmacf_viz.models.legacy import convert
    from cmacf_viz.pipeline.zoo import ENV_VAR

    convert(shared_data / GGCNN, tmp_path / "ggcnn-cornell")
    monkeypatch.setenv(ENV_VAR, str(tmp_path))
    res = runner.invoke(app, ["models"])
    assert res.exit_code == 0, res.output
    assert any(line.split() == ["ggcnn-cornell", "(ggcnn,", "official)"] for line in res.stdout.splitlines())
