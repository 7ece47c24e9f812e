"""``cmacf-viz replay`` stopped with SIGTERM (a service manager, ``kill``, a closing terminal):
its Rerun viewer child is stopped too and its ports are free again. Real subprocesses."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytestmark = pytest.mark.timeout(120)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _can_bind(port: int) -> bool:
    with socket.socket() as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind(("127.0.0.1", port))
        except OSError:
            return False
        return True


def _in_group(pgid: int) -> list[int]:
    """Live (not zombie) processes of process group ``pgid``."""
    out = []
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            stat = (d / "stat").read_text()
        except OSError:
            continue
        fields = stat.rsplit(")", 1)[1].split()
        if int(fields[2]) == pgid and fields[0] != "Z":
            out.append(int(d.name))
    return out


def _children(pid: int) -> list[int]:
    try:
        return [int(c) for c in Path(f"/proc/{pid}/task/{pid}/children").read_text().split()]
    except OSError:
        return []


def test_sigterm_stops_the_viewer_and_frees_its_ports(tmp_path: Path) -> None:
    import rerun as rr

    rrd = tmp_path / "tiny.rrd"
    rec = rr.RecordingStream("cmacf-viz-test")
    rec.save(str(rrd))
    rec.log("x", rr.Scalars(1.0))
    rec.flush()
    rec.disconnect()
    assert rrd.stat().st_size > 0
    grpc, web = _free_port(), _free_port()
    exe = Path(sys.executable).with_name("cmacf-viz")
    proc = subprocess.Popen([str(exe), "replay", str(rrd), "--web", "--port", str(grpc), "--web-port", str(web)],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    pgid = 0
    try:
        deadline = time.monotonic() + 60
        viewer: list[int] = []
        while time.monotonic() < deadline and not (viewer and not _can_bind(web) and not _can_bind(grpc)):
            assert proc.poll() is None, proc.stdout.read() if proc.stdout else ""
            viewer = _children(proc.pid)
            time.sleep(0.2)
        assert viewer, "replay started no viewer"
        assert not _can_bind(web) and not _can_bind(grpc), "the viewer never listened"
        pgid = os.getpgid(viewer[0])
        assert pgid == viewer[0] != os.getpgid(proc.pid)  # its own group: SIGTERM to us does not reach it
        proc.send_signal(signal.SIGTERM)
        rc = proc.wait(timeout=30)
        out = proc.stdout.read() if proc.stdout else ""
        assert rc == 0, out
        assert "Rerun web viewer: http://127.0.0.1:" in out
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline and (_in_group(pgid) or not _can_bind(web) or not _can_bind(grpc)):
            time.sleep(0.1)
        assert _in_group(pgid) == [], "the viewer (or a process it started) is still running"
        assert _can_bind(web) and _can_bind(grpc), "a port is still taken"
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        if pgid and _in_group(pgid):  # never leave a viewer behind, even when the test fails
            os.killpg(pgid, signal.SIGKILL)
