"""``cmacf-viz eval`` throughput with 1 and 2 processes side by side, and the merge time.

Datasets: the 13 real Jacquard samples (1024 px, ``../shared/data/jacquard-samples``) and a
generated set of ``--scenes`` synthetic scenes (``cmacf-viz synth``, ``--size`` px; made once and
reused from ``--cache``). For each, the same ``cmacf-viz eval`` command line runs as a fresh
process (``--no-resume``, a new output folder): one process with all threads, one process with
one thread, and ``--workers 2`` (two ranks, gloo, one thread each, exactly what
``torchrun --nproc-per-node 2`` runs). samples/s is over the command's whole wall time (start-up,
model load, evaluation, merge, writing; parts of 4 samples for the 13, the default 64 for the
synthetic set); ``merge`` is rank 0 reading and checking every part,
``write`` the parquet/CSV/summary/plot; eval-only/s is over the busiest rank's evaluation time
(its parts' load + forward + preprocess/decode/metric), i.e. without start-up and merge. The rows of the 2-process run are checked to equal the
1-process run's. Last, merge and read at Jacquard scale (``--rows``, 55,000): the synthetic
run's rows repeated as parts, merged as rank 0 merges, read back with ``read_results``.

    nice .venv/bin/python bench/bench_eval.py [--model ggcnn] [--scenes 1000] [--size 128]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SHARED = ROOT.parent / "shared" / "data" / "jacquard-samples"
CLI = [sys.executable, "-m", "cmacf_viz.cli"]


def synth_set(cache: Path, scenes: int, size: int) -> Path:
    d = cache / f"synth-{scenes}-{size}"
    manifest = d / "synth.json"
    if manifest.is_file() and json.loads(manifest.read_text()).get("scenes") == scenes:
        return d
    t0 = time.perf_counter()
    subprocess.run([*CLI, "synth", str(d), "--scenes", str(scenes), "--seed", "0", "--size", str(size),
                    "--workers", "2", "--quiet"], check=True)
    print(f"generated {scenes} scenes at {size} px in {time.perf_counter() - t0:.0f} s -> {d}")
    return d


def run_eval(data: Path, out: Path, model: str, extra: list[str], threads: int) -> dict[str, float]:
    env = {**os.environ, "OMP_NUM_THREADS": str(threads), "XDG_DATA_HOME": str(out.parent / "xdg")}
    cmd = [*CLI, "eval", "--model", model, "--data", str(data), "--out", str(out), "--no-progress",
           "--no-resume", "--threads", str(threads), *extra]
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if proc.returncode != 0:
        raise SystemExit(f"eval failed: {' '.join(cmd)}\n{proc.stderr[-3000:]}")
    run = json.loads((out / "eval_run.json").read_text())
    n = json.loads((out / "summary.json").read_text())["samples"]
    # the busiest rank's evaluation time (load + forward + the rest, summed over its parts):
    # the run's speed without process start-up, model loading, merge and writing
    busy = [0.0] * run["world_size"]
    for d in run["parts_dirs"]:
        for f in (out / d).glob("part_*.json"):
            doc = json.loads(f.read_text())
            busy[doc["part"] % run["world_size"]] += sum(doc["timing_s"].values())
    return {"samples": n, "wall_s": wall, "per_s": n / wall, "eval_per_s": n / max(busy),
            "merge_s": run["merge_s"], "write_s": run["write_s"]}


def bench_scale(out: Path, rows_wanted: int, tmp: Path) -> dict[str, float]:
    """Merge and read at Jacquard scale: the rows of a finished run repeated (new ids and
    indices) to ``rows_wanted``, written as parts of 64, then merged exactly as rank 0 merges
    (read + check every part, results rows, sort, parquet) and read back with read_results."""
    import dataclasses

    from cmacf_viz.core.modelspec import ModelSpec
    from cmacf_viz.pipeline.eval_outputs import result_columns, results_table
    from cmacf_viz.pipeline.eval_parts import Part, part_ranges, read_part, write_part
    from cmacf_viz.pipeline.eval_shards import EvalInstance, EvalJob, Unit, merge_unit
    from cmacf_viz.results import read_results, sort_table, write_table

    unit_dir = next((out / ".parts").iterdir())
    base = []
    for f in sorted(unit_dir.glob("part_*.json")):
        p = int(f.stem.split("_")[1])
        doc = json.loads(f.read_text())
        base.extend(read_part(unit_dir, doc["key"], p, doc["indices"]).rows)
    rows = []
    for k in range(rows_wanted):
        r = base[k % len(base)]
        rows.append(dataclasses.replace(r, id=f"{r.id}#{k // len(base)}", index=k))
    inst = EvalInstance(ModelSpec("ggcnn", label="ggcnn", explicit_label=True))
    job = EvalJob(instances=(inst,), data=out, out=tmp)
    ranges = part_ranges(len(rows), 64, 4)
    unit = Unit(inst, 0, job.split, list(range(len(rows))), ranges, key="bench", dir=tmp / "parts",
                meta={"model": "ggcnn", "checkpoint": None, "checkpoint_hash": "x", "preprocessing": {}})
    for p, (a, b) in enumerate(ranges):
        write_part(unit.dir, "bench", Part(p, list(range(a, b)), rows[a:b], [], {}, unit.meta))
    t0 = time.perf_counter()
    res = merge_unit(unit, job)
    t1 = time.perf_counter()
    table = sort_table(results_table([result_columns(res, label="ggcnn", model_name="ggcnn", checkpoint=None,
                                                     checkpoint_hash="x", split=None)]), ["ggcnn"])
    write_table(table, tmp / "per_sample.parquet")
    t2 = time.perf_counter()
    back = read_results(tmp)
    t3 = time.perf_counter()
    assert len(back) == rows_wanted
    return {"parts": len(ranges), "merge_s": t1 - t0, "table_s": t2 - t1, "read_s": t3 - t2,
            "mb": (tmp / "per_sample.parquet").stat().st_size / 1e6}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--model", default="ggcnn")
    ap.add_argument("--scenes", type=int, default=1000)
    ap.add_argument("--size", type=int, default=128)
    ap.add_argument("--cache", type=Path, default=Path(tempfile.gettempdir()) / "cmacf-bench-eval")
    ap.add_argument("--cores", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--rows", type=int, default=55_000, help="rows of the merge/read-at-scale step")
    args = ap.parse_args()
    sets = []
    if SHARED.is_dir():
        sets.append(("real Jacquard (13, 1024 px)", SHARED, 4))  # 4 parts: both ranks get work
    else:
        print(f"(skipping the real samples: {SHARED} not present)")
    sets.append((f"synthetic ({args.scenes}, {args.size} px)", synth_set(args.cache, args.scenes, args.size), 64))
    configs = [("1 process", [], args.cores), ("1 process, 1 thread", [], 1),
               ("2 processes (--workers 2)", ["--workers", "2"], 1)]
    try:
        load = os.getloadavg()[0]
    except OSError:
        load = float("nan")
    print(f"model {args.model}; {args.cores} cores; load average {load:.1f} at start")
    print(f"{'dataset':32s} {'run':28s} {'samples':>7s} {'wall s':>8s} {'samples/s':>10s} "
          f"{'eval-only/s':>11s} {'merge s':>8s} {'write s':>8s}")
    with tempfile.TemporaryDirectory(prefix="bench-eval-") as tmp:
        for name, data, part in sets:
            figures = {}
            for run, extra, threads in configs:
                out = Path(tmp) / f"{len(figures)}-{data.name}"
                f = run_eval(data, out, args.model, [*extra, "--part-size", str(part)], threads)
                figures[run] = (f, out)
                print(f"{name:32s} {run:28s} {f['samples']:7.0f} {f['wall_s']:8.1f} {f['per_s']:10.2f} "
                      f"{f['eval_per_s']:11.2f} {f['merge_s']:8.3f} {f['write_s']:8.2f}", flush=True)
            (one, out1), (two, out2) = figures["1 process"], figures["2 processes (--workers 2)"]
            same = (out1 / "per_sample.parquet").read_bytes() == (out2 / "per_sample.parquet").read_bytes()
            print(f"{name:32s} 2 processes / 1 process: {two['per_s'] / one['per_s']:.2f}x samples/s "
                  f"({two['eval_per_s'] / one['eval_per_s']:.2f}x eval-only); "
                  f"2 processes / 1 process 1 thread: {two['per_s'] / figures['1 process, 1 thread'][0]['per_s']:.2f}x; "
                  f"parquet byte-identical: {'yes' if same else 'NO'}")
        big = Path(tmp) / "scale"
        f = bench_scale(out1, args.rows, big)
        print(f"at scale: {args.rows} rows in {f['parts']} parts: merge (read + check parts) {f['merge_s']:.2f} s, "
              f"results table (rows, sort, parquet) {f['table_s']:.2f} s ({f['mb']:.1f} MB), "
              f"read_results {f['read_s']:.2f} s")
    try:
        print(f"load average {os.getloadavg()[0]:.1f} at the end")
    except OSError:
        pass


if __name__ == "__main__":
    main()
