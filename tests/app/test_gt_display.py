"""Dense GT in the viewer, in-process (a real viser server, synthetic tabs), on the densest real
Jacquard scene (186 lines = 45 jaw groups): the display modes draw what they say, and the
editor moves, turns and deletes a jaw group as one journaled step, or one jaw alone."""

from __future__ import annotations

import shutil
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))
from viser_testing import synthetic_client  # noqa: E402

from cmacf_viz.app import gtdisplay  # noqa: E402
from cmacf_viz.app.editing import make_editor_factory  # noqa: E402
from cmacf_viz.app.viewer import ViewerApp  # noqa: E402
from cmacf_viz.core.jawgroups import jaw_groups  # noqa: E402
from cmacf_viz.data.labelfile import LabelFile  # noqa: E402
from cmacf_viz.data.open import open_dataset  # noqa: E402
from cmacf_viz.labels import handles as hg  # noqa: E402

DENSE_OBJECT = "2206259551e94d263321831d2245cf06"
DENSE_VIEW = 2  # 186 GT lines, the most of the shared samples
GROUP = [7, 8, 9, 10, 11]  # one grasp written with 5 jaw sizes (13-78 px)


def dense_jacquard(jacquard_samples: Path, root: Path) -> Path:
    """``root/<hash>/2_<hash>_*``: the images linked, the label file copied (writable)."""
    src = jacquard_samples / DENSE_OBJECT
    dst = root / DENSE_OBJECT
    dst.mkdir(parents=True)
    for f in src.glob(f"{DENSE_VIEW}_{DENSE_OBJECT}_*"):
        if f.name.endswith("_grasps.txt"):
            shutil.copyfile(f, dst / f.name)
        else:
            (dst / f.name).symlink_to(f)
    return dst / f"{DENSE_VIEW}_{DENSE_OBJECT}_grasps.txt"


@pytest.fixture()
def rig(tmp_path: Path, server, jacquard_samples: Path):
    labels = dense_jacquard(jacquard_samples, tmp_path / "jacquard")
    ds = open_dataset(tmp_path / "jacquard")
    editing = make_editor_factory(ds, overlay=tmp_path / "overlay")
    app = ViewerApp(server, ds, [], editor_factory=editing)
    sc = synthetic_client(server)
    app._connect(sc.client)
    session = app.sessions[sc.client.client_id]
    yield SimpleNamespace(app=app, editing=editing, tab=sc, session=session, editor=session.editor,
                          labels=labels, sid=session.editor.sample.id, pristine=labels.read_bytes())
    app.stop()
    editing.close()


def test_modes_on_the_densest_real_scene(jacquard_samples: Path) -> None:
    g = LabelFile.read(jacquard_samples / DENSE_OBJECT / f"{DENSE_VIEW}_{DENSE_OBJECT}_grasps.txt").grasps()
    groups = jaw_groups(g)
    assert len(g) == 186 and len(groups) == 45
    multi = int((groups.sizes > 1).sum())
    assert multi == 44
    layers = {m: gtdisplay.gt_layers(g, m, matched=[0, 7, 7]) for m in gtdisplay.GT_MODES}
    assert layers["auto"].mode == "jaw axes"  # dense: the default draws axes
    assert len(layers["all"].segments) == 4 * 186 and not layers["all"].counts
    assert len(layers["thin outlines"].segments) == 4 * 45 and len(layers["thin outlines"].counts) == multi
    assert len(layers["jaw axes"].segments) == 3 * 45 and len(layers["jaw axes"].counts) == multi
    # "5" is 5 strokes, "2" 5, "3" 5, "4" 4: the counts are written, one stroke set per group.
    strokes = {2: 5, 3: 5, 4: 4, 5: 5}
    assert len(layers["jaw axes"].count_segments) == sum(strokes[n] for n in layers["jaw axes"].counts)
    assert sorted(layers["jaw axes"].counts) == sorted(int(n) for n in groups.sizes if n > 1)
    assert len(layers["matched"].segments) == 4 * 2 and layers["matched"].counts == (5, 5)  # rows 0 and 7
    assert layers["thin outlines"].thickness < layers["all"].thickness
    # A sparse frame keeps every rectangle by default.
    assert gtdisplay.resolve_mode("auto", g[:20]) == "all"


def test_digits_are_seven_segment_strokes() -> None:
    one = gtdisplay.digit_segments([1], [[100, 50]], 10.0)
    assert one.shape == (2, 2, 2) and np.allclose(one[:, :, 0], 100 + 0.55 * 10 / 2)  # "1": right side
    eight = gtdisplay.digit_segments([8], [[0, 0]], 10.0)
    assert len(eight) == 7 and np.allclose([eight[..., 1].min(), eight[..., 1].max()], [-5, 5])
    assert len(gtdisplay.digit_segments([12], [[0, 0]], 10.0)) == 2 + 5


def _gt_segments(tab) -> int:
    """Segments of the GT panel's line node as last sent (0 once removed)."""
    m = next((m for m in reversed(tab.messages) if getattr(m, "name", None) == "/panels/gt/rects"
              and type(m).__name__ in ("LineSegmentsMessage", "RemoveSceneNodeMessage")), None)
    return len(m.props.points) if type(m).__name__ == "LineSegmentsMessage" else 0


def test_display_dropdown_changes_the_scene(rig) -> None:
    s, tab = rig.session, rig.tab
    g = rig.editor.grasps()
    want = {m: len(gtdisplay.gt_layers(g, m).all_segments()) for m in gtdisplay.GT_MODES}
    assert _gt_segments(tab) == want["auto"] == want["jaw axes"]  # the default on a dense scene
    assert want["jaw axes"] > 3 * 45  # ... with the jaw counts
    s.gt_mode_dd.value = "all"
    assert _gt_segments(tab) == 4 * 186
    s.gt_mode_dd.value = "thin outlines"
    assert _gt_segments(tab) == want["thin outlines"] > 4 * 45
    s.gt_mode_dd.value = "matched"  # no model shown: nothing matched, the node goes
    assert _gt_segments(tab) == 0
    assert "/panels/gt/rects" in s._panel_nodes["gt"]


def test_group_drag_moves_every_jaw_line_in_one_step(rig) -> None:
    ed = rig.editor
    g = ed.grasps()
    ed.on_click(g[9, :2] + [0.5, 0.5])
    rows = ed.group_rows()
    assert rows is not None and rows.tolist() == GROUP  # lines 8-12 of the file: one grasp, 5 jaws
    assert "5 jaws" in ed.sel_md.content
    outline = ed.selection_grasp()
    centre = hg.handle_points(outline)[0]
    n_rec = len(rig.editing.store.journal.records)
    for phase, uv in (("start", centre), ("update", centre + [20, 10]), ("end", centre + [20, 10])):
        ed.on_drag(SimpleNamespace(phase=phase, instance_index=0, modifier=None,
                                   end_position=tuple(ed.plane.pixel_to_world(uv))))
    recs = rig.editing.store.journal.records
    assert len(recs) == n_rec + 1 and recs[-1].op["kind"] == "set_group"
    before = rig.pristine.split(b"\n")
    after = rig.editing.store.target_path(rig.sid).read_bytes().split(b"\n")
    assert [k for k in range(len(before)) if before[k] != after[k]] == GROUP
    moved = LabelFile.read(rig.editing.store.target_path(rig.sid)).grasps()
    assert np.allclose(moved[rows, :2], g[rows, :2] + [20, 10], atol=1e-4)
    assert np.array_equal(moved[rows, 4], g[rows, 4])  # each line keeps its jaw
    assert rig.labels.read_bytes() == rig.pristine  # overlay mode: the dataset is untouched
    # Rotate the group by hotkey, then delete it: one record each.
    ed.hotkey("ccw15")
    assert recs[-1].op["kind"] == "set_group" and len(recs) == n_rec + 2
    ed.hotkey("delete")
    assert recs[-1].op == {"kind": "delete_group", "indices": GROUP}
    assert len(LabelFile.read(rig.editing.store.target_path(rig.sid))) == 181
    for _ in range(3):
        ed.hotkey("undo")
    assert rig.editing.store.target_path(rig.sid).read_bytes() == rig.pristine


def test_one_jaw_alone_by_alt_click(rig) -> None:
    ed = rig.editor
    g = ed.grasps()
    ed.on_click(g[9, :2], SimpleNamespace(modifier="alt"))
    assert ed.one_jaw and ed.group_rows() is None
    row = ed.selected
    assert row in GROUP and "one jaw of 5" in ed.sel_md.content
    ed.hotkey("right")
    after = rig.editing.store.target_path(rig.sid).read_bytes().split(b"\n")
    before = rig.pristine.split(b"\n")
    assert [k for k in range(len(before)) if before[k] != after[k]] == [row]
    assert rig.editing.store.journal.records[-1].op["kind"] == "set"
    ed.hotkey("one_jaw")  # X: back to groups; Space steps one group at a time
    assert not ed.one_jaw
    ed.select(0)
    ed.hotkey("select_next")
    assert ed.selected == 5  # rows 0-4 are one grasp (5 jaws), 5-6 the next
