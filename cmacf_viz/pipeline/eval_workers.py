"""``eval --workers N``: the torchrun set-up on one machine without typing torchrun.

Starts N spawned processes with the environment torchrun would give them (``RANK``,
``WORLD_SIZE``, ``LOCAL_RANK``, ``MASTER_ADDR``/``MASTER_PORT`` on a free loopback port), each
running :func:`~cmacf_viz.pipeline.eval_shards.run_sharded`; the caller only waits. When one
worker fails the others are stopped (they would wait at the barrier), and the parts already
written stay for a rerun to resume from.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import socket
import time
from typing import Any


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _worker(rank: int, world: int, port: int, job: Any, threads: int) -> None:
    os.environ.update({"RANK": str(rank), "LOCAL_RANK": str(rank), "WORLD_SIZE": str(world),
                       "LOCAL_WORLD_SIZE": str(world), "GROUP_RANK": "0",
                       "MASTER_ADDR": "127.0.0.1", "MASTER_PORT": str(port),
                       "OMP_NUM_THREADS": str(threads)})
    import dataclasses

    import torch

    torch.set_num_threads(threads)
    from cmacf_viz.pipeline.eval_shards import run_sharded

    run_sharded(dataclasses.replace(job, threads=threads))


class WorkerFailed(RuntimeError):
    pass


def run_workers(job: Any, workers: int, threads: int | None = None) -> None:
    """Run ``job`` in ``workers`` processes and wait; raises :class:`WorkerFailed` when any
    worker exits with an error (after stopping the rest)."""
    if "WORLD_SIZE" in os.environ and int(os.environ["WORLD_SIZE"]) > 1:
        raise WorkerFailed("--workers under torchrun: torchrun already started the processes; drop --workers")
    per = threads or max(1, (os.cpu_count() or 1) // workers)
    ctx = mp.get_context("spawn")
    port = free_port()
    procs = [ctx.Process(target=_worker, args=(r, workers, port, job, per), name=f"eval-rank{r}")
             for r in range(workers)]
    for p in procs:
        p.start()
    failed: list[tuple[int, int]] = []
    try:
        while any(p.is_alive() for p in procs):
            failed = [(r, p.exitcode) for r, p in enumerate(procs) if p.exitcode not in (None, 0)]
            if failed:
                break
            time.sleep(0.1)
        failed = [(r, p.exitcode) for r, p in enumerate(procs) if p.exitcode not in (None, 0)]
    finally:
        for p in procs:
            if p.is_alive():
                p.terminate()
        for p in procs:
            p.join(10)
    if failed:
        r, code = failed[0]
        raise WorkerFailed(f"eval worker {r} of {workers} exited with code {code}; the parts written so far "
                           "are kept: rerun the same command to finish")
