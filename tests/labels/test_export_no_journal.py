"""``labels export PATH OUT`` with no edit journal: an identical copy, and it says so."""

from __future__ import annotations

from pathlib import Path

from labelhelp import tree_bytes
from typer.testing import CliRunner

from cmacf_viz.cli import app


def test_export_without_journal_is_an_identical_copy(dataset_copy: Path, tmp_path: Path, monkeypatch) -> None:
    monkeypatch.setenv("XDG_DATA_HOME", str(tmp_path / "xdg"))  # no overlay of any earlier run
    out = tmp_path / "copy"
    res = CliRunner().invoke(app, ["labels", "export", str(dataset_copy), str(out)])
    assert res.exit_code == 0, res.output
    assert "no edits for" in res.output and "identical copy" in res.output
    assert tree_bytes(out) == tree_bytes(dataset_copy)
    assert not (out / ".cmacf-labels").exists()
