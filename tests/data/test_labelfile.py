"""The lossless label codec: real files byte for byte, edits touch only their lines, and every
kind of bad label file is a LabelParseError naming file and line."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from datagen import grasps_fixture
from hypothesis import given, settings
from hypothesis import strategies as st

from cmacf_viz.data.labelfile import FRAMES_HEADER, LabelFile, parse_entry_text, split_lines
from cmacf_viz.data.sample import LabelParseError, MissingFileError


@pytest.fixture(scope="module")
def nan_cpos(shared_data: Path) -> Path:
    return shared_data / "cornell-format" / "pcd0132cpos.txt"


def jacquard_label_files(root: Path) -> list[Path]:
    files = sorted(root.rglob("*_grasps.txt"))
    assert files, f"no grasps.txt under {root}"
    return files


# -- real files -----------------------------------------------------------------------------------
def test_nan_cpos_round_trips_byte_identical(nan_cpos: Path) -> None:
    lf = LabelFile.read(nan_cpos)
    assert lf.format == "cornell"
    assert lf.render().encode() == nan_cpos.read_bytes()
    assert [e.first_line for e in lf.entries] == [1, 5, 9, 13, 17]
    assert [e.valid for e in lf.entries] == [True, True, False, False, True]
    g = lf.grasps()
    assert g.shape == (5, 5)
    assert np.isnan(g[2]).all() and np.isnan(g[3]).all() and np.isfinite(g[[0, 1, 4]]).all()
    assert len(lf.warnings) == 2
    assert lf.warnings[0].startswith(f"{nan_cpos}:9: ") and lf.warnings[1].startswith(f"{nan_cpos}:13: ")
    # The first rectangle as GR-ConvNet reads it: centre = mean of corners, opening = |p1 - p0|.
    corners = np.array([[283, 286.999], [284, 315], [313, 314], [312, 285.999]])
    assert np.allclose(g[0, :2], corners.mean(axis=0))
    assert np.isclose(g[0, 3], np.hypot(*(corners[1] - corners[0])))
    assert np.allclose(lf.entries[0].corners, corners)


def test_nan_cpos_edit_keeps_untouched_lines_and_invalid_groups(nan_cpos: Path) -> None:
    lf = LabelFile.read(nan_cpos)
    moved = lf.grasps()[1] + np.array([2.0, 0, 0, 0, 0])
    out = lf.with_changes(replace={1: moved})
    old, new = split_lines(lf.render()), split_lines(out.render())
    assert len(old) == len(new)
    changed = [k for k, (a, b) in enumerate(zip(old, new, strict=True)) if a != b]
    assert changed == [4, 5, 6, 7]  # exactly the 4 lines of entry 1 (lines 5-8)
    # trailing-space pattern of the original lines kept: "x y \n" x3, then "x y\n"
    assert all(new[k].endswith(" \n") for k in (4, 5, 6)) and not new[7].endswith(" \n")
    assert np.allclose(out.grasps()[1], moved, atol=2e-3)
    assert out.n_invalid == 2 and len(out.warnings) == 2


def test_jacquard_files_round_trip_and_writer_reproduces_every_line(jacquard_samples: Path) -> None:
    total = 0
    for path in jacquard_label_files(jacquard_samples):
        lf = LabelFile.read(path)
        assert lf.format == "jacquard" and lf.newline == "\r\n"
        assert lf.render().encode() == path.read_bytes()
        # Written from the parsed grasps, every original line comes back identical.
        again = LabelFile.from_grasps(path, "jacquard", lf.grasps())
        assert again.render().encode() == path.read_bytes()
        total += len(lf)
    assert total == 1607


def test_jacquard_angle_sign(jacquard_samples: Path) -> None:
    path = jacquard_label_files(jacquard_samples)[0]
    first = path.read_text().splitlines()[0].split(";")
    g = LabelFile.read(path).grasps()[0]
    assert np.isclose(g[2], -np.deg2rad(float(first[2])))
    assert np.allclose(g[[0, 1, 3, 4]], [float(first[0]), float(first[1]), float(first[3]), float(first[4])])


def test_jacquard_edits_touch_only_their_lines(jacquard_samples: Path) -> None:
    path = jacquard_label_files(jacquard_samples)[0]
    lf = LabelFile.read(path)
    g = lf.grasps()
    new_grasp = np.array([100.0, 200.0, 0.25, 30.0, 12.0])
    out = lf.with_changes(replace={3: new_grasp}, delete={0, 7}, append=[new_grasp])
    old, new = split_lines(lf.render()), split_lines(out.render())
    expected = [ln for k, ln in enumerate(old) if k not in (0, 7)]
    expected[2] = "100.0;200.0;-14.3239;30.0;12.0\r\n"  # old line 4 is now the third
    expected.append("100.0;200.0;-14.3239;30.0;12.0\r\n")
    assert new == expected
    assert len(out) == len(lf) - 1
    assert np.allclose(out.grasps()[0], g[1])
    # Replacing an entry with its own grasp changes nothing.
    assert lf.with_changes(replace={5: g[5]}).render() == lf.render()


# -- generated files ------------------------------------------------------------------------------
def test_frames_format_round_trip(tmp_path: Path) -> None:
    g = grasps_fixture(4)
    lf = LabelFile.from_grasps(tmp_path / "a_grasps.txt", "frames", g)
    path = lf.write()
    text = path.read_text()
    assert text.splitlines()[0] == FRAMES_HEADER
    back = LabelFile.read(path)
    assert back.format == "frames" and back.render() == text
    assert np.allclose(back.grasps(), g, atol=1e-3)
    # write -> read -> write is stable (rounding happens once)
    assert LabelFile.from_grasps(path, "frames", back.grasps()).render() == text
    empty = LabelFile.from_grasps(tmp_path / "e_grasps.txt", "frames", np.zeros((0, 5)))
    assert empty.render() == FRAMES_HEADER + "\n"
    assert len(LabelFile.parse(empty.render(), "e", "frames")) == 0


def test_frames_comments_and_nan_entries_are_kept(tmp_path: Path) -> None:
    text = f"{FRAMES_HEADER}\n# a comment\n10 20 45 30 10\nnan 1 2 3 4   \n\n5 6 -30 8 4"
    lf = LabelFile.parse(text, tmp_path / "x.txt", "frames")
    assert lf.render() == text
    assert [e.valid for e in lf.entries] == [True, False, True]
    assert lf.warnings == [f"{tmp_path / 'x.txt'}:4: grasp 1 (line 4) has non-finite values (NaN); kept as an invalid entry"]
    assert np.isclose(lf.grasps()[0, 2], np.deg2rad(45))


def test_cornell_no_final_newline_append_and_delete() -> None:
    text = "1 2 \n3 4 \n5 6 \n7 8"
    lf = LabelFile.parse(text, "c_cpos.txt", "cornell")
    g = np.array([20.0, 30.0, 0.0, 10.0, 4.0])
    out = lf.with_changes(append=[g]).render()
    lines = split_lines(out)
    assert lines[:3] == split_lines(text)[:3] and lines[3] == "7 8\n"  # only gained the newline
    assert lines[4:] == ["15 28 \n", "25 28 \n", "25 32 \n", "15 32"]  # style copied, still no final newline
    assert lf.with_changes(delete={0}).render() == ""
    assert LabelFile.parse(out, "c_cpos.txt", "cornell").with_changes(delete={1}).render() == "1 2 \n3 4 \n5 6 \n7 8\n"


def test_cornell_written_numbers_are_trimmed_3_decimals() -> None:
    lf = LabelFile.from_grasps("n_cpos.txt", "cornell", [[10.0, 10.0, np.pi / 6, 10.0, 4.0]])
    for line in lf.render().splitlines():
        for v in line.split():
            assert len(v.partition(".")[2]) <= 3 and not (("." in v) and v.endswith("0"))


@settings(max_examples=25, deadline=None)
@given(st.sampled_from(["cornell", "jacquard", "frames"]), st.integers(1, 6), st.data())
def test_random_edits_change_only_touched_entries(fmt: str, n: int, data: st.DataObject) -> None:
    g = grasps_fixture(n, seed=n)
    base = LabelFile.from_grasps("p", fmt, g)
    k = data.draw(st.integers(0, n - 1))
    deleted = set(data.draw(st.lists(st.integers(0, n - 1), max_size=2))) - {k}
    replacement = g[k] + np.array([1.5, -2.0, 0.0, 1.0, 0.0])
    out = base.with_changes(replace={k: replacement}, delete=deleted)
    survivors = [e for e in base.entries if e.index not in deleted]
    assert len(out) == len(survivors)
    for new_e, old_e in zip(out.entries, survivors, strict=True):
        if old_e.index == k:
            assert new_e.lines != old_e.lines
            assert np.allclose(new_e.grasp[:2], replacement[:2], atol=2e-3)
        else:
            assert new_e.lines == old_e.lines


def test_write_is_atomic_and_exact(tmp_path: Path) -> None:
    text = "10;20;30.5;40.0;5.0\r\n11;21;31.5;41.0;6.0"
    lf = LabelFile.parse(text, tmp_path / "0_abc_grasps.txt", "jacquard")
    lf.write()
    assert (tmp_path / "0_abc_grasps.txt").read_bytes() == text.encode()
    assert [p.name for p in tmp_path.iterdir()] == ["0_abc_grasps.txt"]


# -- bad label files ---------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("fmt", "text", "line", "needle"),
    [
        ("cornell", "", None, "empty label file"),
        ("cornell", "\n \n", 1, "empty label file"),
        ("jacquard", "", None, "empty label file"),
        ("frames", "", None, "empty label file"),
        ("frames", "1 2 3 4 5\n", 1, "missing header"),
    ],
)
def test_bad_label_file(fmt: str, text: str, line: int | None, needle: str, tmp_path: Path) -> None:
    """What is wrong with the whole file still raises, naming file and line."""
    path = tmp_path / "bad.txt"
    with pytest.raises(LabelParseError) as info:
        LabelFile.parse(text, path, fmt)
    err = info.value
    assert err.path == path and err.line == line and needle in err.message
    assert str(err).startswith(f"{path}:{line}: " if line else f"{path}: ")


@pytest.mark.parametrize(
    ("fmt", "text", "expected", "good"),
    [
        ("cornell", "1 2\n3 4\n5 6\n", [(1, 0, "incomplete rectangle: 3 of 4")], 0),
        ("cornell", "1 2\n3 4\n5 6\n7 8\n9 10\n", [(5, 1, "incomplete rectangle: 1 of 4")], 1),
        ("cornell", "1 2\n3 4 5\n5 6\n7 8\n", [(2, 0, "expected 2 fields")], 0),
        ("cornell", "1 2\nfoo bar\n5 6\n7 8\n0 0\n4 0\n4 2\n0 2\n", [(2, 0, "not a number")], 1),
        ("cornell", "1 2\n\n0 0\n4 0\n4 2\n0 2\n", [(1, 0, "before the blank line 2")], 1),
        ("cornell", "1 2\nx\n5 6 7\n7 8\n0 0\n4 0\n4 2\n0 2\n", [(2, 0, "; line 3: expected 2 fields")], 1),
        ("cornell", "0 0\n4 0\nx\n0 2\n0 0\n4 0\n4 2\n0 2\n1 1\n",
         [(3, 0, "expected 2 fields"), (9, 2, "incomplete rectangle: 1 of 4")], 1),
        ("jacquard", "1;2;3;4\r\n", [(1, 0, "expected 5 fields")], 0),
        ("jacquard", "1;2;3;4;5\r\n1;2;x;4;5\r\n6;7;8;9;10\r\n", [(2, 1, "not a number")], 2),
        ("jacquard", "1 2 3 4 5\n", [(1, 0, "expected 5 fields")], 0),
        ("frames", f"{FRAMES_HEADER}\n1 2 3 4\n", [(2, 0, "expected 5 fields")], 0),
        ("frames", f"{FRAMES_HEADER}\n1 2 3 4 5\n1 2 3 4 five\n", [(3, 1, "not a number")], 1),
    ],
)
def test_bad_lines_are_findings(fmt: str, text: str, expected: list[tuple[int, int, str]], good: int,
                                tmp_path: Path) -> None:
    """A malformed line is a finding (file:line, what is wrong), kept verbatim as an invalid
    entry at its place; the other entries load and keep their indices."""
    path = tmp_path / "bad.txt"
    lf = LabelFile.parse(text, path, fmt)
    got = [(f.line, f.entry, f.message) for f in lf.findings]
    assert [(ln, e) for ln, e, _ in got] == [(ln, e) for ln, e, _ in expected]
    for (_, _, msg), (_, _, needle) in zip(got, expected, strict=True):
        assert needle in msg
    assert all(str(f).startswith(f"{path}:{f.line}: ") for f in lf.findings)
    assert lf.n_valid == good and lf.render() == text
    assert np.isnan(lf.grasps()[[f.entry for f in lf.findings]]).all()
    assert len(lf.warnings) >= len(expected) and all(str(path) in w for w in lf.warnings)


def test_bad_line_survives_edits_and_can_be_fixed(tmp_path: Path) -> None:
    text = "1;2;3;4;5\r\n1;2;x;4;5  \r\n6;7;8;9;10"
    lf = LabelFile.parse(text, tmp_path / "0_ab_grasps.txt", "jacquard")
    moved = lf.with_changes(replace={0: [10.0, 20.0, 0.0, 30.0, 5.0]}, delete={2}, append=[[1, 1, 0, 3, 3]])
    assert moved.render().split("\r\n")[1] == "1;2;x;4;5  "  # byte for byte, same place
    assert [f.line for f in moved.findings] == [2]
    fixed = lf.with_changes(replace={1: parse_entry_text("jacquard", " 1;2;3;4;5 ")})
    assert fixed.render() == "1;2;3;4;5\r\n1.0;2.0;3.0;4.0;5.0  \r\n6;7;8;9;10" and not fixed.findings
    typed = lf.with_changes(replace={1: parse_entry_text("jacquard", "1;2;3;4;5")}, replace_text={1: " 1;2;3;4;5 "})
    assert typed.render() == "1;2;3;4;5\r\n1;2;3;4;5  \r\n6;7;8;9;10"  # as typed, old whitespace
    with pytest.raises(ValueError, match="does not give"):
        lf.with_changes(replace={1: [1.0, 2.0, 0.0, 4.0, 5.0]}, replace_text={1: "1;2;3;4;5"})
    # A Cornell rectangle cut short at the end of a file without a final newline.
    cl = LabelFile.parse("0 0\n4 0\n4 2\n0 2\n1 1\n2 2", tmp_path / "pcd0001cpos.txt", "cornell")
    g = parse_entry_text("cornell", "10 10\n20 10\n20 14\n10 14")
    assert cl.with_changes(replace={1: g}).render() == "0 0\n4 0\n4 2\n0 2\n10 10\n20 10\n20 14\n10 14"
    # A rectangle appended after a cut-short one must not complete it: a blank line closes it.
    added = cl.with_changes(append=[[10.0, 10.0, 0.0, 4.0, 2.0]])
    assert added.render().startswith("0 0\n4 0\n4 2\n0 2\n1 1\n2 2\n\n")
    assert added.n_valid == 2 and [f.line for f in added.findings] == [5]
    for bad in ("1;2;3", "1;2;3;4;0", "", "1;2;3;4;5\n1;2;3;4;5"):
        with pytest.raises(LabelParseError):
            parse_entry_text("jacquard", bad)


def test_empty_allowed_when_asked() -> None:
    assert len(LabelFile.parse("", "x_cpos.txt", "cornell", allow_empty=True)) == 0


def test_binary_and_missing_label_files(tmp_path: Path) -> None:
    nul = tmp_path / "pcd0001cpos.txt"
    nul.write_bytes(b"1 2\n3 4\x00\n")
    with pytest.raises(LabelParseError, match=r"pcd0001cpos.txt:2: binary data"):
        LabelFile.read(nul)
    latin = tmp_path / "pcd0002cpos.txt"
    raw = b"1 2\n3 4\n\xff\xfe 6\n7 8\n0 0\n4 0\n4 2\n0 2\n"
    latin.write_bytes(raw)
    lf = LabelFile.read(latin)  # the bad bytes spoil their rectangle only, and survive a write
    assert [str(f) for f in lf.findings] == [f"{latin}:3: not UTF-8 text (in the rectangle of lines 1-4)"]
    assert lf.n_valid == 1 and lf.to_bytes() == raw
    lf.with_changes(replace={1: [5.0, 5.0, 0.0, 4.0, 2.0]}).write()
    assert latin.read_bytes() == raw[:17] + b"3 4\n7 4\n7 6\n3 6\n"
    with pytest.raises(MissingFileError):
        LabelFile.read(tmp_path / "nope_cpos.txt")


def test_edits_reject_bad_input() -> None:
    lf = LabelFile.from_grasps("p", "frames", grasps_fixture(2))
    with pytest.raises(IndexError):
        lf.with_changes(delete={5})
    with pytest.raises(ValueError, match="finite"):
        lf.with_changes(append=[[np.nan, 1, 2, 3, 4]])
    with pytest.raises(ValueError, match="5 values"):
        lf.with_changes(replace={0: [1, 2, 3]})
