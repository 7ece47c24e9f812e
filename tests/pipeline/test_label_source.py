"""One label-source helper for eval/record/predict: original files, the editor's overlay (the
default when it exists) or an overlay given by path; it says which it used."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from box_scenes import make_box_scenes
from typer.testing import CliRunner

from cmacf_viz.cli import app
from cmacf_viz.data.open import open_dataset
from cmacf_viz.labels.source import LabelSourceError, open_labeled
from cmacf_viz.labels.store import LabelStore


def test_label_sources(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.setenv("XDG_DATA_HOME", str(tmp_path / "xdg"))
    data = make_box_scenes(tmp_path / "b", n=3)
    ds, src = open_labeled(data)
    assert src.kind == "original" and src.describe() == "original" and "no label overlay" in src.message(data)
    with pytest.raises(LabelSourceError, match="no label overlay"):
        open_labeled(data, labels="overlay")
    sid = ds.ids[1]
    n0 = len(ds.load(1).grasps)
    with LabelStore(open_dataset(data)) as store:  # the default overlay, as serve writes it
        store.edit(sid, {"kind": "delete", "index": 0}, 0)
    ds, src = open_labeled(data)
    assert src.kind == "overlay" and src.edited == (sid,)
    assert src.describe().startswith("overlay:") and "1 edited sample" in src.message(data)
    assert len(ds.load(1).grasps) == n0 - 1 and ds.load(1).meta["labels"] == "overlay"
    np.testing.assert_array_equal(ds.load(0).grasps, open_dataset(data).load(0).grasps)
    orig, src = open_labeled(data, labels="original")
    assert len(orig.load(1).grasps) == n0
    # an overlay folder elsewhere (serve --overlay DIR), given by path
    other = tmp_path / "elsewhere"
    with LabelStore(open_dataset(data), other) as store:
        store.edit(sid, {"kind": "delete", "index": 1}, 0)
        store.edit(sid, {"kind": "delete", "index": 0}, 1)
    ds, src = open_labeled(data, labels=str(other))
    assert src.kind == "path" and src.describe() == str(other) and len(ds.load(1).grasps) == n0 - 2
    with pytest.raises(LabelSourceError, match="no label journal"):
        open_labeled(data, labels=str(tmp_path / "nothing"))
    # predict says which labels it drew
    r = CliRunner().invoke(app, ["predict", str(data), "-m", "ggcnn", "-o", str(tmp_path / "p"), "--limit", "1"])
    assert r.exit_code == 0, r.output
    assert "labels: overlay" in r.output
