"""Sharded ``eval``: 2 gloo ranks under torchrun give the rows and summary of 1 process; a rank
killed mid-run leaves nothing a merge trusts, and a rerun completes without duplicates;
``--workers``; several instances in one run; the label overlay counts."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
from box_scenes import make_box_scenes
from typer.testing import CliRunner

from cmacf_viz.cli import app
from cmacf_viz.results import duplicate_keys, read_results

runner = CliRunner()
#: wall-clock figures: they differ between any two runs, sharded or not
WALL_CLOCK = ("latency_ms", "timing_s", "images_per_s_excluding_forward",
              "images_per_s_excluding_forward_and_load")


@pytest.fixture(scope="module")
def boxes(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return make_box_scenes(tmp_path_factory.mktemp("evalboxes"), n=20)


@pytest.fixture
def env(tmp_path: Path) -> dict[str, str]:
    # a private XDG dir: no label overlay from another test or session leaks in
    return {**os.environ, "OMP_NUM_THREADS": "1", "CUDA_VISIBLE_DEVICES": "", "XDG_DATA_HOME": str(tmp_path / "xdg")}


def _eval_args(data: Path, out: Path, *extra: str) -> list[str]:
    return ["eval", "--model", "ggcnn", "--data", str(data), "--out", str(out), "--part-size", "3",
            "--batch-size", "1", "--no-progress", *extra]


def _torchrun(args: list[str], env: dict[str, str], n: int = 2) -> subprocess.CompletedProcess[str]:
    """``torchrun --standalone --nproc-per-node N --no-python cmacf-viz eval ...``, as documented."""
    script = Path(sys.executable).with_name("cmacf-viz")
    prog = ["--no-python", str(script)] if script.is_file() else ["-m", "cmacf_viz.cli"]
    cmd = [sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc-per-node", str(n),
           *prog, *args]
    return subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=300)


def _single(args: list[str], env: dict[str, str]) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "cmacf_viz.cli", *args], env=env, capture_output=True,
                          text=True, timeout=300)


def _sorted_rows(out: Path) -> str:
    """The rows sorted by (label, index), as JSON text (NaN compares equal to NaN there)."""
    t = pq.read_table(out / "per_sample.parquet")
    return json.dumps(sorted(t.to_pylist(), key=lambda r: (r["model_label"], r["index"])))


def _bytes(out: Path) -> bytes:
    return (out / "per_sample.parquet").read_bytes()


def _summary(out: Path) -> dict:
    s = json.loads((out / "summary.json").read_text())
    for k in WALL_CLOCK:
        s.pop(k)
    for m in s["models"].values():
        m.pop("dir", None)
    return s


@pytest.mark.slow
def test_two_gloo_ranks_match_one_process_and_survive_a_killed_rank(boxes: Path, tmp_path: Path, env) -> None:
    one, two, killed = tmp_path / "one", tmp_path / "two", tmp_path / "killed"
    r1 = _single(_eval_args(boxes, one), env)
    assert r1.returncode == 0, r1.stderr[-3000:]
    assert "labels: original files" in r1.stderr
    r2 = _torchrun(_eval_args(boxes, two), env)
    assert r2.returncode == 0, r2.stdout[-3000:] + r2.stderr[-3000:]
    run = json.loads((two / "eval_run.json").read_text())
    assert run["world_size"] == 2 and run["parts_total"] == 7  # 20 samples in parts of 3
    assert _sorted_rows(one) == _sorted_rows(two)
    # byte-identical: the same table in the same canonical order, the same file
    assert _bytes(one) == _bytes(two)
    assert _summary(one) == _summary(two)
    assert pq.read_table(one / "per_sample.parquet").num_rows == 20

    # rank 1 is SIGKILLed while writing its second part: torchrun fails, no results are written
    bad = _torchrun(_eval_args(boxes, killed), {**env, "CMACF_VIZ_EVAL_KILL_AFTER_PARTS": "1:1"})
    assert bad.returncode != 0
    assert not (killed / "per_sample.parquet").exists() and not (killed / "summary.json").exists()
    parts_dir = next((killed / ".parts").iterdir())
    left = sorted(p.name for p in parts_dir.iterdir())
    assert any(n.endswith(".tmp") for n in left)  # the half-written part, never renamed
    written = [n for n in left if n.startswith("part_")]
    assert 1 <= len(written) < 7
    again = _torchrun(_eval_args(boxes, killed), env)
    assert again.returncode == 0, again.stderr[-3000:]
    assert "resuming:" in again.stderr and "already written" in again.stderr
    assert not [p for p in parts_dir.iterdir() if p.name.endswith(".tmp")]
    table = pq.read_table(killed / "per_sample.parquet")
    assert duplicate_keys(table) == [] and table.num_rows == 20
    assert _bytes(killed) == _bytes(one)
    assert _summary(killed) == _summary(one)


@pytest.mark.slow
def test_workers_and_a_rerun_that_skips_everything(boxes: Path, tmp_path: Path, monkeypatch, env) -> None:
    for k in ("XDG_DATA_HOME", "OMP_NUM_THREADS"):
        monkeypatch.setenv(k, env[k])
    out = tmp_path / "w"
    r = runner.invoke(app, _eval_args(boxes, out, "--workers", "2", "--threads", "1"))
    assert r.exit_code == 0, r.output
    assert json.loads((out / "eval_run.json").read_text())["world_size"] == 2
    ref = tmp_path / "ref"
    assert runner.invoke(app, _eval_args(boxes, ref)).exit_code == 0
    assert _bytes(out) == _bytes(ref)
    # the same arguments again: every part is found, nothing is recomputed
    r = runner.invoke(app, _eval_args(boxes, out))
    assert r.exit_code == 0, r.output
    assert "7 of 7 parts (20 samples) already written" in r.output
    assert json.loads((out / "eval_run.json").read_text())["parts_rank0"]["computed"] == 0
    assert _bytes(out) == _bytes(ref)


def test_several_instances_in_one_run(boxes: Path, tmp_path: Path, monkeypatch, env) -> None:
    monkeypatch.setenv("XDG_DATA_HOME", env["XDG_DATA_HOME"])
    ck = Path(__file__).resolve().parents[2] / "model" / "ggcnn.safetensors"
    out = tmp_path / "sweep"
    r = runner.invoke(app, ["eval", "--model", "ggcnn", "--model", f"ggcnn={ck}@again", "--data", str(boxes),
                            "--out", str(out), "--limit", "6", "--no-progress"])
    assert r.exit_code == 0, r.output
    res = read_results(out)
    assert res.labels == ["ggcnn", "again"] and len(res) == 12
    a, b = res.rows_of("ggcnn"), res.rows_of("again")
    # the same weights under two labels: the same numbers
    np.testing.assert_array_equal(res.columns["best_iou"][a], res.columns["best_iou"][b])
    assert res.checkpoint_hash("ggcnn") == res.checkpoint_hash("again")
    assert (out / "models" / "again" / "per_sample.csv").is_file()
    s = json.loads((out / "summary.json").read_text())
    assert s["instances"] == ["ggcnn", "again"] and s["ids_hash"] and s["label_source"] == "original"
    r = runner.invoke(app, ["eval", "--model", "ggcnn", "--model", "ggcnn", "--checkpoint", str(ck),
                            "--data", str(boxes), "--out", str(out)])
    assert r.exit_code != 0 and "NAME=CHECKPOINT@LABEL" in r.output


def test_eval_reports_the_edited_result_without_an_export(tmp_path: Path, monkeypatch) -> None:
    from cmacf_viz.data.open import open_dataset
    from cmacf_viz.labels.store import LabelStore

    monkeypatch.setenv("XDG_DATA_HOME", str(tmp_path / "xdg"))
    data = make_box_scenes(tmp_path / "boxes", n=4)
    before = tmp_path / "before"
    r = runner.invoke(app, ["eval", "-m", "ggcnn", "-d", str(data), "-o", str(before), "--no-progress"])
    assert r.exit_code == 0, r.output
    res = read_results(before)
    miss = int(np.flatnonzero(~res.columns["pass@0.25"])[0])
    sid = str(res.columns["sample_id"][miss])
    top = res.grasps(miss)[0]  # x, y, angle, width (opening), length (jaw), quality
    # the editor's correction: the model's own top grasp becomes GT (so it must now pass)
    with LabelStore(open_dataset(data)) as store:
        snap = store.snapshot(sid)
        store.edit(sid, {"kind": "add", "grasp": [float(v) for v in top[:5]], "source": "test"}, snap.version)
    after = tmp_path / "after"
    r = runner.invoke(app, ["eval", "-m", "ggcnn", "-d", str(data), "-o", str(after), "--no-progress"])
    assert r.exit_code == 0, r.output
    assert "labels: overlay" in r.output and "1 edited sample" in r.output
    edited = read_results(after)
    assert bool(edited.columns["pass@0.25"][miss]) and edited.columns["reason"][miss] == "ok"
    assert edited.columns["n_gt"][miss] == res.columns["n_gt"][miss] + 1
    s = json.loads((after / "summary.json").read_text())
    assert s["label_source"].startswith("overlay:") and s["ids_hash"] == res.summary["ids_hash"]
    # --labels original: the files on disk, as before the edit
    orig = tmp_path / "orig"
    r = runner.invoke(app, ["eval", "-m", "ggcnn", "-d", str(data), "-o", str(orig), "--labels", "original",
                            "--no-progress"])
    assert r.exit_code == 0 and "labels: original" in r.output
    assert _bytes(orig) == _bytes(before)
    # the same output folder after the edit is not served from the stale parts
    r = runner.invoke(app, ["eval", "-m", "ggcnn", "-d", str(data), "-o", str(before), "--no-progress"])
    assert r.exit_code == 0 and "already written" not in r.output
    assert bool(read_results(before).columns["pass@0.25"][miss])
