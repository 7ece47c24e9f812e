"""``cmacf-viz serve``: flags, the loopback rule, startup line, clean shutdown, bad checkpoints."""

from __future__ import annotations

import signal
import urllib.request

import pytest
from browser_utils import ServerProcess, write_scene_frames
from typer.testing import CliRunner

from cmacf_viz.cli import app
from cmacf_viz.commands.serve import is_loopback


def test_loopback() -> None:
    assert is_loopback("127.0.0.1") and is_loopback("localhost") and is_loopback("::1")
    assert not is_loopback("0.0.0.0") and not is_loopback("192.168.1.4") and not is_loopback("example.org")


def test_remote_host_needs_allow_remote() -> None:
    result = CliRunner().invoke(app, ["serve", "--host", "0.0.0.0"])
    assert result.exit_code == 2
    assert "--allow-remote" in result.output


def test_unknown_format_is_rejected() -> None:
    result = CliRunner().invoke(app, ["serve", "--format", "png"])
    assert result.exit_code != 0 and "unknown format" in result.output


def test_checkpoint_of_another_model_gives_a_clear_message(tmp_path) -> None:
    from cmacf_viz.models import create_model
    from cmacf_viz.models.checkpoints import save_checkpoint
    from cmacf_viz.pipeline import cards

    model = create_model("ggcnn")
    stem = tmp_path / "ggcnn-weights"
    save_checkpoint(model, cards.random_init_card("ggcnn", model), stem)
    data = tmp_path / "frames"
    write_scene_frames(data, n=1)
    result = CliRunner().invoke(app, ["serve", "--data", str(data), "--no-record", "--port", "0",
                                      "--model", f"grconvnet3={stem}.safetensors"])
    assert result.exit_code == 2
    assert "cannot load model" in result.output and "ggcnn" in result.output and "grconvnet3" in result.output


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_serves_then_shuts_down_cleanly(tmp_path, sig) -> None:
    data = tmp_path / "frames"
    write_scene_frames(data, n=2)
    srv = ServerProcess(["--data", str(data), "--no-record", "--model", "ggcnn"])
    try:
        assert srv.url.startswith("http://127.0.0.1:")
        with urllib.request.urlopen(srv.url, timeout=10) as r:
            assert r.status == 200 and b"<html" in r.read().lower()
    finally:
        srv.proc.send_signal(sig)
        rc = srv.proc.wait(30)
    assert rc == 0, srv.output
    assert "shutting down" in srv.output
