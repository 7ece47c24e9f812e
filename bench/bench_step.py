"""The server's share of a warm step: ``ClientSession.show`` on an in-process viser client with
every model's predictions cached, as ``serve`` runs it (label editor installed), for several
datasets side by side in one run.

No browser: this isolates what our code costs per step from what Chromium costs drawing it
(``bench/bench_viewer.py`` measures both together). Steps cycle over the first ``--samples``
samples, each already predicted and shown once, so nothing is inferred or decoded; the median of
``--rounds`` cycles is printed per dataset, with its ratio to the first dataset.

    .venv/bin/python bench/bench_step.py [--data demo --data ../shared/data/jacquard-samples]
        [--models cmacf,grconvnet3,ggcnn,se-resunet,tf-grasp] [--samples 4] [--rounds 5]
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "tests" / "app"))

import torch  # noqa: E402
import viser  # noqa: E402
from viser_testing import synthetic_client  # noqa: E402

from cmacf_viz.app.editing import make_editor_factory  # noqa: E402
from cmacf_viz.app.viewer import ViewerApp  # noqa: E402
from cmacf_viz.data.open import open_dataset  # noqa: E402
from cmacf_viz.data.synth import demo_path  # noqa: E402
from cmacf_viz.pipeline.instances import load_instances  # noqa: E402


def step_times(data: str, models: list[str], samples: int, rounds: int) -> list[float]:
    """Seconds per warm ``show`` on ``data`` (every step of every round)."""
    ds = open_dataset(demo_path() if data == "demo" else data)
    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    with tempfile.TemporaryDirectory() as overlay:
        editing = make_editor_factory(ds, overlay=overlay)
        app = ViewerApp(server, ds, load_instances(models), editor_factory=editing)
        try:
            tab = synthetic_client(server)
            app._connect(tab.client)
            session = app.sessions[tab.client.client_id]
            n = min(samples, len(ds))
            for i in range(n):
                app.worker.submit(i, app.model_names)
            if not app.wait_idle(600):
                raise RuntimeError(f"{data}: predictions did not finish")
            for i in range(n):  # every texture and overlay made once: what follows is warm
                session.show(i)
            app.wait_idle(60)
            times = []
            for _ in range(rounds):
                for i in range(n):
                    t0 = time.perf_counter()
                    session.show(i)
                    times.append(time.perf_counter() - t0)
                    tab.clear()
            return times
        finally:
            app.stop()
            editing.close()
            server.stop()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", action="append", help="demo or a dataset path (repeatable)")
    ap.add_argument("--models", default="cmacf,grconvnet3,ggcnn,se-resunet,tf-grasp")
    ap.add_argument("--samples", type=int, default=4)
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--threads", type=int, default=1)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    datasets = args.data or ["demo", str(REPO.parent / "shared" / "data" / "jacquard-samples")]
    models = [m for m in args.models.split(",") if m]
    print(f"{len(models)} models, {args.samples} samples x {args.rounds} rounds, load average "
          f"{os.getloadavg()[0]:.1f} at start", flush=True)
    medians = {}
    for data in datasets:
        times = step_times(data, models, args.samples, args.rounds)
        medians[data] = statistics.median(times)
        print(f"{data}: median {medians[data] * 1e3:.0f} ms (min {min(times) * 1e3:.0f}, max {max(times) * 1e3:.0f}, "
              f"{len(times)} steps)", flush=True)
    first = medians[datasets[0]]
    print("\n| dataset | server time of a warm step (median) | vs first |\n|---|---:|---:|")
    for data, m in medians.items():
        print(f"| {data} | {m * 1e3:.0f} ms | {m / first:.2f}× |")
    print(f"\nload average {os.getloadavg()[0]:.1f} at the end")


if __name__ == "__main__":
    main()
