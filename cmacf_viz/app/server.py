"""The viser server behind ``cmacf-viz serve``: created, started, awaited and stopped here, so the
command stays a thin CLI layer and tests can run the same code in-process."""

from __future__ import annotations

import signal
import sys
import threading
import time
import urllib.error
import urllib.request
from collections.abc import Callable, Sequence
from typing import Any


def make_server(host: str = "127.0.0.1", port: int = 8080) -> Any:
    """A viser server on ``host:port`` (0 picks a free port) with the viewer's theme."""
    import viser

    server = viser.ViserServer(host=host, port=port, label="cmacf-viz", verbose=False)
    server.gui.configure_theme(control_width="large", dark_mode=False)
    return server


def wait_accepting(host: str, port: int, timeout: float = 20.0) -> bool:
    """True once the server answers an HTTP request on ``host:port`` (it accepts clients)."""
    target = "127.0.0.1" if host in ("0.0.0.0", "") else ("[::1]" if host == "::" else host)
    if ":" in target and not target.startswith("["):
        target = f"[{target}]"
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        try:
            with urllib.request.urlopen(f"http://{target}:{port}/", timeout=2):
                return True
        except (OSError, urllib.error.URLError):
            time.sleep(0.05)
    return False


def url_of(host: str, port: int) -> str:
    return f"http://{f'[{host}]' if ':' in host else host}:{port}"


def run_viewer(dataset: Any, predictors: Sequence[Any], *, host: str = "127.0.0.1", port: int = 8080,
               recorder: Any = None, editor_factory: Any = None, watch_dir: Any = None,
               reopen: Callable[[], Any] | None = None, top_k: int = 5, notice: str = "",
               echo: Callable[[str], None] = print, stop: threading.Event | None = None,
               results: Any = None) -> int:
    """Serve the viewer until SIGINT/SIGTERM (or ``stop`` is set); returns an exit code
    (1 when the server never accepted a connection). Prints the URL once it accepts."""
    from cmacf_viz.app.viewer import ViewerApp

    server = make_server(host, port)
    viewer = ViewerApp(server, dataset, predictors, recorder=recorder, editor_factory=editor_factory,
                       watch_dir=watch_dir, reopen=reopen, top_k=top_k, notice=notice, results=results)
    bound = server.get_port()
    if not wait_accepting(host, bound):
        echo(f"error: server did not start on {host}:{bound}")
        viewer.stop()
        server.stop()
        return 1
    # Handlers first: whoever reads "Serving on" may stop us at once, and gets a clean shutdown.
    stop = stop if stop is not None else threading.Event()
    if threading.current_thread() is threading.main_thread():
        def on_signal(signum, frame):  # noqa: ARG001 - signal handler signature
            stop.set()

        signal.signal(signal.SIGINT, on_signal)
        signal.signal(signal.SIGTERM, on_signal)
    labels = [getattr(p, "label", p.name) for p in predictors]
    echo(f"{len(dataset)} samples from {getattr(dataset, 'root', '?')}; models: {', '.join(labels)}")
    echo(f"Serving on {url_of(host, bound)}")
    sys.stdout.flush()
    viewer.prepare_in_background()
    while not stop.wait(0.5):
        pass
    echo("shutting down")
    viewer.stop()
    if editor_factory is not None and hasattr(editor_factory, "close"):
        editor_factory.close()
    server.stop()
    return 0
