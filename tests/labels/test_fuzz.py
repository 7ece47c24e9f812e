"""Fuzz the label readers and the edit path: malformed input never crashes with anything but a
typed error, and a rejected edit changes no file."""

from __future__ import annotations

import shutil
import tempfile
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from labelhelp import JACQUARD_OBJECT, tree_bytes

from cmacf_viz.data.labelfile import LabelFile
from cmacf_viz.data.sample import DataError
from cmacf_viz.labels.lint import lint_file
from cmacf_viz.labels.state import EditRejected
from cmacf_viz.labels.store import LabelStore, StaleEdit
from cmacf_viz.labels.tree import LabelTree

JAC = f"{JACQUARD_OBJECT}/0_{JACQUARD_OBJECT}"

number = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.integers(-10**12, 10**12),
                   st.sampled_from(["1.5", "", "x", None, [], {}, True]))
line_text = st.one_of(
    st.text(max_size=40),
    st.lists(st.sampled_from(["1", "2.5", "-3", "NaN", "nan", "inf", "1e308", " ", ";", "\t", "\r", "x"]),
             max_size=8).map("".join),
)


@settings(max_examples=150, deadline=None)
@given(lines=st.lists(line_text, max_size=12), fmt=st.sampled_from(["cornell", "jacquard", "frames"]))
def test_readers_raise_only_typed_errors(lines: list[str], fmt: str) -> None:
    text = "\n".join(lines)
    try:
        lf = LabelFile.parse(text, Path("fuzz.txt"), fmt, allow_empty=True)
    except DataError:
        return
    assert lf.render() == text  # what parses, renders back byte-identical
    lint_dir = Path(tempfile.mkdtemp())
    try:
        p = lint_dir / ("pcd0000cpos.txt" if fmt == "cornell" else "x.txt")
        p.write_text(text, encoding="utf-8", newline="")
        lint_file(p, fmt)  # must not raise
    finally:
        shutil.rmtree(lint_dir)


op_strategy = st.one_of(
    st.fixed_dictionaries({"kind": st.just("set"), "index": st.one_of(st.integers(-3, 200), number),
                           "fields": st.dictionaries(st.sampled_from(["x", "y", "angle", "opening", "jaw", "z"]),
                                                     number, max_size=3)}),
    st.fixed_dictionaries({"kind": st.sampled_from(["add", "accept"]),
                           "grasp": st.lists(number, min_size=0, max_size=6)}),
    st.fixed_dictionaries({"kind": st.sampled_from(["delete", "duplicate"]), "index": st.one_of(st.integers(-3, 200), number)}),
    st.fixed_dictionaries({"kind": st.just("review"), "comment": st.one_of(st.text(max_size=20), number)}),
    # Jaw-group ops (core/jawgroups.py): index lists, shared fields, a jaw scale.
    st.fixed_dictionaries({"kind": st.just("set_group"),
                           "indices": st.one_of(st.lists(st.integers(-3, 130), max_size=6), number),
                           "fields": st.dictionaries(st.sampled_from(["x", "y", "angle", "opening", "jaw"]),
                                                     number, max_size=3),
                           "jaw_scale": st.one_of(st.none(), number)}),
    st.fixed_dictionaries({"kind": st.just("delete_group"),
                           "indices": st.one_of(st.lists(st.integers(-3, 130), max_size=6), number)}),
    st.dictionaries(st.text(max_size=5), number, max_size=3),
)


@pytest.fixture(scope="module")
def fuzz_root(tmp_path_factory: pytest.TempPathFactory, jacquard_samples: Path) -> Path:
    root = tmp_path_factory.mktemp("fuzzdata")
    src = jacquard_samples / JACQUARD_OBJECT / f"0_{JACQUARD_OBJECT}_grasps.txt"
    (root / JACQUARD_OBJECT).mkdir()
    shutil.copyfile(src, root / f"{JAC}_grasps.txt")
    return root


@settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(ops=st.lists(op_strategy, min_size=1, max_size=4), stale=st.booleans())
def test_edit_path_rejects_without_writing(fuzz_root: Path, ops: list[dict], stale: bool) -> None:
    work = Path(tempfile.mkdtemp())
    try:
        with LabelStore(LabelTree(fuzz_root), work / "ov") as s:
            for op in ops:
                snap = s.snapshot(JAC)
                files = tree_bytes(work)
                try:
                    ack = s.edit(JAC, op, snap.version - 1 if stale else snap.version, "fuzz")
                except (EditRejected, StaleEdit):
                    assert tree_bytes(work) == files  # no label file or journal byte changed
                    assert s.snapshot(JAC).version == snap.version
                    continue
                lf = LabelFile.read(s.target_path(JAC))  # what was accepted is a valid file
                assert len(lf) == len(ack.snapshot.state)
    finally:
        shutil.rmtree(work)
