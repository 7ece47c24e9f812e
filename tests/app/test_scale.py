"""Scale: a tab connecting and stepping costs the same on 5,000 scenes as on 100.

Two Jacquard trees of links to one small generated scene (real files in the real layout, opened by
the real reader, served by a real viser server with the label editor installed, as ``serve``
does) are connected to in turn; the cheapest of several connects and steps is compared, so
a busy machine slows both alike. Work that is done once per dataset (listing, splits, the
samples table) happens at the first connect and is left out by a warm-up connect.
"""

from __future__ import annotations

import collections
import functools
import os
import time
from pathlib import Path

import numpy as np
import pytest
from viser_testing import synthetic_client

from cmacf_viz.data.base import DatasetBase
from cmacf_viz.data.jacquard import write_jacquard_scene
from cmacf_viz.data.open import open_dataset

SMALL, LARGE = 100, 5000


def linked_tree(root: Path, source: dict[str, Path], scenes: int, per_folder: int = 5) -> Path:
    """``scenes`` Jacquard views in folders of ``per_folder``, every file a link to ``source``."""
    for k in range(scenes):
        h = f"{k // per_folder:08x}obj"
        folder = root / h
        folder.mkdir(parents=True, exist_ok=True)
        view = k % per_folder
        for target in source.values():
            suffix = target.name.split("_", 2)[2]
            os.symlink(target, folder / f"{view}_{h}_{suffix}")
    return root


@pytest.fixture(scope="module")
def trees(tmp_path_factory: pytest.TempPathFactory) -> dict[int, Path]:
    base = tmp_path_factory.mktemp("scale")
    rng = np.random.default_rng(0)
    rgb = rng.integers(0, 255, (96, 128, 3), dtype=np.uint8)
    depth = np.full((96, 128), 0.8, np.float32)
    depth[30:60, 40:90] = 0.7
    grasps = np.array([[64.0, 45.0, 0.1, 40.0, 12.0], [64.0, 45.0, 0.1, 40.0, 24.0], [50.0, 40.0, 1.2, 30.0, 10.0]])
    source = write_jacquard_scene(base / "src", "feed", 0, rgb=rgb, perfect_depth=depth, grasps=grasps)
    return {n: linked_tree(base / f"tree{n}", source, n) for n in (SMALL, LARGE)}


class Served:
    """``serve --data TREE`` in process: the dataset, the label editor and the viewer."""

    def __init__(self, tree: Path, overlay: Path) -> None:
        import viser

        from cmacf_viz.app import editing
        from cmacf_viz.app.viewer import ViewerApp

        self.dataset = open_dataset(tree)
        self.editing = editing.make_editor_factory(self.dataset, overlay=overlay)
        self.server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
        self.app = ViewerApp(self.server, self.dataset, [], editor_factory=self.editing)
        self.tabs: list = []

    def connect(self) -> float:
        """Seconds for a new tab to connect and draw its first sample."""
        tab = synthetic_client(self.server)
        t0 = time.perf_counter()
        self.app._connect(tab.client)
        dt = time.perf_counter() - t0
        self.tabs.append(tab)
        assert tab.client.client_id in self.app.sessions, "the connect failed (traceback above)"
        return dt

    def step(self) -> float:
        session = self.app.sessions[self.tabs[-1].client.client_id]
        t0 = time.perf_counter()
        session.go(+1)
        return time.perf_counter() - t0

    def close(self) -> None:
        for tab in self.tabs:
            self.app._disconnect(tab.client)
        self.app.stop()
        self.editing.close()
        self.server.stop()


@pytest.fixture
def dataset_calls(monkeypatch: pytest.MonkeyPatch) -> collections.Counter:
    """Counts, per dataset size, each listing of ``ids`` and each per-sample reader call: work
    that walks the dataset shows as thousands of calls, whatever the machine's speed."""
    calls: collections.Counter = collections.Counter()
    ids = DatasetBase.ids

    def listed(self):
        calls[len(self), "ids"] += 1
        return ids.fget(self)

    monkeypatch.setattr(DatasetBase, "ids", property(listed))
    def counting(name: str):
        original = getattr(DatasetBase, name)

        @functools.wraps(original)
        def counted(self, *a, **kw):
            calls[len(self), name] += 1
            return original(self, *a, **kw)
        return counted

    for name in ("object_id", "label_path", "label_format", "files", "load", "load_labels"):
        monkeypatch.setattr(DatasetBase, name, counting(name))
    return calls


def per_size(calls: collections.Counter, n: int) -> int:
    return sum(v for (size, _), v in calls.items() if size == n)


def test_connect_and_step_do_not_grow_with_the_dataset(trees: dict[int, Path], tmp_path: Path,
                                                       dataset_calls: collections.Counter) -> None:
    served = {n: Served(trees[n], tmp_path / f"overlay{n}") for n in (SMALL, LARGE)}
    try:
        assert len(served[SMALL].dataset) == SMALL and len(served[LARGE].dataset) == LARGE
        dataset_calls.clear()
        for s in served.values():  # once per dataset: splits, the samples table, the label store
            s.connect()
            s.step()
        first = {n: per_size(dataset_calls, n) for n in served}
        # The one-time work reads object ids (splits, table) through ``object_ids()``, never
        # per sample: the first connect walks neither 100 nor 5,000 samples one call at a time
        # (the label editor's install once listed all ids for each sample: 25 million copies).
        assert first[LARGE] <= first[SMALL] + 10, (first, dataset_calls)
        dataset_calls.clear()
        connects: dict[int, list[float]] = {SMALL: [], LARGE: []}
        steps: dict[int, list[float]] = {SMALL: [], LARGE: []}
        for _ in range(4):  # interleaved, so that a busy moment hits both sizes
            for n, s in served.items():
                connects[n].append(s.connect())
                steps[n].extend(s.step() for _ in range(3))
        later = {n: per_size(dataset_calls, n) for n in served}
        assert later[LARGE] <= later[SMALL] + 10, (later, dataset_calls)
        c_small, c_large = min(connects[SMALL]), min(connects[LARGE])
        s_small, s_large = min(steps[SMALL]), min(steps[LARGE])
        print(f"connect {c_small * 1e3:.1f} ms ({SMALL}) vs {c_large * 1e3:.1f} ms ({LARGE}); "
              f"step {s_small * 1e3:.1f} vs {s_large * 1e3:.1f} ms")
        # 50x the data; O(N) work on connect (a 5,000-id list per call, a split set, a markdown
        # list of every sample) showed as 10-100x before. 3x plus 20 ms of timer noise is generous.
        assert c_large < 3 * c_small + 0.02, (connects, "connect grows with the dataset")
        assert s_large < 3 * s_small + 0.02, (steps, "a step grows with the dataset")
        for n, s in served.items():  # and each tab shows the right sample of the right total
            status = s.app.sessions[s.tabs[-1].client.client_id].status.content
            assert f"/{n}**" in status, status
    finally:
        for s in served.values():
            s.close()


def test_shared_work_is_done_before_the_first_tab(trees: dict[int, Path], tmp_path: Path,
                                                 monkeypatch: pytest.MonkeyPatch) -> None:
    """``serve`` builds the splits and the samples table once it has printed its URL: the first
    tab finds them ready, and a tab that races the build waits for it rather than building twice."""
    from cmacf_viz.app import session as session_mod
    from cmacf_viz.data import splits

    built: collections.Counter = collections.Counter()
    original = splits.viewer_splits

    def counted(dataset, *a, **kw):
        built["splits"] += 1
        time.sleep(0.3)  # a slow build, so the tab below connects while it runs
        return original(dataset, *a, **kw)

    monkeypatch.setattr(splits, "viewer_splits", counted)
    session_mod._SPLIT_CACHE.clear()
    served = Served(trees[LARGE], tmp_path / "overlay")
    try:
        thread = served.app.prepare_in_background()
        served.connect()  # during the build
        thread.join(timeout=30)
        assert not thread.is_alive()
        assert built["splits"] == 1
        table = served.app.tables.get()
        assert served.app.tables.get() is table and len(table.has_any) == LARGE
        served.connect()
        assert built["splits"] == 1
    finally:
        served.close()
