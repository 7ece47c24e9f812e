"""bench/real_stats.py on the real Jacquard samples: the figures the synthetic levers were set
from (docs/data.md, "Synthetic data levers") come out of the real files."""

from __future__ import annotations

from pathlib import Path
from types import ModuleType

import numpy as np
import pytest

from cmacf_viz.data.synth.recipe import JACQUARD_JAW_STEP_FRAC, JACQUARD_TABLE_DEPTH_M


def test_sample_stats_of_a_known_image(real_stats: ModuleType) -> None:
    """A 20 x 10 px object on a 100 px image at 1.4 m, table 1.5 m; one group of jaws 1, 2, 4 x 5 px."""
    rs = real_stats
    depth = np.full((100, 100), 1.5, np.float32)
    mask = np.zeros((100, 100), bool)
    mask[40:50, 30:50] = True
    depth[mask] = 1.4
    g = np.array([[40, 45, 0.3, 12, 5], [40, 45, 0.3, 12, 10], [40, 45, 0.3, 12, 20], [60, 45, 0.0, 9, 7]], float)
    s = rs.sample_stats(depth, mask, g)
    assert s["area_frac"] == pytest.approx(0.02) and s["bbox_frac"] == pytest.approx(0.2)
    assert s["bbox_fill"] == pytest.approx(1.0)
    assert s["table_m"] == pytest.approx(1.5) and s["object_height_m"] == pytest.approx(0.1, abs=1e-5)
    assert s["rows"] == 4 and s["groups"] == 2 and sorted(s["rows_per_group"]) == [1, 3]
    assert s["jaw_step_frac"] == [pytest.approx(0.05)]
    assert s["jaw_multiple"] == pytest.approx([1, 2, 4])


def test_real_jacquard_statistics(jacquard_samples: Path, real_stats: ModuleType) -> None:
    """Table at 1.5 m, jaw sizes in steps of ~1.26 % of the side, multiples 1, 2, 3, 4, 6."""
    rs = real_stats
    st = rs.dataset_stats(jacquard_samples)
    assert st["samples"] == 13 and st["side_px"] == [1024]
    assert st["table_m"][2] == pytest.approx(JACQUARD_TABLE_DEPTH_M, abs=0.01)
    assert st["jaw_step_frac"][2] == pytest.approx(JACQUARD_JAW_STEP_FRAC, rel=0.05)
    hist = st["jaw_multiple_hist"]
    assert hist["other"] < 0.02 * sum(hist.values())
    assert all(hist[k] > 0 for k in ("1", "2", "3", "4", "6"))


def test_light_stats_of_a_known_image(real_stats: ModuleType) -> None:
    """A grey table at 200 with a 100-level shadow band beside the object: the ring's darkest
    tenth is the shadow (0.5 of the table); without the band it is the table (1.0)."""
    rs = real_stats
    rgb = np.full((100, 100, 3), 200, np.uint8)
    mask = np.zeros((100, 100), bool)
    mask[40:60, 40:60] = True
    rgb[mask] = (250, 40, 40)
    plain = rs.light_stats(rgb, mask)
    assert plain["table_luma"] == pytest.approx(200) and plain["shadow_ring"] == pytest.approx(1.0)
    assert plain["table_saturation"] == 0 and plain["table_luma_spread"] == 0
    rgb[40:60, 60:63] = 100  # a cast shadow 3 px wide on the object's right
    assert rs.light_stats(rgb, mask)["shadow_ring"] == pytest.approx(0.5)


def test_real_jacquard_light(jacquard_samples: Path, real_stats: ModuleType) -> None:
    """The real renders are softly lit: grey table, faint shadows (what --lighting jacquard matches)."""
    rs = real_stats
    st = rs.dataset_stats(jacquard_samples)
    assert st["shadow_ring"][0] > 0.8 and st["table_saturation"][4] < 0.05
