"""``inspect`` in parallel and its labels-only fast path give exactly the serial report."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

from cmacf_viz.cli import app
from cmacf_viz.data.jacquard import write_jacquard_scene
from cmacf_viz.data.labelfile import LabelFile
from cmacf_viz.data.open import open_dataset
from cmacf_viz.data.summary import (
    PARALLEL_MIN,
    clean_jacquard_count,
    merge_reports,
    report_sample,
    summarize,
)

N = PARALLEL_MIN + 16  # enough for the process pool to be used


@pytest.fixture(scope="module")
def messy(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """``N`` small Jacquard scenes, some broken in the ways real trees are."""
    root = tmp_path_factory.mktemp("messy")
    rng = np.random.default_rng(0)
    for k in range(N):
        g = np.column_stack([rng.uniform(10, 50, 4), rng.uniform(10, 40, 4), rng.uniform(-1, 1, 4),
                             rng.uniform(5, 20, 4), rng.uniform(2, 8, 4)])
        files = write_jacquard_scene(root, f"obj{k // 5:03d}", k % 5, rgb=rng.integers(0, 255, (48, 64, 3), dtype=np.uint8),
                                     perfect_depth=np.full((48, 64), 0.5, np.float32), grasps=g)
        lp = files["labels"]
        if k == 3:
            files["rgb"].write_bytes(b"not a png")  # a bad image: listed only when images are read
        elif k == 5:
            lp.write_bytes(lp.read_bytes() + b"1;2;nan;4;5\r\n")  # an invalid (NaN) grasp
        elif k == 7:
            lp.write_bytes(lp.read_bytes() + b"12;oops;3;4;5\r\n")  # a malformed line
        elif k == 9:
            lp.write_bytes(b"")  # an empty label file: the sample is bad
        elif k == 11:
            lp.unlink()  # no labels at all
        elif k == 13:
            lp.write_bytes(b"\r\n " + lp.read_bytes().replace(b";", b" ; ") + b"\r\n\r\n")  # odd but clean
        elif k == 15:
            lp.write_bytes(lp.read_bytes() + b"1;2;3;4;0\r\n")  # zero jaw: invalid, warned
    return root


@pytest.mark.parametrize("images", [False, True])
def test_parallel_equals_serial(messy: Path, images: bool) -> None:
    ds = open_dataset(messy)
    serial = summarize(ds, images=images, workers=1)
    seen: list[int] = []
    parallel = summarize(ds, images=images, workers=2, progress=seen.append)
    assert parallel == serial
    assert sum(seen) == N and len(seen) > 1, "progress is reported chunk by chunk"
    assert serial.samples == N and serial.labelled == N - 2  # the empty and the missing file
    assert {b["id"] for b in serial.bad_samples} == ({"3_obj000", "4_obj001"} if images else {"4_obj001"})
    assert serial.invalid_grasps == 3  # the NaN, the malformed and the zero-jaw line
    assert len(serial.warnings) == 3


def test_fast_labels_equal_the_lossless_parse(messy: Path) -> None:
    ds = open_dataset(messy)
    fast = merge_reports(ds, [report_sample(ds, i, images=False, fast=True) for i in range(len(ds))])
    slow = merge_reports(ds, [report_sample(ds, i, images=False, fast=False) for i in range(len(ds))])
    assert fast == slow
    assert fast.invalid_grasps >= 2 and fast.warnings


def test_fast_path_on_the_real_files(jacquard_samples: Path) -> None:
    for p in sorted(jacquard_samples.rglob("*_grasps.txt")):
        lf = LabelFile.read(p, "jacquard")
        assert clean_jacquard_count(p.read_bytes()) == lf.n_valid and lf.n_invalid == 0


_number = st.one_of(st.floats(-1e4, 1e4, allow_nan=False).map(lambda v: f"{v:.5g}"),
                    st.sampled_from(["0", "-0", "1e", "1e999", "nan", ".", "1.5e-3", "+2", "", "1 2", "x",
                                    "+.5", "0.000", "12.", "007.50", "-.25", "9" * 40]))
_sep = st.sampled_from([";", " ;", "; ", ";;", ",", "\t;"])
_line = st.builds(lambda f, s, pad: pad + s.join(f) + pad, st.lists(_number, min_size=3, max_size=6), _sep,
                  st.sampled_from(["", " ", "\t", "\r", "\x0c"]))


@settings(max_examples=300, deadline=None)
@given(st.lists(st.one_of(_line, st.just("")), max_size=8), st.sampled_from(["\n", "\r\n"]))
def test_fast_count_never_disagrees_with_labelfile(lines: list[str], nl: str) -> None:
    data = nl.join(lines).encode()
    count = clean_jacquard_count(data)
    if count is None:
        return  # the caller parses such a file losslessly
    lf = LabelFile.parse(data.decode(), "x_grasps.txt", "jacquard")
    assert (lf.n_valid, lf.n_invalid, lf.warnings) == (count, 0, [])


def test_inspect_json_is_the_same_with_workers_and_progress(messy: Path) -> None:
    runner = CliRunner()
    one = runner.invoke(app, ["inspect", str(messy), "--json", "--workers", "1", "--no-progress"])
    two = runner.invoke(app, ["inspect", str(messy), "--json", "--workers", "2", "--progress"])
    assert one.exit_code == two.exit_code == 0, two.output
    assert json.loads(two.stdout) == json.loads(one.stdout)
    assert two.stdout == one.stdout
    assert f"{N}/{N}" in two.stderr and "2 workers" in two.stderr, "a progress bar on stderr"
    assert one.stderr == ""
