"""Opening a recording: the native Rerun viewer where a display exists, else the web viewer
that the rerun-sdk wheel carries (offline, served by the ``rerun`` binary itself).

The binary is started directly (not through the wheel's Python ``rerun`` wrapper, which runs it
as a child and would leave it running if the wrapper were stopped), in its own process group so
stopping it stops everything it started. Rerun listens on 0.0.0.0 by default; we always pass a
bind address, loopback unless the user asks otherwise. Nothing here touches Rerun's settings.

The web viewer is given the recording as a *file* over HTTP (a one-file server on loopback),
not streamed through Rerun's gRPC proxy: streamed, the viewer takes a replay for live data and
shows the recording's age as an end-to-end "latency" badge (say "97.7 s latency"), which
means nothing for a file.
"""

from __future__ import annotations

import http.server
import os
import shutil
import signal
import subprocess
import threading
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


def file_url(path: str | Path, file_port: int, host: str = LOOPBACK) -> str:
    """Where :class:`RecordingServer` serves ``path``."""
    return f"http://{host}:{file_port}/{urllib.parse.quote(Path(path).name)}"


def web_url(web_port: int, file_port: int, host: str = LOOPBACK, name: str = "recording.rrd") -> str:
    """The page to open: the web viewer, told to load the recording file over HTTP."""
    return f"http://{host}:{web_port}/?url={urllib.parse.quote(file_url(name, file_port, host), safe='')}"


@dataclass(frozen=True, slots=True)
class ReplayPlan:
    command: list[str]
    url: str | None  # set for the web viewer
    #: the recording the web viewer loads over HTTP, and the (bind, port) it is served on
    serve: tuple[Path, str, int] | None = None


class RecordingServer(http.server.ThreadingHTTPServer):
    """Serves one ``.rrd`` file (and nothing else) to the web viewer's origin."""

    daemon_threads = True

    def __init__(self, path: Path, bind: str, port: int, allow_origin: str) -> None:
        self.recording, self.allow_origin = Path(path), allow_origin
        super().__init__((bind, port), _RecordingHandler)
        self._thread = threading.Thread(target=self.serve_forever, name="rrd-file", daemon=True)

    def start(self) -> RecordingServer:
        self._thread.start()
        return self

    def close(self) -> None:
        self.shutdown()
        self.server_close()


class _RecordingHandler(http.server.BaseHTTPRequestHandler):
    server: RecordingServer

    def _headers(self, code: int, length: int) -> None:
        self.send_response(code)
        self.send_header("Access-Control-Allow-Origin", self.server.allow_origin)
        self.send_header("Content-Type", "application/octet-stream")
        self.send_header("Content-Length", str(length))
        self.end_headers()

    def do_GET(self) -> None:  # noqa: N802 - http.server's naming
        name = urllib.parse.unquote(urllib.parse.urlparse(self.path).path.lstrip("/"))
        if name != self.server.recording.name:
            self._headers(404, 0)
            return
        data = self.server.recording.read_bytes()
        self._headers(200, len(data))
        self.wfile.write(data)

    def log_message(self, format: str, *args: object) -> None:  # noqa: A002 - keep the terminal quiet
        pass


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
        host = LOOPBACK if bind in ("0.0.0.0", "::") else bind
        cmd = [exe, "--web-viewer", "--web-viewer-port", str(web_port), "--renderer", "webgl",
               "--bind", bind, file_url(p, port, host)]
        return ReplayPlan(cmd, web_url(web_port, port, host, p.name), (p, bind, port))
    return ReplayPlan([exe, "--port", str(port), "--bind", bind, str(p)], None)


def start(replay: ReplayPlan) -> subprocess.Popen[bytes]:
    """Start the viewer in its own process group (see :func:`stop`); for the web viewer first
    the file server it loads the recording from."""
    server = None
    if replay.serve is not None:
        path, bind, port = replay.serve
        web_port = replay.command[replay.command.index("--web-viewer-port") + 1]
        host = LOOPBACK if bind in ("0.0.0.0", "::") else bind
        server = RecordingServer(path, bind, port, f"http://{host}:{web_port}").start()
    try:
        proc = subprocess.Popen(replay.command, start_new_session=True)
    except BaseException:
        if server is not None:
            server.close()
        raise
    proc.recording_server = server  # type: ignore[attr-defined]
    return proc


def stop(proc: subprocess.Popen[bytes], timeout: float = 5.0) -> None:
    """Stop the viewer and anything it started (its process group), and the file server."""
    server = getattr(proc, "recording_server", None)
    if server is not None:
        proc.recording_server = None  # type: ignore[attr-defined]
        server.close()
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
