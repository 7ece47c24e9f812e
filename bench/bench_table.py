"""The samples/triage table at research scale: sort, filter and page times at 55,000 rows, and
``serve --results`` on a 55,000-row results table until the triage is ready.

Everything is built here (nothing downloaded): a Jacquard-shaped id list (11,000 objects × 5
views), a results folder in the real format (``per_sample.parquet`` + ``summary.json``) with 1 and
with 5 model instances, the viewer app on a real viser server with an in-process client.
Figures printed side by side with the per-row Python path the app used before
(``labels.triage.Table`` + ``apply_view``), same rows, same answers.

    .venv/bin/python bench/bench_table.py [--rows 55000] [--models 5]
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "tests" / "app"))

from results_fixture import write_results  # noqa: E402
from scene_dataset import SceneDataset  # noqa: E402


class BigIds(SceneDataset):
    """``n`` samples named like Jacquard (``<view>_<object hash>``); loading any gives a small
    synthetic scene (the table never loads images; the first page shows one sample)."""

    def __init__(self, n: int, root: Path) -> None:
        super().__init__(n=4, root=root)
        self.n_all = n
        self._ids = [f"{i % 5}_{i // 5:032x}" for i in range(n)]

    @property
    def ids(self) -> list[str]:
        return list(self._ids)  # as DatasetBase.ids: a new list per call

    def __len__(self) -> int:
        return self.n_all

    def object_id(self, index: int) -> str | None:
        return f"{index // 5:032x}"

    def object_ids(self) -> list[str | None]:
        return [f"{i // 5:032x}" for i in range(self.n_all)]

    def load(self, index: int):
        s = super().load(index % 4)
        s.id = self._ids[index]
        return s


def ms(t0: float) -> float:
    return (time.perf_counter() - t0) * 1e3


def cpu_ms(c0: float) -> float:
    return (time.process_time() - c0) * 1e3


def bench_model(n: int, k: int, tmp: Path) -> dict[str, float]:
    from cmacf_viz.app import stored
    from cmacf_viz.app.triage_table import TriageTable
    from cmacf_viz.labels import triage

    ds = BigIds(n, tmp / "data")
    ids = ds.ids
    models = ["cmacf", "grconvnet3", "ggcnn", "se-resunet", "tf-grasp"][:k]
    t0 = time.perf_counter()
    rdir = write_results(tmp / f"res{k}", ids, models, object_ids=ds.object_ids(), shape=(1024, 1024))
    out = {"write_parquet_ms": ms(t0)}
    t0, c0 = time.perf_counter(), time.process_time()
    res = stored.load_results([rdir], ids)
    out["read_align_ms"], out["read_align_cpu_ms"] = ms(t0), cpu_ms(c0)
    oids = ds.object_ids()
    t0, c0 = time.perf_counter(), time.process_time()
    tt = TriageTable.build(ids, res.columns, object_ids=oids)
    out["build_table_ms"], out["build_table_cpu_ms"] = ms(t0), cpu_ms(c0)
    worst = triage.BUILTIN_VIEWS[0]
    t0 = time.perf_counter()
    order = tt.order(worst)
    out["view_worst_first_ms"] = ms(t0)
    t0 = time.perf_counter()
    tt.table.page(order, 0, 10, ["id", *[f"iou:{m}" for m in models], *[f"reason:{m}" for m in models]])
    out["page_ms"] = ms(t0)
    times, cpus = [], []
    for key in ["id", "object", f"iou:{models[0]}", f"dtheta:{models[0]}", f"reason:{models[0]}", "best",
                "disagreement"]:
        for desc in (False, True):
            t0, c0 = time.perf_counter(), time.process_time()
            tt.table.sorted_rows(key, desc)
            times.append(ms(t0))
            cpus.append(cpu_ms(c0))
    out["sort_first_max_ms"], out["sort_first_max_cpu_ms"] = max(times), max(cpus)
    t0 = time.perf_counter()
    tt.table.sorted_rows(f"iou:{models[0]}", True)
    out["sort_cached_ms"] = ms(t0)
    filters = {
        "reason": triage.View("r", reasons=("iou",), column=f"iou:{models[0]}"),
        "object substring": triage.View("o", object_id="00000000000000000000000000000a1"),
        "model + failures": triage.View("m", model=models[-1], failures_only=True, column="best", descending=True),
        "disagreement": triage.View("d", sort="disagreement", disagreement_only=True),
        "label suspects": triage.BUILTIN_VIEWS[2],
    }
    for name, v in filters.items():
        t0, c0 = time.perf_counter(), time.process_time()
        tt.order(v)
        out[f"filter[{name}]_ms"] = ms(t0)
        out[f"filter[{name}]_cpu_ms"] = cpu_ms(c0)
    t0 = time.perf_counter()
    tt.table.find("0_" + "0" * 28 + "abcd")
    tt.table.find("54321")
    tt.table.find("abcd")
    out["3 jumps_ms"] = ms(t0)
    # The per-row Python path the app had: EvalRow objects, dict table, apply_view.
    t0 = time.perf_counter()
    rows = [triage.EvalRow(ids[i], m.label, bool(m.columns.success[i]), float(m.columns.best_iou[i]),
                           float(m.columns.dtheta[i]), str(m.columns.reason[i]), float(m.columns.top_score[i]),
                           int(m.columns.n_gt[i]), i) for m in res.models for i in range(n)]
    dt = triage.Table.build(rows)
    sus = triage.label_suspects(dt)
    want = triage.apply_view(dt, worst, suspects=sus)
    out["python_rows_table_view_ms"] = ms(t0)
    assert want == tt.ids_of(order), "the numpy view differs from labels.triage.apply_view"
    return out


def bench_serve(n: int, k: int, tmp: Path) -> dict[str, float]:
    """``serve --results`` in-process: results read + ViewerApp + one tab connected with the
    triage table filled (no inference: the stored predictors answer)."""
    import viser

    sys.path.insert(0, str(REPO / "tests" / "app"))
    from viser_testing import synthetic_client

    from cmacf_viz.app import stored
    from cmacf_viz.app.editing import make_editor_factory
    from cmacf_viz.app.layout import model_color
    from cmacf_viz.app.viewer import ViewerApp

    ds = BigIds(n, tmp / "data")
    rdir = tmp / f"res{k}"
    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    try:
        t0, c0 = time.perf_counter(), time.process_time()
        entries, loaded = stored.results_for_serve([rdir], ds, [], model_color)
        t_read = ms(t0)
        editing = make_editor_factory(ds, overlay=tmp / f"overlay{k}", announce=False)
        stored.flag_edited(loaded, ds.ids, *stored.label_edits(editing))
        app = ViewerApp(server, ds, entries, editor_factory=editing, results=loaded)
        t_app = ms(t0)
        sc = synthetic_client(server)
        app._connect(sc.client)
        ed = app.sessions[sc.client.client_id].editor
        assert len(ed.queue) > 0, "triage empty"
        t_ready = ms(t0)
        cpu_ready = (time.process_time() - c0) * 1e3
        # A second tab: the table is built already, only its pages are made.
        t1 = time.perf_counter()
        sc2 = synthetic_client(server)
        app._connect(sc2.client)
        t_second = ms(t1)
        ed2 = app.sessions[sc2.client.client_id].editor
        t1 = time.perf_counter()
        ed2.triage_table.w_sort.value = f"IoU {loaded.models[0].label}"
        t_sort_gui = ms(t1)
        t1 = time.perf_counter()
        ed2.triage_table.w_reason.value = "iou"
        t_filter_gui = ms(t1)
        t1 = time.perf_counter()
        ed2.triage_table.turn(+1)
        t_page_gui = ms(t1)
        calls = sum(e.predictor.live_calls for e in entries)
        app.stop()
        editing.close()
    finally:
        server.stop()
    return {"read_results_ms": t_read, "app_ms": t_app, "triage_ready_ms": t_ready,
            "triage_ready_cpu_ms": cpu_ready, "second_tab_ms": t_second,
            "gui_sort_ms": t_sort_gui, "gui_filter_ms": t_filter_gui, "gui_next_page_ms": t_page_gui,
            "live_inference_calls": calls, "queue_len": len(ed.queue)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rows", type=int, default=55_000, help="samples")
    ap.add_argument("--models", type=int, default=5, help="model instances for the second run")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory(prefix="bench-table-") as d:
        tmp = Path(d)
        runs = {}
        for k in sorted({1, args.models}):
            runs[k] = (bench_model(args.rows, k, tmp), bench_serve(args.rows, k, tmp))
    print(f"table at {args.rows} samples (results rows = samples × models)")
    keys = list(next(iter(runs.values()))[0])
    head = " | ".join(f"{k} model{'s' * (k > 1)} ({args.rows * k} rows)" for k in runs)
    print(f"| measure | {head} |")
    print("|---" * (len(runs) + 1) + "|")
    for key in keys:
        print(f"| {key} | " + " | ".join(f"{runs[k][0][key]:.1f}" for k in runs) + " |")
    for key in next(iter(runs.values()))[1]:
        print(f"| serve: {key} | " + " | ".join(f"{runs[k][1][key]:.1f}" for k in runs) + " |")
    for k, (m, _s) in runs.items():
        worst_sort = max(m["sort_first_max_ms"], *(v for kk, v in m.items()
                                                    if kk.startswith("filter[") and not kk.endswith("_cpu_ms")))
        worst_cpu = max(m["sort_first_max_cpu_ms"], *(v for kk, v in m.items()
                                                      if kk.startswith("filter[") and kk.endswith("_cpu_ms")))
        print(f"{k} model(s): slowest sort/filter {worst_sort:.0f} ms wall, {worst_cpu:.0f} ms CPU (target ≤ 1000); "
              "python path for one view "
              f"{m['python_rows_table_view_ms']:.0f} ms vs numpy view {m['view_worst_first_ms']:.1f} ms "
              f"({m['python_rows_table_view_ms'] / max(m['view_worst_first_ms'], 1e-3):.0f}x)")
    for k, (_m, s) in runs.items():
        print(f"{k} model(s): serve --results triage ready in {s['triage_ready_ms'] / 1e3:.2f} s wall, "
              f"{s['triage_ready_cpu_ms'] / 1e3:.2f} s CPU of this process (target ≤ 3 s), "
              f"live inference calls {s['live_inference_calls']:.0f}")
    print(f"load average while it ran: {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores (wall times scale with it)")


if __name__ == "__main__":
    main()
