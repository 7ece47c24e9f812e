"""Opening a recording: the native Rerun viewer where a display exists, else the web viewer
that the rerun-sdk wheel carries (offline, served by the ``rerun`` binary itself).

The binary is started directly (not through the wheel's Python ``rerun`` wrapper, which runs it
as a child and would leave it running if the wrapper were stopped), in its own process group so
stopping it stops everything it started. Rerun listens on 0.0.0.0 by default; we always pass a
bind address, loopback unless the user asks otherwise. Nothing here touches Rerun's settings.
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import urllib.parse
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

DEFAULT_WEB_PORT = 9090
DEFAULT_GRPC_PORT = 9876
LOOPBACK = "127.0.0.1"


def rerun_binary() -> str:
    """Path of the ``rerun`` executable shipped in the rerun-sdk wheel (or on PATH)."""
    try:
        import rerun_cli

        exe = Path(rerun_cli.__file__).with_name("rerun")
        if exe.is_file():
            return str(exe)
    except ImportError:
        pass
    found = shutil.which("rerun")
    if found is None:
        raise FileNotFoundError("rerun executable not found (is rerun-sdk installed?)")
    return found


def has_display(env: dict[str, str] | None = None) -> bool:
    e = os.environ if env is None else env
    return bool(e.get("DISPLAY") or e.get("WAYLAND_DISPLAY"))


def web_url(web_port: int, grpc_port: int, host: str = LOOPBACK) -> str:
    """The page to open: the web viewer, told to read from the gRPC proxy serving the file."""
    proxy = f"rerun+http://{host}:{grpc_port}/proxy"
    return f"http://{host}:{web_port}/?url={urllib.parse.quote(proxy, safe='')}"


@dataclass(frozen=True, slots=True)
class ReplayPlan:
    command: list[str]
    url: str | None  # set for the web viewer


def plan(path: str | Path, *, web: bool | None = None, port: int = DEFAULT_GRPC_PORT,
         web_port: int = DEFAULT_WEB_PORT, bind: str = LOOPBACK,
         env: dict[str, str] | None = None) -> ReplayPlan:
    """The command that opens ``path``: web viewer when asked or when there is no display."""
    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"{p}: no such recording")
    exe = rerun_binary()
    use_web = (not has_display(env)) if web is None else web
    if use_web:
        cmd = [exe, "--web-viewer", "--web-viewer-port", str(web_port), "--port", str(port),
               "--renderer", "webgl", "--bind", bind, str(p)]
        host = LOOPBACK if bind in ("0.0.0.0", "::") else bind
        return ReplayPlan(cmd, web_url(web_port, port, host))
    return ReplayPlan([exe, "--port", str(port), "--bind", bind, str(p)], None)


def start(replay: ReplayPlan) -> subprocess.Popen[bytes]:
    """Start the viewer in its own process group (see :func:`stop`)."""
    return subprocess.Popen(replay.command, start_new_session=True)


def stop(proc: subprocess.Popen[bytes], timeout: float = 5.0) -> None:
    """Stop the viewer and anything it started (its process group)."""
    if proc.poll() is not None:
        return
    try:
        os.killpg(proc.pid, signal.SIGTERM)
        proc.wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(timeout=timeout)
    except ProcessLookupError:
        pass


class _Terminated(Exception):
    """Raised in the main thread by the SIGTERM/SIGHUP handler of :func:`run`."""


def run(replay: ReplayPlan, started: Callable[[subprocess.Popen[bytes]], None] | None = None) -> int:
    """Start the viewer, wait for it and stop it (its whole process group) however this ends:
    the viewer exits, Ctrl-C, or SIGTERM/SIGHUP (by default those kill Python without running
    ``finally``, which left the viewer and its ports behind). Returns the viewer's exit code,
    or 0 when we stopped it."""
    def on_signal(signum: int, frame: object) -> None:  # noqa: ARG001 - signal handler signature
        raise _Terminated(signum)

    old = {sig: signal.signal(sig, on_signal) for sig in (signal.SIGTERM, signal.SIGHUP)}
    proc: subprocess.Popen[bytes] | None = None
    try:
        proc = start(replay)
        if started is not None:
            started(proc)
        return proc.wait()
    except (KeyboardInterrupt, _Terminated):
        return 0
    finally:
        if proc is not None:
            stop(proc)
        for sig, handler in old.items():
            signal.signal(sig, handler)
