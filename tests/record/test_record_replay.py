"""``cmacf-viz replay``: the command it runs, the URL it prints, loopback by default."""

from __future__ import annotations

import urllib.parse
from pathlib import Path

import pytest
from typer.testing import CliRunner

from cmacf_viz.record import replay as rp


def test_web_plan_is_loopback_and_offline(tmp_path):
    f = tmp_path / "r.rrd"
    f.write_bytes(b"")
    plan = rp.plan(f, web=None, port=9877, web_port=9091, env={})  # no display: web viewer
    cmd = plan.command
    assert Path(cmd[0]).name == "rerun" and Path(cmd[0]).is_file()
    assert cmd[cmd.index("--bind") + 1] == "127.0.0.1"
    assert cmd[cmd.index("--web-viewer-port") + 1] == "9091"
    # the viewer loads the file over HTTP (not streamed through the gRPC proxy, which made the
    # viewer take a replay for live data and show its age as a "latency" badge)
    assert cmd[cmd.index("--renderer") + 1] == "webgl" and "--web-viewer" in cmd
    assert cmd[-1] == "http://127.0.0.1:9877/r.rrd" and "/proxy" not in plan.url
    assert plan.url == "http://127.0.0.1:9091/?url=http%3A%2F%2F127.0.0.1%3A9877%2Fr.rrd"
    query = urllib.parse.parse_qs(urllib.parse.urlparse(plan.url).query)
    assert query["url"] == ["http://127.0.0.1:9877/r.rrd"]
    assert plan.serve == (f, "127.0.0.1", 9877)


def test_the_file_server_serves_only_the_recording(tmp_path):
    import urllib.error
    import urllib.request

    f = tmp_path / "a b.rrd"
    f.write_bytes(b"RRF2 recording bytes")
    (tmp_path / "secret.txt").write_text("no")
    srv = rp.RecordingServer(f, "127.0.0.1", 0, "http://127.0.0.1:9090").start()
    try:
        port = srv.server_address[1]
        with urllib.request.urlopen(rp.file_url(f, port)) as r:
            assert r.read() == f.read_bytes()
            assert r.headers["Access-Control-Allow-Origin"] == "http://127.0.0.1:9090"
        for other in ("secret.txt", "../secret.txt", ""):
            with pytest.raises(urllib.error.HTTPError) as e:
                urllib.request.urlopen(f"http://127.0.0.1:{port}/{other}")
            assert e.value.code == 404
    finally:
        srv.close()


def test_native_where_a_display_exists(tmp_path):
    f = tmp_path / "r.rrd"
    f.write_bytes(b"")
    plan = rp.plan(f, env={"DISPLAY": ":0"})
    assert plan.url is None and "--web-viewer" not in plan.command
    assert plan.command[plan.command.index("--bind") + 1] == "127.0.0.1"
    assert rp.plan(f, env={"WAYLAND_DISPLAY": "wayland-0"}).url is None
    assert rp.plan(f, web=True, env={"DISPLAY": ":0"}).url is not None  # --web wins
    assert rp.has_display({}) is False


def test_missing_file_is_a_clear_error(tmp_path):
    from cmacf_viz.cli import app

    with pytest.raises(FileNotFoundError):
        rp.plan(tmp_path / "nope.rrd")
    r = CliRunner().invoke(app, ["replay", str(tmp_path / "nope.rrd"), "--web"])
    assert r.exit_code != 0 and "nope.rrd" in r.output
