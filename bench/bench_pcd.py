"""Cornell point-cloud parse: our vectorised ``pcd_to_depth`` against a per-line Python parse.

The per-line parse is what the community ``d.tiff`` tool does (GG-CNN's ``DepthImage.from_pcd``
style): read the lines, split each, skip non-point lines, ``np.sqrt`` per point into an image.
A 250,000-point ascii PCD in the real Cornell header layout is written to a temp dir; each
method runs after one untimed warm-up (imports, allocator), then in rounds of one per-line parse
and three of ours, so both see the same load, and the best time of each counts (the machine is
shared and its load comes in phases of seconds: noise only ever adds time, so the minimum over
a few seconds is the estimate; ratios matter, absolute times drift). Targets: >= 10x faster and
< 0.5 s.

    .venv/bin/python bench/bench_pcd.py [--points 250000] [--rounds 8]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from cmacf_viz.data.pcd_ascii import CORNELL_SHAPE, pcd_to_depth, write_cornell_pcd


def per_line_depth(path: Path, shape: tuple[int, int] = CORNELL_SHAPE) -> np.ndarray:
    """The reference per-line parse (missing pixels 0, as the community tool leaves them)."""
    img = np.zeros(shape)
    with open(path) as f:
        for line in f.readlines():
            ls = line.split()
            if len(ls) != 5:
                continue
            try:
                float(ls[0])
            except ValueError:
                continue
            i = int(ls[4])
            r, c = i // shape[1], i % shape[1]
            x, y, z = float(ls[0]), float(ls[1]), float(ls[2])
            img[r, c] = np.sqrt(x**2 + y**2 + z**2)
    return img / 1000.0


def make_cloud(path: Path, n: int, seed: int = 0) -> None:
    """Points like a Cornell scene: mm, robot-base frame, pixel indices in increasing order."""
    rng = np.random.default_rng(seed)
    h, w = CORNELL_SHAPE
    index = np.sort(rng.choice(h * w, size=n, replace=False))
    xyz = rng.normal([1500.0, -600.0, -100.0], [300.0, 200.0, 50.0], size=(n, 3))
    write_cornell_pcd(path, xyz, index)


def timed(fn):  # noqa: ANN001, ANN201
    """Wall time, CPU time (all threads of this process) and the result."""
    t0, c0 = time.perf_counter(), time.process_time()
    out = fn()
    return time.perf_counter() - t0, time.process_time() - c0, out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--points", type=int, default=250_000)
    ap.add_argument("--rounds", type=int, default=8)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "pcd0100.txt"
        make_cloud(path, args.points)
        size_mb = path.stat().st_size / 1e6
        fast_times, slow_times, fast_cpu, slow_cpu = [], [], [], []
        pcd_to_depth(path)
        per_line_depth(path)
        for _ in range(args.rounds):
            t, c, slow = timed(lambda: per_line_depth(path))
            slow_times.append(t)
            slow_cpu.append(c)
            for _ in range(3):
                t, c, fast = timed(lambda: pcd_to_depth(path))
                fast_times.append(t)
                fast_cpu.append(c)
        t_fast, t_slow = min(fast_times), min(slow_times)
    fast = np.asarray(fast)
    same = np.allclose(np.nan_to_num(fast, nan=0.0), np.asarray(slow), rtol=0, atol=1e-6)
    ratio = t_slow / t_fast
    print(f"ascii PCD: {args.points} points, {size_mb:.1f} MB, depth image {CORNELL_SHAPE[1]}x{CORNELL_SHAPE[0]}")
    print(f"per-line Python parse  : {t_slow * 1000:8.1f} ms (best of {len(slow_times)}; "
          f"median {np.median(slow_times) * 1000:.1f})")
    print(f"vectorised pcd_to_depth: {t_fast * 1000:8.1f} ms (best of {len(fast_times)}; "
          f"median {np.median(fast_times) * 1000:.1f})")
    print(f"ratio (wall)           : {ratio:8.1f}x   same depth image: {same}")
    print(f"ratio (CPU time)       : {min(slow_cpu) / min(fast_cpu):8.1f}x   "
          f"({min(slow_cpu) * 1000:.1f} ms vs {min(fast_cpu) * 1000:.1f} ms; ours may use 2 threads)")
    ok = ratio >= 10 and t_fast < 0.5 and same
    print(f"{'PASS' if ok else 'FAIL'}: target >= 10x and < 0.5 s")
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
