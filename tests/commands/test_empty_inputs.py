"""A folder without samples is an error that names it (exit 2), not an empty app."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest


@pytest.mark.parametrize("fmt", [None, "jacquard", "frames"])
def test_serve_on_a_folder_without_samples_exits_2(tmp_path: Path, fmt: str | None) -> None:
    empty = tmp_path / "no samples here"
    (empty / "sub").mkdir(parents=True)
    exe = Path(sys.executable).with_name("cmacf-viz")
    cmd = [str(exe), "serve", "--data", str(empty), "--no-record", "--port", "0"] + (["--format", fmt] if fmt else [])
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert res.returncode == 2, res.stdout + res.stderr
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"error: {empty}: "), res.stderr
    assert "Serving on" not in res.stdout
