"""A malformed line in a real label file: the other grasps load, the line is a finding naming
file:line, a save after another edit keeps it byte for byte at its place, and a fix replaces it
through the journaled store. Real Jacquard and Cornell files, copied into tmp_path."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from cmacf_viz.cli import app
from cmacf_viz.data.cornell import CornellDataset
from cmacf_viz.data.jacquard import JacquardDataset
from cmacf_viz.data.labelfile import LabelFile
from cmacf_viz.labels.history import History
from cmacf_viz.labels.lint import lint_path
from cmacf_viz.labels.state import EditRejected
from cmacf_viz.labels.store import LabelStore

BAD_JACQUARD = "470.14815;253.89551;68.2615;oops;25.5"


def _lines(p: Path) -> list[bytes]:
    return p.read_bytes().splitlines(keepends=True)


@pytest.fixture()
def jacquard_copy(jacquard_samples: Path, tmp_path: Path) -> tuple[Path, Path, bytes]:
    """One real object folder with line 3 of view 0's grasps.txt corrupted."""
    obj = sorted(p for p in jacquard_samples.iterdir() if p.is_dir())[0]
    root = tmp_path / "jq"
    shutil.copytree(obj, root / obj.name)
    for p in (root / obj.name).iterdir():
        p.chmod(0o644)
    labels = root / obj.name / f"0_{obj.name}_grasps.txt"
    lines = _lines(labels)
    bad = BAD_JACQUARD.encode() + b"\r\n"
    assert lines[2].endswith(b"\r\n") and lines[2] != bad
    lines[2] = bad
    labels.write_bytes(b"".join(lines))
    return root, labels, bad


def test_jacquard_bad_line_keeps_the_good_part(jacquard_copy: tuple[Path, Path, bytes], tmp_path: Path) -> None:
    root, labels, bad = jacquard_copy
    n_lines = len(_lines(labels))
    ds = JacquardDataset(root)
    assert ds.scan(images=False) == [] and ds.scan() == []  # no longer a bad sample
    sid = labels.name.removesuffix("_grasps.txt")
    s = ds.load(ds.ids.index(sid))
    assert len(s.grasps) == n_lines and s.n_invalid == 1 and np.isnan(s.grasps[2]).all()
    assert np.isfinite(np.delete(s.grasps, 2, axis=0)).all()
    (w,) = [w for w in s.warnings if "oops" in w]
    assert w.startswith(f"{labels}:3: not a number: 'oops'")

    with LabelStore(ds, tmp_path / "ov") as store:
        assert [(k, f.line, f.text) for k, f in store.findings(sid)] == [(2, 3, BAD_JACQUARD)]
        store.edit(sid, {"kind": "set", "index": 0, "fields": {"x": 480.0}}, 0, "t")
        store.edit(sid, {"kind": "delete", "index": 5}, 1, "t")
        out = store.target_path(sid)
        written = _lines(out)
        assert written[2] == bad and len(written) == n_lines - 1  # byte for byte, same place
        assert written[0].startswith(b"480.0;") and written[3:5] == _lines(labels)[3:5]
        with pytest.raises(EditRejected, match="not a valid jacquard entry"):
            store.fix_line(sid, 2, "470.1;253.9;68.3;no;25.5", 2, "t")
        assert _lines(out)[2] == bad  # a rejected fix writes nothing
        ack = store.fix_line(sid, 2, "470.14815;253.89551;68.2615;25.5;25.5", 2, "t")
        assert ack.record.op["kind"] == "replace" and ack.record.op["fix_line"] == 3
        assert _lines(out)[2] == b"470.14815;253.89551;68.2615;25.5;25.5\r\n"
        assert store.findings(sid) == []
        History(store).undo("t")  # undoing the fix brings the bad line back, byte for byte
        assert _lines(out)[2] == bad and [f.line for _, f in store.findings(sid)] == [3]
        History(store).redo("t")
        assert _lines(out)[2] == b"470.14815;253.89551;68.2615;25.5;25.5\r\n"
    with LabelStore(ds, tmp_path / "ov") as again:  # the fix is in the journal: it survives
        assert again.findings(sid) == [] and again.snapshot(sid).version == 5
    assert labels.read_bytes().splitlines(keepends=True)[2] == bad  # the dataset is untouched (overlay)


@pytest.fixture()
def cornell_copy(shared_data: Path, tmp_path: Path) -> tuple[Path, Path]:
    """A small Cornell layout: the real pcd0132cpos.txt (20 lines, 2 NaN rectangles) with the
    real pcd0100 image pair as its RGB-D; line 6 corrupted."""
    scene = tmp_path / "cornell" / "01"
    scene.mkdir(parents=True)
    src = shared_data / "cornell-format" / "pcd0132cpos.txt"
    imgs = shared_data / "cornell-images" / "01"
    shutil.copyfile(imgs / "pcd0100r.png", scene / "pcd0132r.png")
    shutil.copyfile(imgs / "pcd0100d.tiff", scene / "pcd0132d.tiff")
    shutil.copyfile(src, scene / "pcd0132cpos.txt.orig")  # not a label file name: ignored by the reader
    lines = _lines(src)
    lines[5] = b"271 3l4 \n"
    cpos = scene / "pcd0132cpos.txt"
    cpos.write_bytes(b"".join(lines))
    return scene.parent, cpos


def test_cornell_bad_corner_spoils_only_its_rectangle(cornell_copy: tuple[Path, Path], tmp_path: Path) -> None:
    root, cpos = cornell_copy
    original = _lines(cpos)
    ds = CornellDataset(root)
    assert ds.scan() == []
    s = ds.load(0)
    # 5 rectangles: #1 (lines 5-8) is the bad one, #2 and #3 are the file's own NaN rectangles.
    assert len(s.grasps) == 5 and np.isfinite(s.grasps[[0, 4]]).all() and np.isnan(s.grasps[[1, 2, 3]]).all()
    assert any(w.startswith(f"{cpos}:6: not a number: '3l4'") for w in s.warnings)
    lf = LabelFile.read(cpos)
    assert [(f.line, f.entry) for f in lf.findings] == [(6, 1)]
    with LabelStore(ds, tmp_path / "ov") as store:
        store.edit(s.id, {"kind": "set", "index": 0, "fields": {"x": 300.0}}, 0, "t")
        store.edit(s.id, {"kind": "delete", "index": 3}, 1, "t")
        written = _lines(store.target_path(s.id))
        assert written[4:8] == original[4:8]  # the whole spoilt rectangle, byte for byte
        assert written[8:12] == original[8:12] and len(written) == 16
        ack = store.fix_line(s.id, 1, "270 288.92\n271 314\n296 313\n295 287.92", 2, "t")
        assert ack.file_written
        fixed = _lines(store.target_path(s.id))
        # Written as typed, in the old lines' whitespace and terminators: here the original bytes.
        assert fixed[4:8] == _lines(root / "01" / "pcd0132cpos.txt.orig")[4:8] and fixed[8:] == written[8:]
        back = LabelFile.read(store.target_path(s.id))
        assert back.findings == [] and back.n_valid == 3
        # A later edit of that rectangle re-writes it like any other (the typed text no longer holds).
        store.edit(s.id, {"kind": "set", "index": 1, "fields": {"x": 290.0}}, 3, "t")
        moved = _lines(store.target_path(s.id))
        assert moved[4:8] != fixed[4:8] and moved[8:] == fixed[8:]
        assert abs(LabelFile.read(store.target_path(s.id)).grasps()[1, 0] - 290.0) < 0.01


def test_lint_lists_every_finding(jacquard_copy: tuple[Path, Path, bytes], cornell_copy: tuple[Path, Path],
                                  tmp_path: Path) -> None:
    root, labels, _ = jacquard_copy
    lines = _lines(labels)
    lines[7] = b"1;2;3;4\r\n"
    labels.write_bytes(b"".join(lines))
    shutil.copytree(cornell_copy[0] / "01", root / "01")
    found = lint_path(root)
    bad = sorted((f.file.rsplit("/", 1)[-1], f.line) for f in found if f.kind == "parse-error")
    assert bad == [(labels.name, 3), (labels.name, 8), ("pcd0132cpos.txt", 6)]
    assert {f.kind for f in found if f.file.endswith("cpos.txt")} >= {"parse-error", "nan"}
    res = CliRunner().invoke(app, ["labels", "lint", str(root)])
    assert res.exit_code == 0, res.output
    assert f"{labels.parent.name}/{labels.name}:8: parse-error: expected 5 fields" in res.stdout
    assert "01/pcd0132cpos.txt:6: parse-error: not a number: '3l4'" in res.stdout


def test_lint_on_a_folder_without_labels_exits_2(tmp_path: Path) -> None:
    (tmp_path / "empty" / "sub").mkdir(parents=True)
    (tmp_path / "empty" / "notes.txt").write_text("not a label file\n")
    res = CliRunner().invoke(app, ["labels", "lint", str(tmp_path / "empty")])
    assert res.exit_code == 2
    assert res.stderr.strip().splitlines() == [f"error: {tmp_path / 'empty'}: no label files found (Cornell "
                                               "pcd*cpos.txt, Jacquard *_grasps.txt or frames *.txt with the "
                                               "cmacf-viz header)"]
