"""Full-scale Jacquard (issue 15, "Scale"): serve start, first page, server memory, inspect.

On a tree made by ``bench/make_big_jacquard.py`` (55,000 scenes by default), one run prints
side by side:

* ``serve --data TREE --model cmacf``: seconds to "Serving on";
* the first page in Chromium: from ``page.goto`` to the status line "overlays 1/1 ready"
  (CMACF-Net's overlays drawn), then the server's RSS;
* beside it, in the same run and alternating with it (``--rounds``): the demo's first page and
  the *floor*, a bare viser server whose page shows one markdown line (the client's own start:
  decompressing and compiling its bundle, the WebGL context under SwiftShader, React's first
  render), so the big tree's page is read against what any viser page costs on this machine;
* ``inspect --labels-only``: wall and CPU seconds, every core vs one;
* ``inspect`` with images, every core vs one, on a smaller tree (``--images-tree``; the full
  tree takes > 25 min per core) and extrapolated to the big tree's size.

CPU seconds (user + sys of the child) are printed beside wall seconds: on a machine shared with
other work the wall time says how busy it was, the CPU time what the work costs.

    .venv/bin/python bench/make_big_jacquard.py /tmp/jq55k
    .venv/bin/python bench/make_big_jacquard.py /tmp/jq500 --folders 100
    nice .venv/bin/python bench/bench_scale.py --tree /tmp/jq55k --images-tree /tmp/jq500
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "tests" / "app"))

from browser_utils import ServerProcess, browser_page, cli, wait_text  # noqa: E402

TARGETS = {"serve": 10.0, "first_page": 3.0, "rss_gb": 1.0, "labels_only": 30.0}
BEFORE = {"serve": 14.0, "first_page": 44.0, "labels_only": 98.0}  # issue 15, this machine


def children_cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def run_inspect(tree: Path, workers: int, labels_only: bool) -> tuple[float, float, dict]:
    """(wall s, CPU s, the --json report) of one ``cmacf-viz inspect``."""
    args = [*cli(), "inspect", str(tree), "--json", "--no-progress", "--workers", str(workers)]
    if labels_only:
        args.append("--labels-only")
    cpu0, t0 = children_cpu(), time.perf_counter()
    out = subprocess.run(args, capture_output=True, text=True, cwd=REPO, check=True)
    return time.perf_counter() - t0, children_cpu() - cpu0, json.loads(out.stdout)


def serve_and_first_page(tree: Path, model: str, browser: bool) -> dict[str, float]:
    import psutil

    out: dict[str, float] = {}
    t0 = time.perf_counter()
    srv = ServerProcess(["--data", str(tree), "--model", model, "--no-record", "--threads", "2"], timeout=600)
    out["serve"] = time.perf_counter() - t0
    try:
        proc = psutil.Process(srv.proc.pid)
        out["rss_serving_gb"] = proc.memory_info().rss / 2**30
        cpu = proc.cpu_times()
        out["serve_cpu"] = cpu.user + cpu.system
        if browser:
            with browser_page() as page:
                t0 = time.perf_counter()
                page.goto(srv.url)
                wait_text(page, "overlays 1/1 ready", timeout=600)
                out["first_page"] = time.perf_counter() - t0
                cpu = proc.cpu_times()
                out["first_page_server_cpu"] = cpu.user + cpu.system - out["serve_cpu"]
                t0 = time.perf_counter()
                page.keyboard.press("n")
                wait_text(page, "2/", timeout=120)
                wait_text(page, "overlays 1/1 ready", timeout=600)
                out["first_step"] = time.perf_counter() - t0
            out["rss_gb"] = proc.memory_info().rss / 2**30
    finally:
        srv.stop()
    return out


def floor_page() -> float:
    """Seconds from ``page.goto`` to a bare viser page showing one markdown line."""
    import viser

    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    server.on_client_connect(lambda client: client.gui.add_markdown("floor page ready"))
    try:
        with browser_page() as page:
            t0 = time.perf_counter()
            page.goto(f"http://127.0.0.1:{server.get_port()}")
            wait_text(page, "floor page ready", timeout=120)
            return time.perf_counter() - t0
    finally:
        server.stop()


def demo_page(model: str) -> float:
    """The bundled demo's first page, measured as the big tree's is."""
    srv = ServerProcess(["--model", model, "--no-record", "--threads", "2"], timeout=300)
    try:
        with browser_page() as page:
            t0 = time.perf_counter()
            page.goto(srv.url)
            wait_text(page, "overlays 1/1 ready", timeout=300)
            return time.perf_counter() - t0
    finally:
        srv.stop()


def first_pages(tree: Path, model: str, rounds: int) -> dict[str, list[float]]:
    """Big tree, demo and floor, round-robin, so drift on a shared CPU hits all three alike."""
    out: dict[str, list[float]] = {"tree": [], "demo": [], "floor": []}
    for _ in range(rounds):
        out["floor"].append(floor_page())
        out["demo"].append(demo_page(model))
        out["tree"].append(serve_and_first_page(tree, model, True)["first_page"])
    return out


def fmt(v: float | None, unit: str = "s") -> str:
    return "—" if v is None else f"{v:.2f} {unit}"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--tree", type=Path, default=Path("/tmp/jq55k"))
    ap.add_argument("--images-tree", type=Path, default=Path("/tmp/jq500"))
    ap.add_argument("--model", default="cmacf")
    ap.add_argument("--workers", type=int, default=len(os.sched_getaffinity(0)))
    ap.add_argument("--no-browser", action="store_true")
    ap.add_argument("--rounds", type=int, default=3, help="rounds of big tree / demo / floor first pages")
    ap.add_argument("--skip-serial-labels", action="store_true", help="skip inspect --labels-only -j 1 on the big tree")
    args = ap.parse_args()
    for t in (args.tree, args.images_tree):
        if not t.is_dir():
            sys.exit(f"{t}: not found; build it with bench/make_big_jacquard.py")
    w = args.workers
    print(f"tree {args.tree}, {w} workers, load average {os.getloadavg()[0]:.1f} at start", flush=True)

    res = serve_and_first_page(args.tree, args.model, not args.no_browser)
    print(f"serve: {json.dumps({k: round(v, 3) for k, v in res.items()})}", flush=True)
    pages = first_pages(args.tree, args.model, args.rounds) if not args.no_browser and args.rounds else {}
    if pages:
        print("first pages (s): " + json.dumps({k: [round(x, 2) for x in v] for k, v in pages.items()}), flush=True)

    lw, lc, rep = run_inspect(args.tree, w, labels_only=True)
    n = rep["samples"]
    print(f"inspect --labels-only -j {w}: {lw:.1f} s wall, {lc:.1f} s CPU, {n} samples, {rep['grasps']} grasps", flush=True)
    l1w = l1c = None
    if not args.skip_serial_labels:
        l1w, l1c, rep1 = run_inspect(args.tree, 1, labels_only=True)
        assert rep1 == rep, "the report depends on the number of workers"
        print(f"inspect --labels-only -j 1: {l1w:.1f} s wall, {l1c:.1f} s CPU", flush=True)

    iw, ic, irep = run_inspect(args.images_tree, w, labels_only=False)
    i1w, i1c, irep1 = run_inspect(args.images_tree, 1, labels_only=False)
    assert irep == irep1, "the report depends on the number of workers"
    m = irep["samples"]
    print(f"inspect (images) on {m} samples: -j {w} {iw:.1f} s wall ({ic:.1f} s CPU), -j 1 {i1w:.1f} s wall "
          f"({i1c:.1f} s CPU)", flush=True)

    print(f"\n| what ({n:,} scenes) | before (issue) | now | target |")
    print("| --- | --- | --- | --- |")
    print(f"| serve: \"Serving on\" | {BEFORE['serve']:.0f} s | {fmt(res.get('serve'))} "
          f"({fmt(res.get('serve_cpu'))} CPU) | ≤ {TARGETS['serve']:.0f} s |")
    print(f"| first page with overlays ({args.model}) | {BEFORE['first_page']:.0f} s | {fmt(res.get('first_page'))} "
          f"(server {fmt(res.get('first_page_server_cpu'))} CPU) | ≤ {TARGETS['first_page']:.0f} s |")
    if pages:
        med = {k: statistics.median(v) for k, v in pages.items()}
        print(f"| first page, median of {args.rounds} rounds: big tree / demo / bare viser page | — | "
              f"{med['tree']:.2f} / {med['demo']:.2f} / {med['floor']:.2f} s (tree = {med['tree'] / med['demo']:.2f}× "
              f"demo, {med['tree'] / med['floor']:.2f}× floor) | ≤ {TARGETS['first_page']:.0f} s |")
    print(f"| first step after it | — | {fmt(res.get('first_step'))} | — |")
    print(f"| server RSS after the first page | — | {fmt(res.get('rss_gb'), 'GiB')} | ≤ 1 GB |")
    print(f"| inspect --labels-only, {w} workers | {BEFORE['labels_only']:.0f} s (1 core) | {lw:.1f} s "
          f"({lc:.1f} s CPU) | ≤ {TARGETS['labels_only']:.0f} s |")
    if l1w is not None and l1c is not None:
        print(f"| inspect --labels-only, 1 worker | {BEFORE['labels_only']:.0f} s | {l1w:.1f} s ({l1c:.1f} s CPU) | — |")
    per_w, per_1 = iw / m, i1w / m
    print(f"| inspect with images, {w} workers ({m} scenes) | — | {iw:.1f} s ({ic:.1f} s CPU): {m / iw:.1f} "
          f"scenes/s, {per_w * n / 60:.0f} min for {n:,} | every core, progress |")
    print(f"| inspect with images, 1 worker ({m} scenes) | > 25 min for 55,000 | {i1w:.1f} s ({i1c:.1f} s CPU): "
          f"{m / i1w:.1f} scenes/s, {per_1 * n / 60:.0f} min for {n:,} | — |")
    print(f"\nratios: images {w} workers vs 1 = {i1w / iw:.2f}x wall; labels-only {w} vs 1 = "
          f"{(l1w / lw) if l1w else float('nan'):.2f}x wall; load average {os.getloadavg()[0]:.1f} at the end")


if __name__ == "__main__":
    main()
