"""Driving a real ``cmacf-viz serve`` with Debian Chromium (shared by tests and bench/).

The server runs as a subprocess on a free port (``--port 0``; the URL comes from its
``Serving on`` line). The page counts as connected when viser's client logs ``Connected!``.
The viewer's status line (``… · overlays R/N ready``) is updated only after the scene messages
for those overlays were flushed, so waiting for it is the "overlays visible" signal.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[2]
CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = ["--no-sandbox", "--use-gl=angle", "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
                 "--disable-background-networking", "--disable-component-update", "--disable-sync",
                 "--no-first-run"]
SERVING_RE = re.compile(r"Serving on (http://\S+)")


def cli() -> list[str]:
    exe = Path(sys.executable).with_name("cmacf-viz")
    return [str(exe)] if exe.exists() else [sys.executable, "-m", "cmacf_viz.cli"]


class ServerProcess:
    """A ``cmacf-viz serve`` subprocess; ``url`` once it prints ``Serving on``."""

    def __init__(self, args: list[str], timeout: float = 90.0, env: dict[str, str] | None = None) -> None:
        import tempfile

        # The label editor's overlay goes under $XDG_DATA_HOME: keep it out of the user's home.
        self._xdg = tempfile.TemporaryDirectory(prefix="cmacf-viz-xdg-")
        full_env = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONUNBUFFERED": "1",
                    "XDG_DATA_HOME": self._xdg.name, **(env or {})}
        self.proc = subprocess.Popen([*cli(), "serve", *args, "--port", "0"], stdout=subprocess.PIPE,
                                     stderr=subprocess.STDOUT, text=True, cwd=REPO, env=full_env)
        self.lines: list[str] = []
        self.url: str | None = None
        ready = threading.Event()

        def pump() -> None:
            assert self.proc.stdout is not None
            for line in self.proc.stdout:
                self.lines.append(line.rstrip("\n"))
                m = SERVING_RE.search(line)
                if m and self.url is None:
                    self.url = m.group(1)
                    ready.set()
            ready.set()

        threading.Thread(target=pump, daemon=True).start()
        if not ready.wait(timeout) or self.url is None:
            self.stop()
            raise RuntimeError("server did not start:\n" + "\n".join(self.lines[-40:]))

    @property
    def output(self) -> str:
        return "\n".join(self.lines)

    def stop(self, timeout: float = 20.0) -> int:
        import signal

        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(timeout)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        self._xdg.cleanup()
        return self.proc.returncode


@contextmanager
def browser_page(width: int = 1280, height: int = 720) -> Iterator:
    from playwright.sync_api import sync_playwright

    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS, headless=True)
        try:
            page = browser.new_page(viewport={"width": width, "height": height})
            page.console_log = []  # type: ignore[attr-defined]
            page.on("console", lambda msg: page.console_log.append(msg.text))  # type: ignore[attr-defined]
            yield page
        finally:
            browser.close()


def open_viewer(page, url: str, timeout: float = 60.0) -> None:
    """Load the page and wait for viser's ``Connected!`` console line."""
    page.goto(url)
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if any("Connected!" in t for t in page.console_log):
            return
        page.wait_for_timeout(50)
    raise AssertionError("page never logged Connected!; console: " + " | ".join(page.console_log[-20:]))


#: Resolves once the page text contains ``text``, checking on each DOM change (a
#: MutationObserver) rather than on a timer: polling the whole page's text every few ms takes
#: CPU from the software-rendered page being measured.
_WAIT_TEXT_JS = """([text, timeoutMs]) => new Promise((resolve, reject) => {
    const has = () => document.body.textContent.replace(/\\s+/g, ' ').includes(text);
    if (has()) { resolve(true); return; }
    const obs = new MutationObserver(() => { if (has()) { obs.disconnect(); clearTimeout(timer); resolve(true); } });
    const timer = setTimeout(() => { obs.disconnect(); reject(new Error('timed out waiting for: ' + text)); },
                             timeoutMs);
    obs.observe(document.body, {subtree: true, childList: true, characterData: true});
})"""


def wait_text(page, text: str, timeout: float = 60.0) -> float:
    """Wait until the page's text contains ``text``; returns the seconds waited."""
    t0 = time.perf_counter()
    page.evaluate(_WAIT_TEXT_JS, [text, timeout * 1000])
    return time.perf_counter() - t0


def ready_text(sample_id: str, n_models: int) -> str:
    return f"{sample_id} · overlays {n_models}/{n_models} ready"


def canvas_shot(page) -> np.ndarray:
    """The 3D canvas as an RGB array (the GUI panel excluded)."""
    import cv2

    png = page.locator("canvas").first.screenshot()
    img = cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_COLOR)
    return img[..., ::-1]


def wait_changed(page, before: np.ndarray, timeout: float = 20.0, min_fraction: float = 0.002) -> np.ndarray:
    """Screenshot until the canvas differs from ``before`` in at least ``min_fraction`` of pixels."""
    deadline = time.monotonic() + timeout
    shot = canvas_shot(page)
    while time.monotonic() < deadline:
        if changed_fraction(before, shot) >= min_fraction:
            return shot
        page.wait_for_timeout(200)
        shot = canvas_shot(page)
    return shot


def changed_fraction(a: np.ndarray, b: np.ndarray, tol: int = 24) -> float:
    if a.shape != b.shape:
        return 1.0
    return float((np.abs(a.astype(np.int16) - b.astype(np.int16)).max(axis=-1) > tol).mean())


def page_png(page) -> np.ndarray:
    """The whole page (canvas and GUI) as an RGB array."""
    import cv2

    img = cv2.imdecode(np.frombuffer(page.screenshot(), np.uint8), cv2.IMREAD_COLOR)
    return img[..., ::-1]


def close_notifications(page) -> None:
    """Dismiss the "software WebGL" notice so it does not cover the screenshots."""
    buttons = page.locator(".mantine-Notification-closeButton")
    for i in range(buttons.count()):
        buttons.nth(i).click()


def save_small_png(img: np.ndarray, path: Path, width: int = 960) -> Path:
    """Save a screenshot for the docs, downscaled so the repository stays small."""
    import cv2

    h, w = img.shape[:2]
    if w > width:
        img = cv2.resize(img, (width, round(h * width / w)), interpolation=cv2.INTER_AREA)
    path.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(path), img[..., ::-1], [cv2.IMWRITE_PNG_COMPRESSION, 9])
    return path


def write_scene_frames(root: Path, n: int = 4, height: int = 96, width: int = 128) -> list[str]:
    """A small frames folder (RGB, depth, GT labels, intrinsics) from the synthetic scenes."""
    from cmacf_viz.core.camera import Intrinsics
    from cmacf_viz.data.frames import write_frame

    sys.path.insert(0, str(Path(__file__).parent))
    from scene_dataset import SceneDataset

    ds = SceneDataset(n=n, height=height, width=width)
    root.mkdir(parents=True, exist_ok=True)
    K = Intrinsics.default_for(width, height)
    stems = []
    for i in range(n):
        s = ds.load(i)
        stem = f"frame{i:03d}"
        depth = np.nan_to_num(s.depth, nan=0.0)
        write_frame(root, stem, rgb=s.rgb, depth=depth, grasps=s.grasps, intrinsics=K, depth_format="tiff")
        stems.append(stem)
    return stems
