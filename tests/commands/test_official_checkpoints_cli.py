"""The official checkpoints straight into ``eval``, ``predict`` and ``record`` (no conversion):
a GG-CNN state dict loads as it is, the GR-ConvNet 2020 module pickle only with --trust-pickle,
and each kind of bad file gets its own one-line message. Real files, real models, real CLI."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest
from typer.testing import CliRunner

from cmacf_viz.cli import app

GGCNN = "checkpoints/ggcnn-cornell/ggcnn_epoch_23_cornell_statedict.pt"
GRCONVNET = "checkpoints/grconvnet3-cornell-rgbd-ch16/epoch_17_iou_0.96"

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "record"))


class _Flat:
    """A CLI result whose ``output`` is one line: typer's error box wraps long paths."""

    def __init__(self, result) -> None:
        self.exit_code = result.exit_code
        text = "".join(ch for ch in result.output if ch not in "╭╮╰╯─│")
        self.output = " ".join(text.split())


def _run(args: list[str]) -> _Flat:
    return _Flat(CliRunner(env={"COLUMNS": "2000"}).invoke(app, args))


def test_eval_takes_the_official_ggcnn_state_dict(shared_data, jacquard_samples, tmp_path) -> None:
    ckpt = shared_data / GGCNN
    out = tmp_path / "ev"
    r = _run(["eval", "--model", "ggcnn", "--checkpoint", str(ckpt), "--label", "ggcnn-official",
              "--data", str(jacquard_samples), "--out", str(out), "--limit", "3", "--no-progress",
              "--batch-size", "3"])
    assert r.exit_code == 0, r.output
    assert "ggcnn-official on 3 samples" in r.output
    summary = json.loads((out / "summary.json").read_text())
    assert "ggcnn-official" in json.dumps(summary) and ckpt.name in json.dumps(summary)


def test_eval_takes_the_grconvnet_pickle_only_with_trust(shared_data, jacquard_samples, tmp_path) -> None:
    ckpt = shared_data / GRCONVNET
    base = ["eval", "--model", "grconvnet3", "--checkpoint", str(ckpt), "--data", str(jacquard_samples),
            "--limit", "2", "--no-progress", "--batch-size", "2"]
    refused = _run([*base, "--out", str(tmp_path / "no")])
    assert refused.exit_code != 0
    assert "pickled torch module" in refused.output and "--trust-pickle" in refused.output
    assert "cmacf-viz convert" in refused.output and ckpt.name in refused.output
    assert not (tmp_path / "no" / "summary.json").exists()
    ok = _run([*base, "--out", str(tmp_path / "yes"), "--trust-pickle"])
    assert ok.exit_code == 0, ok.output
    assert "grconvnet3 on 2 samples" in ok.output
    assert (tmp_path / "yes" / "summary.json").is_file()


def test_predict_takes_both_official_files(shared_data, jacquard_samples, tmp_path) -> None:
    r = _run(["predict", str(jacquard_samples), "--model", "ggcnn", "--checkpoint", str(shared_data / GGCNN),
              "--out", str(tmp_path / "gg"), "--limit", "1", "--label", "gg-official"])
    assert r.exit_code == 0, r.output
    doc = json.loads(next((tmp_path / "gg").glob("*.json")).read_text())
    assert doc["model"] == "gg-official" and doc["checkpoint"].endswith(Path(GGCNN).name)
    assert len(doc["grasps"]) >= 1

    gr = shared_data / GRCONVNET
    refused = _run(["predict", str(jacquard_samples), "--model", "grconvnet3", "--checkpoint", str(gr),
                    "--out", str(tmp_path / "gr-no"), "--limit", "1"])
    assert refused.exit_code != 0
    assert "pickled torch module" in refused.output and "--trust-pickle" in refused.output
    r = _run(["predict", str(jacquard_samples), "--model", "grconvnet3", "--checkpoint", str(gr),
              "--out", str(tmp_path / "gr"), "--limit", "1", "--trust-pickle"])
    assert r.exit_code == 0, r.output
    doc = json.loads(next((tmp_path / "gr").glob("*.json")).read_text())
    assert doc["model"] == "grconvnet3" and doc["checkpoint"].endswith(gr.name)


def test_missing_and_wrong_network_files_get_their_own_messages(shared_data, jacquard_samples, tmp_path) -> None:
    missing = tmp_path / "nope" / "epoch_3.pt"
    r = _run(["predict", str(jacquard_samples), "--model", "ggcnn", "--checkpoint", str(missing),
              "--out", str(tmp_path / "a"), "--limit", "1"])
    assert r.exit_code != 0 and "checkpoint not found" in r.output and "epoch_3.pt" in r.output
    r = _run(["predict", str(jacquard_samples), "--model", "grconvnet3", "--checkpoint", str(shared_data / GGCNN),
              "--out", str(tmp_path / "b"), "--limit", "1"])
    assert r.exit_code != 0
    assert "holds a 'ggcnn' checkpoint, not 'grconvnet3'" in r.output
    assert "not found" not in r.output and "pickled" not in r.output


def test_record_writes_one_subtree_per_instance_of_one_network(shared_data, jacquard_samples, tmp_path) -> None:
    from record_utils import read_rrd, rows_by_sample

    from cmacf_viz.record import layout as L

    out = tmp_path / "two.rrd"
    r = _run(["record", "--data", str(jacquard_samples), "--model", "ggcnn",
              "--model", f"ggcnn={shared_data / GGCNN}", "--random-init", "--limit", "2", "--no-progress",
              str(out)])
    assert r.exit_code == 0, r.output
    second = "ggcnn·ggcnn_epoch_23_cornell_statedict"
    assert "ggcnn: @0.25:" in r.output and f"{second}: @0.25:" in r.output
    _, tables = read_rrd(out)
    for label in ("ggcnn", second):
        assert sorted(rows_by_sample(tables[L.model_grasps(label)], "LineStrips2D:strips")) == [0, 1]
        assert sorted(rows_by_sample(tables[L.model_gt(label)], "LineStrips2D:strips")) == [0, 1]
        assert L.summary_accuracy(label, 0.25) in tables
        latency = rows_by_sample(tables[L.model_metric(label, "latency_ms")], "Scalars:scalars")
        assert sorted(latency) == [0, 1] and all(0 < v[0] < 60_000 for v in latency.values())
    roots = {e.split("/")[2] for e in tables if e.startswith("/models/")}
    assert roots == {"ggcnn", L.model_root(second).split("/")[2]}
    # the two instances predict differently (untrained vs the official weights)
    a = rows_by_sample(tables[L.model_grasps("ggcnn")], "LineStrips2D:strips")[0]
    b = rows_by_sample(tables[L.model_grasps(second)], "LineStrips2D:strips")[0]
    assert str(a) != str(b)


@pytest.mark.parametrize("spec", ["ggcnn=@x", "ggcnn@a/b"])
def test_record_refuses_bad_specs(jacquard_samples, tmp_path, spec) -> None:
    r = _run(["record", "--data", str(jacquard_samples), "--model", spec, str(tmp_path / "x.rrd")])
    assert r.exit_code != 0 and spec in r.output


def test_serve_and_record_refuse_the_pickle_without_trust(shared_data, jacquard_samples, tmp_path) -> None:
    """The same one-line refusal at start, before any server or recording exists."""
    gr = shared_data / GRCONVNET
    r = _run(["serve", "--data", str(jacquard_samples), "--no-record", "--port", "0",
              "--model", "grconvnet3", "--model", f"grconvnet3={gr}"])
    assert r.exit_code == 2
    assert "pickled torch module" in r.output and "--trust-pickle" in r.output and gr.name in r.output
    out = tmp_path / "x.rrd"
    r = _run(["record", "--data", str(jacquard_samples), "--model", f"grconvnet3={gr}@official", str(out)])
    assert r.exit_code != 0 and "--trust-pickle" in r.output and not out.exists()
