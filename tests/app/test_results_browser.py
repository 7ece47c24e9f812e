"""``cmacf-viz serve --results DIR`` in a real Chromium: the triage table is filled from the
results file before any network ran, and one click on a triage row opens that sample (its stored
grasps drawn, marked as coming from the results)."""

from __future__ import annotations

import re

import numpy as np
import pytest
from browser_utils import (
    ServerProcess,
    browser_page,
    open_viewer,
    ready_text,
    save_small_png,
    wait_text,
)
from labels_frames import write_scene_frames
from results_fixture import write_results

pytestmark = [pytest.mark.browser, pytest.mark.timeout(240)]
IDS = ["frame000", "frame001", "frame002"]


def test_serve_results_triage_before_inference_and_row_click(tmp_path, shots_dir) -> None:
    data = tmp_path / "frames"
    write_scene_frames(data, n=3)
    rdir = write_results(tmp_path / "res", IDS, ["ggcnn", "grconvnet3"],
                         best_iou=np.array([[0.8, 0.7], [0.1, 0.4], [0.02, 0.01]]))
    srv = ServerProcess(["--data", str(data), "--format", "frames", "--no-record", "--results", str(rdir)],
                        env={"CMACF_VIZ_MODEL_DIR": str(tmp_path / "no-models")})
    try:
        assert "results: 6 per-sample results of 2 model instances" in srv.output
        assert "0 flagged stale" in srv.output
        with browser_page(1400, 900) as page:
            open_viewer(page, srv.url)
            # The first sample shows both models' stored grasps: "ready" with no network loaded.
            wait_text(page, ready_text(IDS[0], 2), timeout=60)
            page.get_by_text("Triage", exact=True).click()
            wait_text(page, "2 samples in triage", timeout=30)
            row = page.get_by_role("button", name=re.compile(r"^2 · frame002 · ✗✗ 0\.02 0\.01"))
            row.wait_for(timeout=30_000)  # the folder opens with an animation
            page.get_by_role("button", name=re.compile(r"^1 · frame001 ")).click()
            wait_text(page, ready_text(IDS[1], 2), timeout=60)
            page.get_by_role("button", name=re.compile(r"^▶ 1 · frame001 ")).last.wait_for(timeout=30_000)
            row.scroll_into_view_if_needed()
            page.wait_for_timeout(500)
            import cv2

            shot = cv2.imdecode(np.frombuffer(page.screenshot(), np.uint8), cv2.IMREAD_COLOR)[..., ::-1]
            save_small_png(shot, shots_dir / "viewer-triage-table.png")
        # Nothing was inferred: no network was loaded (the server never imported one).
        assert "live: loading" not in srv.output
    finally:
        rc = srv.stop()
    assert rc == 0, srv.output
