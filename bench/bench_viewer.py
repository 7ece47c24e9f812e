"""Viewer latency in a real browser: "next sample" -> every model's overlays visible.

Measured with Playwright driving Debian Chromium against a real ``cmacf-viz serve``:

* **cold**: jump to a sample no model has run on yet (first inference of every model);
* **warm**: step with the ``N``/``P`` hotkeys to samples already in the prediction cache;
* **watch**: ``--watch DIR`` with CMACF-Net alone while a writer drops 224 x 224 frames into the
  folder faster than they can be processed; frames per second = distinct frames whose
  overlays reached the browser per second.

"Overlays visible" = the status line reads ``<id> · overlays N/N ready``; the server sends it
in the same atomic batch as the overlays, after them, and viser's client applies a batch in one
frame. Times run from the key or mouse press in the page (page clock) to that DOM change, and
also to two animation frames later (the frame that drew the overlays has gone to the
compositor). Both are watched with a MutationObserver, not a polling timer: polling the page
text every few ms took CPU from the software-rendered page and cut the watch rate by a third.
Targets (issue 6, this 2-core CPU): warm <= 300 ms, cold <= 1.5 s for five models, watch >= 3 fps.

    .venv/bin/python bench/bench_viewer.py [--models cmacf,grconvnet3,ggcnn,se-resunet,tf-grasp]
        [--samples 4] [--size 224] [--watch-seconds 12] [--threads 2]
        [--data demo --data ../shared/data/jacquard-samples]   # several datasets, side by side
"""

from __future__ import annotations

import argparse
import re
import statistics
import sys
import tempfile
import threading
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "tests" / "app"))

from browser_utils import (  # noqa: E402
    ServerProcess,
    browser_page,
    open_viewer,
    ready_text,
    wait_text,
)

FIVE = "cmacf,grconvnet3,ggcnn,se-resunet,tf-grasp"


def jump(page, sample_id: str) -> None:
    # viser's text inputs carry no id for their <label>: take the input of the label's row.
    box = page.locator("xpath=//label[normalize-space()='jump to id']/ancestor::div[.//input][1]//input")
    box.fill(sample_id)
    box.press("Tab")


#: In the page: the time of the last key or mouse press (capture phase, before viser sees it).
_PRESS_CLOCK_JS = """() => {
    window.__pressed = null;
    for (const ev of ['keydown', 'mousedown'])
        window.addEventListener(ev, () => { window.__pressed = performance.now(); }, {capture: true});
}"""

#: Resolves with [status seen, next frame] in page time: the status line is seen on the DOM
#: change that carries it; "next frame" is two animation frames later, by when the frame that
#: applied the overlays has been handed to the compositor.
_UNTIL_SHOWN_JS = """([text, timeoutMs]) => new Promise((resolve, reject) => {
    const has = () => document.body.textContent.replace(/\\s+/g, ' ').includes(text);
    const done = () => {
        const seen = performance.now();
        requestAnimationFrame(() => requestAnimationFrame(() => resolve([window.__pressed, seen, performance.now()])));
    };
    if (has()) { done(); return; }
    const obs = new MutationObserver(() => { if (has()) { obs.disconnect(); clearTimeout(timer); done(); } });
    const timer = setTimeout(() => { obs.disconnect(); reject(new Error('timed out: ' + text)); }, timeoutMs);
    obs.observe(document.body, {subtree: true, childList: true, characterData: true});
})"""


def until_shown(page, text: str, timeout: float) -> tuple[float, float]:
    """Seconds from the last press to the status line, and to the frame after it."""
    pressed, seen, frame = page.evaluate(_UNTIL_SHOWN_JS, [text, timeout * 1000])
    return (seen - pressed) / 1e3, (frame - pressed) / 1e3


def dataset_label(data: str | None) -> str:
    """How a ``--data`` value is named in the output: the demo set or its folder's name, with
    the image size of its first sample."""
    from cmacf_viz.data.open import open_dataset
    from cmacf_viz.data.synth import demo_path

    path = demo_path() if data in (None, "demo") else Path(data)
    ds = open_dataset(path)
    h, w = ds.load(0).shape
    return f"{'demo' if data in (None, 'demo') else path.name} ({len(ds)} samples, {w}x{h})"


def latency(args: argparse.Namespace, tmp: Path, data: str | None = None) -> dict[str, list]:
    """On ``data`` (a dataset path; None or "demo": the bundled demo set, 240 x 240
    Jacquard-layout scenes), as ``cmacf-viz serve --data`` opens it."""
    from cmacf_viz.data.open import open_dataset
    from cmacf_viz.data.synth import demo_path

    models = args.models.split(",")
    demo = data in (None, "demo")
    stems = open_dataset(demo_path() if demo else Path(data)).ids[: args.samples]
    cli = ["--no-record", "--threads", str(args.threads)]
    if not demo:
        cli += ["--data", str(data)]
    for m in models:
        cli += ["--model", m]
    srv = ServerProcess(cli, env={"OMP_NUM_THREADS": str(args.threads), "XDG_DATA_HOME": str(tmp / "xdg")})
    out: dict[str, list] = {"cold": [], "warm": [], "cold_frame": [], "warm_frame": []}
    try:
        with browser_page() as page:
            open_viewer(page, srv.url)
            page.evaluate(_PRESS_CLOCK_JS)
            wait_text(page, ready_text(stems[0], len(models)), timeout=300)
            page.wait_for_timeout(args.settle * 1000)  # let the prefetch of sample 1 finish
            # Cold: samples 2, 4, ... were never predicted (prefetch only reaches i + 1).
            cold_ids = stems[2::2]
            for sid in cold_ids:
                jump(page, sid)
                page.get_by_role("button", name="go").click()
                seen, frame = until_shown(page, ready_text(sid, len(models)), timeout=300)
                out["cold"].append(seen)
                out["cold_frame"].append(frame)
                page.wait_for_timeout(args.settle * 1000)
            # Warm: step back and forth through samples that are cached by now.
            hi = stems.index(cold_ids[-1]) if cold_ids else 0
            lo, current, step = max(0, hi - 4), hi, -1
            for _ in range(args.warm_steps if hi > lo else 0):
                if not lo <= current + step <= hi:
                    step = -step
                current += step
                page.keyboard.press("p" if step < 0 else "n")
                seen, frame = until_shown(page, ready_text(stems[current], len(models)), timeout=60)
                out["warm"].append(seen)
                out["warm_frame"].append(frame)
                page.wait_for_timeout(500)
            page.get_by_text("Latency", exact=True).click()  # open the folder to read the table
            page.wait_for_timeout(300)
            stages = page.inner_text("body")
            out["stages"] = [stages[stages.find("load "):stages.find("(ms; queue")]]
    finally:
        srv.stop()
    return out


def watch_fps(args: argparse.Namespace, tmp: Path) -> tuple[float, int, float]:
    """Frames shown per second while a writer produces frames at ``args.rate`` Hz."""
    import numpy as np

    from cmacf_viz.core.camera import Intrinsics
    from cmacf_viz.data.frames import write_frame

    folder = tmp / "watch"
    folder.mkdir()
    K = Intrinsics.default_for(args.size, args.size)
    rng = np.random.default_rng(0)
    base = np.full((args.size, args.size), 0.8, dtype=np.float32)

    def frame(i: int):
        d = base.copy()
        c = 40 + (i * 7) % (args.size - 80)
        d[c:c + 40, c:c + 30] = 0.7
        rgb = rng.integers(0, 255, (args.size, args.size, 3), dtype=np.uint8)
        return rgb, d

    rgb, d = frame(0)
    write_frame(folder, "w00000", rgb=rgb, depth=d, intrinsics=K, depth_format="tiff")
    srv = ServerProcess(["--watch", str(folder), "--model", "cmacf", "--no-record", "--threads", str(args.threads)],
                        env={"OMP_NUM_THREADS": str(args.threads), "XDG_DATA_HOME": str(tmp / "xdg")})
    stop = threading.Event()
    written = [1]

    def writer() -> None:
        i = 1
        while not stop.is_set():
            rgb, d = frame(i)
            write_frame(folder, f"w{i:05d}", rgb=rgb, depth=d, intrinsics=K, depth_format="tiff")
            written[0] = i + 1
            i += 1
            stop.wait(1.0 / args.rate)

    try:
        with browser_page() as page:
            open_viewer(page, srv.url)
            wait_text(page, "overlays 1/1 ready", timeout=120)
            # Each frame id the status line shows, timed on DOM change (no polling timer, which
            # would take CPU from the page being measured).
            page.evaluate("""() => {
                window.__shown = [];
                let last = null;
                new MutationObserver(() => {
                    const t = document.body.textContent.replace(/\\s+/g, ' ');
                    const m = t.match(/(w\\d{5}) · overlays 1\\/1 ready/);
                    if (m && m[1] !== last) { last = m[1]; window.__shown.push([m[1], performance.now()]); }
                }).observe(document.body, {subtree: true, childList: true, characterData: true});
            }""")
            th = threading.Thread(target=writer, daemon=True)
            th.start()
            page.wait_for_timeout(args.watch_seconds * 1000)
            stop.set()
            th.join()
            shown = page.evaluate("() => window.__shown")
            final = re.sub(r"\s+", " ", page.inner_text("body"))[:120]
    finally:
        srv.stop()
    if len(shown) < 2:
        raise RuntimeError(f"watch: the browser saw {len(shown)} frame(s); page says: {final}")
    span = (shown[-1][1] - shown[0][1]) / 1000
    if args.verbose:
        print("frames shown (id, ms):", [(f, round(t)) for f, t in shown])
    return (len(shown) - 1) / span, len(shown), written[0] / args.watch_seconds


def watch_fps_headless(args: argparse.Namespace, tmp: Path) -> tuple[float, float]:
    """The same loop in-process with no browser (a synthetic viser client): frames per second
    the server completes, and CMACF-Net's own predict time at this size, for the ratio."""
    import numpy as np
    import torch
    import viser
    from viser_testing import synthetic_client

    from cmacf_viz.app.viewer import ClientSession, ViewerApp
    from cmacf_viz.core.camera import Intrinsics
    from cmacf_viz.data.frames import write_frame
    from cmacf_viz.data.open import open_dataset
    from cmacf_viz.pipeline.predictor import Predictor

    torch.set_num_threads(args.threads)
    folder = tmp / "watch-headless"
    folder.mkdir()
    K = Intrinsics.default_for(args.size, args.size)
    rng = np.random.default_rng(1)

    def write(i: int) -> None:
        write_frame(folder, f"h{i:05d}", rgb=rng.integers(0, 255, (args.size, args.size, 3), dtype=np.uint8),
                    depth=np.full((args.size, args.size), 0.8, np.float32), intrinsics=K, depth_format="tiff")

    write(0)
    pred = Predictor.load("cmacf", init="random")
    sample = open_dataset(folder, format="frames").load(0)
    by_threads = {}
    for n in sorted({1, 2, args.threads}):  # side by side: intra-op threads on this busy CPU
        torch.set_num_threads(n)
        times = []
        for _ in range(6):  # one warm-up run, then the median of five
            t0 = time.perf_counter()
            pred.predict(sample, 5)
            times.append(time.perf_counter() - t0)
        by_threads[n] = statistics.median(times[1:])
    print("cmacf predict alone at 224: " + ", ".join(f"{n} thread(s) {t * 1e3:.0f} ms" for n, t in by_threads.items())
          + f" (2 / 1 = {by_threads[2] / by_threads[1]:.2f})")
    torch.set_num_threads(args.threads)
    predict_s = by_threads[args.threads]
    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    app = ViewerApp(server, open_dataset(folder, format="frames"), [pred], watch_dir=folder,
                    reopen=lambda: open_dataset(folder, format="frames"))
    shown: list[float] = []
    try:
        tab = synthetic_client(server)
        session = ClientSession(app, tab.client)
        app.sessions[tab.client.client_id] = session
        session.start()
        app.wait_idle(60)
        original = session._publish_status

        def publish() -> None:
            original()
            sid = session.sample.id if session.sample is not None else None
            if sid is not None and app.prediction(sid, "cmacf") is not None and (
                    not shown or sid != publish.last):  # type: ignore[attr-defined]
                publish.last = sid  # type: ignore[attr-defined]
                shown.append(time.perf_counter())

        publish.last = None  # type: ignore[attr-defined]
        session._publish_status = publish  # type: ignore[method-assign]
        deadline = time.perf_counter() + args.watch_seconds
        i = 1
        while time.perf_counter() < deadline:
            write(i)
            i += 1
            time.sleep(1.0 / args.rate)
    finally:
        app.stop()
        server.stop()
    loop_ms = [p.timings_ms["total"] for p in app.cache._items.values()]
    print(f"watch, no browser: predict inside the loop median {statistics.median(loop_ms):.0f} ms "
          f"over {len(loop_ms)} frames; alone {predict_s * 1e3:.0f} ms")
    errors = len(app.cache._errors)
    if errors:
        print(f"watch, no browser: {errors} frame(s) failed: {list(app.cache._errors.values())[:2]}")
    fps = (len(shown) - 1) / (shown[-1] - shown[0]) if len(shown) > 1 else 0.0
    return fps, predict_s


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--models", default=FIVE)
    ap.add_argument("--samples", type=int, default=6)
    ap.add_argument("--size", type=int, default=224)
    ap.add_argument("--threads", type=int, default=1,
                    help="torch threads in the server (1 is fastest while other jobs share the 2 cores)")
    ap.add_argument("--settle", type=float, default=4.0, help="seconds to let background work finish")
    ap.add_argument("--warm-steps", type=int, default=10)
    ap.add_argument("--watch-seconds", type=float, default=12.0)
    ap.add_argument("--rate", type=float, default=8.0, help="frames written per second in the watch test")
    ap.add_argument("--skip-watch", action="store_true")
    ap.add_argument("--verbose", action="store_true")
    ap.add_argument("--data", action="append", default=None, metavar="PATH",
                    help="dataset to step through (repeat for several, side by side in one run; 'demo' = the "
                         "bundled demo set, the default)")
    args = ap.parse_args()
    datasets = args.data or ["demo"]
    with tempfile.TemporaryDirectory() as td:
        tmp = Path(td)
        n = len(args.models.split(","))
        print(f"models ({n}): {args.models}; watch frames {args.size}x{args.size}; server torch threads {args.threads}")
        summary_rows = []
        for data in datasets:
            label = dataset_label(data)
            res = latency(args, tmp, data)
            med = {k: statistics.median(v) * 1e3 for k, v in res.items() if k in ("cold", "warm") and v}
            frame = {k: statistics.median(res[f"{k}_frame"]) * 1e3 for k in ("cold", "warm") if res[f"{k}_frame"]}
            print(f"--- {label}")
            for k in ("cold", "warm"):
                vals = ", ".join(f"{v * 1e3:.0f}" for v in res[k])
                target = 1500 if k == "cold" else 300
                print(f"{k:5s}: median {med.get(k, float('nan')):7.0f} ms  (target <= {target} ms)  runs: {vals}")
                if k in frame:
                    print(f"       to the next frame: median {frame[k]:7.0f} ms")
            if "cold" in med and "warm" in med:
                print(f"cold / warm = {med['cold'] / med['warm']:.1f}x")
            stage_text = re.sub(r"\s+", " ", res.get("stages", [""])[0])
            print(f"last sample's stages (ms): {stage_text}")
            summary_rows.append((label, med, frame))
        if len(summary_rows) > 1:
            base = summary_rows[0]
            print(f"\nside by side (medians, ms; ratio to {base[0]}):")
            print(f"{'dataset':44s} {'cold':>7s} {'frame':>7s} {'warm':>7s} {'frame':>7s} {'cold x':>7s} {'warm x':>7s}")
            for label, med, frame in summary_rows:
                ratio = {k: med.get(k, float("nan")) / base[1].get(k, float("nan")) for k in ("cold", "warm")}
                print(f"{label:44s} {med.get('cold', float('nan')):7.0f} {frame.get('cold', float('nan')):7.0f} "
                      f"{med.get('warm', float('nan')):7.0f} {frame.get('warm', float('nan')):7.0f} "
                      f"{ratio['cold']:7.2f} {ratio['warm']:7.2f}")
        if not args.skip_watch:
            fps, frames, wrote = watch_fps(args, tmp)
            print(f"watch: {fps:.2f} fps shown in the browser with cmacf alone ({frames} frames; writer "
                  f"{wrote:.1f} fps; target >= 3 fps)")
            hfps, predict_s = watch_fps_headless(args, tmp)
            print(f"watch, no browser (in-process client): {hfps:.2f} fps; cmacf predict alone "
                  f"{predict_s * 1e3:.0f} ms = {1 / predict_s:.2f} fps ceiling; browser/headless = "
                  f"{fps / hfps if hfps else float('nan'):.2f}")
    print("(shared 2-core machine: absolute times drift with load; compare ratios)")


if __name__ == "__main__":
    main()
