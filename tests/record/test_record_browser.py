"""A recording opened in the offline Rerun web viewer in headless Chromium: the side-by-side
blueprint is there (one 2D view per model plus GT, each in its own grid cell, with the 3D view
and plots below). The viewer draws on a canvas, so the check is on pixels: every model's
rectangles are drawn in its colour, and each colour lies in its own grid cell."""

from __future__ import annotations

import io
import socket
import time
from pathlib import Path

import numpy as np
import pytest

from cmacf_viz.core.metric import evaluate_image
from cmacf_viz.core.prediction import MapWindow, Prediction
from cmacf_viz.record import replay as rp
from cmacf_viz.record.session import GT_COLOR, PALETTE, SessionRecorder

pytestmark = [pytest.mark.browser, pytest.mark.timeout(240)]
REPO = Path(__file__).resolve().parents[2]
MODELS = ["cmacf", "grconvnet3", "ggcnn"]
ARGS = ["--no-sandbox", "--use-gl=angle", "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
        "--disable-background-networking", "--disable-component-update", "--disable-sync", "--no-first-run"]
VIEWPORT = {"width": 1400, "height": 900}


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _predictions(sample) -> dict[str, Prediction]:
    """Near-GT rectangles (thick enough to find on screen) and a smooth quality blob."""
    out = {}
    h, w = sample.shape
    yy, xx = np.mgrid[0:112, 0:112]
    for k, m in enumerate(MODELS):
        valid = sample.valid_grasps
        g = valid[np.linspace(0, len(valid) - 1, 3).astype(int)].copy()  # spread over the object
        g[:, 0] += 6 * k
        g[:, 3:5] = [140.0, 60.0]  # big enough to find on a 1024 px frame shown at ~200 px
        q = (0.9 * np.exp(-((xx - 56) ** 2 + (yy - 56) ** 2) / 300.0)).astype(np.float32)
        maps = {"quality": q, "angle": np.zeros_like(q), "width": np.full_like(q, 30.0)}
        out[m] = Prediction(m, sample.id, g, [0.9, 0.8, 0.7], maps, MapWindow(0, 0, h, w, 112))
    return out


def _cell_of(mask: np.ndarray, grid_h: int, width: int) -> tuple[int, int] | None:
    ys, xs = np.nonzero(mask[:grid_h])
    if len(ys) < 150:  # rectangles, not just a score label
        return None
    return int(np.median(ys) >= grid_h / 2), int(np.median(xs) >= width / 2)


def _cells_with(mask: np.ndarray, grid_h: int, width: int, min_px: int = 60) -> set[tuple[int, int]]:
    """The 2x2 grid cells in which ``mask`` has at least ``min_px`` pixels."""
    out = set()
    for r in (0, 1):
        for c in (0, 1):
            cell = mask[r * grid_h // 2:(r + 1) * grid_h // 2, c * width // 2:(c + 1) * width // 2]
            if int(cell.sum()) >= min_px:
                out.add((r, c))
    return out


def test_recording_in_the_web_viewer(tmp_path, jacquard_samples, shots_dir):
    from PIL import Image
    from playwright.sync_api import sync_playwright

    from cmacf_viz.data.open import open_dataset

    ds = open_dataset(jacquard_samples)
    path = tmp_path / "session.rrd"
    with SessionRecorder(path, MODELS) as rec:
        for i in range(2):
            s = ds.load(i)
            preds = _predictions(s)
            rec.log_sample(i, s, preds, {m: evaluate_image(p.grasps, s.grasps) for m, p in preds.items()})
        rec.log_edit("moved grasp 0", sample_index=1)

    web, grpc = _free_port(), _free_port()
    plan = rp.plan(path, web=True, port=grpc, web_port=web)
    assert plan.url is not None and "127.0.0.1" in plan.url
    proc = rp.start(plan)
    try:
        with sync_playwright() as pw:
            browser = pw.chromium.launch(executable_path="/usr/bin/chromium", args=ARGS)
            page = browser.new_page(viewport=VIEWPORT)
            deadline = time.monotonic() + 170
            while True:
                try:
                    page.goto(plan.url)
                    break
                except Exception:
                    if time.monotonic() > deadline:
                        raise
                    time.sleep(1)
            cells: dict[str, tuple[int, int] | None] = {}
            shot, gt, photo = b"", set(), 0.0
            grid_h = int(VIEWPORT["height"] * 0.55)  # the grid takes the top 3/5 of the layout
            while time.monotonic() < deadline:
                page.wait_for_timeout(4000)
                try:
                    shot = page.screenshot(timeout=60_000)
                except Exception:  # a starved software renderer: try again until the deadline
                    continue
                img = np.asarray(Image.open(io.BytesIO(shot)).convert("RGB")).astype(np.int16)
                for m in MODELS:
                    colour = np.array(PALETTE[MODELS.index(m)], dtype=np.int16)
                    cells[m] = _cell_of(np.abs(img - colour).max(axis=2) <= 14, grid_h, img.shape[1])
                grid = img[:grid_h]
                photo = np.all((grid >= 150) & (grid <= 225), axis=2).mean()  # the grey Jacquard frames
                # GT in its own view and, as its own entity, in every model's view
                gt = _cells_with(np.abs(grid - np.array(GT_COLOR)).max(axis=2) <= 14, grid_h, img.shape[1])
                if all(cells.values()) and gt == {(0, 0), (0, 1), (1, 0), (1, 1)} and photo > 0.05:
                    break
            browser.close()
    finally:
        rp.stop(proc)
    assert proc.poll() is not None, "the viewer is still running"
    out = shots_dir / "recordings.png"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_bytes(shot)
    assert all(cells.values()), f"model rectangles not found on screen: {cells}"
    assert gt == {(0, 0), (0, 1), (1, 0), (1, 1)} and photo > 0.05, \
        f"GT not drawn in the GT view and every model view, or frames missing (GT cells {gt}, photo share {photo:.3f})"
    # No "latency" badge in the top bar right of the "Software rasterizer" note: the file is
    # loaded as a file, not streamed as live data whose age the viewer would show as latency
    # (that badge read e.g. "124.3 s latency" here before; the strip is blank without it).
    top = np.asarray(Image.open(io.BytesIO(shot)).convert("RGB")).astype(np.int16)[6:30, 220:430]
    assert (top.max(axis=2) < 180).mean() < 0.002, "a latency badge is shown in the top bar"
    # GT + 3 models in a 2x2 grid: GT top-left, then the models in reading order
    assert [cells[m] for m in MODELS] == [(0, 1), (1, 0), (1, 1)]
