"""An unparsable label line in the viewer (real ViewerApp, real viser server, in-process
clients, a real frames folder): the sample loads with its other grasps, the status line and the
editor list the line (file:line), its raw text is offered for a fix, and the fix is a journaled,
acknowledged edit."""

from __future__ import annotations

import shutil
import sys
import time
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))
from labels_frames import write_scene_frames  # noqa: E402
from viser_testing import synthetic_client  # noqa: E402

from cmacf_viz.app.badlines import findings_markdown  # noqa: E402
from cmacf_viz.app.editing import make_editor_factory  # noqa: E402
from cmacf_viz.app.viewer import ViewerApp  # noqa: E402
from cmacf_viz.data.labelfile import LabelFile  # noqa: E402
from cmacf_viz.data.open import open_dataset  # noqa: E402

BAD = "60 48 0 forty 12"


def _until(cond, timeout: float = 20.0) -> None:
    deadline = time.monotonic() + timeout
    while not cond():
        assert time.monotonic() < deadline, "timed out"
        time.sleep(0.05)


@pytest.fixture()
def rig(tmp_path: Path, server):
    root = tmp_path / "frames"
    write_scene_frames(root, n=2)
    labels = root / "frame000_grasps.txt"
    lines = labels.read_bytes().splitlines(keepends=True)
    lines.insert(2, BAD.encode() + b"\n")  # between the two good rectangles: line 3
    labels.write_bytes(b"".join(lines))
    ds = open_dataset(root)
    editing = make_editor_factory(ds, overlay=tmp_path / "overlay", announce=False)
    app = ViewerApp(server, ds, [], editor_factory=editing)
    sc = synthetic_client(server)
    app._connect(sc.client)
    session = app.sessions[sc.client.client_id]
    yield session, session.editor, editing, labels, b"".join(lines)
    app.stop()
    editing.close()
    shutil.rmtree(root, ignore_errors=True)


def test_bad_line_is_shown_and_fixed(rig) -> None:
    session, ed, editing, labels, original = rig
    _until(lambda: ed.sample is not None and "frame000_grasps.txt:3" in session.status.content)
    assert "not a number: 'forty'" in session.status.content
    g = ed.grasps()
    assert len(g) == 3 and np.isnan(g[1]).all() and np.isfinite(g[[0, 2]]).all()  # the other lines load
    panel = ed.bad_lines
    assert panel.text.visible and panel.button.visible
    assert "`frame000_grasps.txt:3` not a number: 'forty'" in panel.md.content
    assert panel.text.value == BAD

    # Another edit first: the bad line is written back as it was, where it was.
    ed.select(0)
    ed.hotkey("right")
    out = editing.store.target_path("frame000")
    _until(lambda: out.exists())
    assert out.read_bytes().splitlines(keepends=True)[2] == BAD.encode() + b"\n"

    panel.text.value = "60 48 0 nope 12"  # still wrong: rejected, nothing written
    before = out.read_bytes()
    panel.fix()
    assert out.read_bytes() == before and panel.button.visible
    panel.text.value = "60 48 0 40 12"
    panel.fix()
    assert "saved ✓" in ed.saved_md.content and "replace" in ed.saved_md.content
    rec = editing.store.journal.records[-1]
    assert rec.op["fix_line"] == 3 and rec.op["text"] == "60 48 0 40 12"
    assert out.read_bytes().splitlines(keepends=True)[2] == b"60 48 0 40 12\n"
    assert LabelFile.read(out).findings == []
    _until(lambda: not panel.button.visible and panel.md.content == "")
    _until(lambda: "frame000_grasps.txt:3" not in session.status.content)
    assert labels.read_bytes() == original  # overlay mode: the dataset file is untouched


def test_findings_markdown_lists_and_counts() -> None:
    lf = LabelFile.parse("1;2;3;4;5\nx\n1;2\n", "/d/0_ab_grasps.txt", "jacquard")
    md = findings_markdown([(f.entry, f) for f in lf.findings])
    assert md.startswith("**⚠ 2 label lines that do not parse**")
    assert "`0_ab_grasps.txt:2` expected 5 fields" in md and "`0_ab_grasps.txt:3`" in md
    assert findings_markdown([]) == ""


def test_status_note_counts_what_it_leaves_out() -> None:
    from cmacf_viz.app.summary import warnings_note

    ws = [f"/d/f.txt:{k}: bad" for k in range(1, 6)]
    assert warnings_note(ws) == "/d/f.txt:1: bad\n\n/d/f.txt:2: bad\n\n/d/f.txt:3: bad\n\n… and 2 more warnings"
    assert warnings_note(ws[:2]) == "/d/f.txt:1: bad\n\n/d/f.txt:2: bad" and warnings_note([]) == ""
