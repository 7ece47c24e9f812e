"""Scene and label statistics of Jacquard-format datasets, side by side, so the synthetic
generator's ranges can be compared with real Jacquard in the real data's own terms.

    .venv/bin/python bench/real_stats.py /work/shared/data/jacquard-samples runs/synth2000 cmacf_viz/demo \
        [--max-samples 400] [--json OUT.json]

Everything is measured from the files alone (mask, perfect depth, grasps.txt), never from a
generator's manifest, so a real and a synthetic set are measured the same way:

* object size: mask area / image area, sqrt(area) / side, union-bbox longest side / side;
* depth (metres): the table (median depth off the mask), the nearest object point, and the
  object height above the table (table - nearest);
* labels: rows and jaw groups (same x, y, angle, opening: ``core.jawgroups``) per scene, rows
  per group, opening / side, jaw / side, the jaw *step* of a group (smallest positive gap
  between its sorted jaws) / side and every jaw as a multiple of its group's step;
* light (from RGB.png): the table's brightness (median luma away from the objects), its spread
  and saturation, and the *shadow ring*: the darkest tenth of a band 3 % of the side wide around
  the mask, over the table's brightness (1: no visible shadow; a hard cast shadow: ~0.5).

The real samples may inform the generator's *ranges* (issue 13 says to measure them); accuracy
on them must never choose anything, and this script computes none.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

QUANTILES = (5, 25, 50, 75, 95)
JAW_MULTIPLES = (1, 2, 3, 4, 6)
RING_FRAC = 0.03  # width of the shadow ring around the mask, as a share of the image side
LIGHT_KEYS = ("table_luma", "table_luma_spread", "table_saturation", "shadow_ring")


def _q(values: npt.ArrayLike) -> list[float] | None:
    v = np.asarray(values, dtype=np.float64)
    v = v[np.isfinite(v)]
    return [round(float(x), 4) for x in np.percentile(v, QUANTILES)] if len(v) else None


def light_stats(rgb: npt.NDArray[np.uint8], mask: npt.NDArray[np.bool_]) -> dict[str, float]:
    """How the scene is lit, from the image and the mask alone (module docstring: light)."""
    import cv2

    luma = cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY).astype(np.float64)
    m8 = mask.astype(np.uint8)
    d = max(2, round(RING_FRAC * max(mask.shape)))
    ring = (cv2.dilate(m8, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * d + 1, 2 * d + 1))) > 0) & ~mask
    near = cv2.dilate(m8, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (8 * d + 1, 8 * d + 1))) > 0
    far = ~near if (~near).any() else ~mask  # the table away from objects and their shadows
    table = float(np.median(luma[far]))
    sat = cv2.cvtColor(rgb, cv2.COLOR_RGB2HSV)[..., 1][far]
    out = {"table_luma": table, "table_luma_spread": float(np.percentile(luma[far], 95) - np.percentile(luma[far], 5)) / max(table, 1.0),
           "table_saturation": float(np.median(sat)) / 255.0}
    out["shadow_ring"] = float(np.percentile(luma[ring], 10)) / max(table, 1.0) if ring.any() else np.nan
    return out


def sample_stats(depth: npt.NDArray[np.float32], mask: npt.NDArray[np.bool_], grasps: npt.NDArray[np.float64],
                 rgb: npt.NDArray[np.uint8] | None = None) -> dict[str, Any]:
    """Per-image figures (sizes relative to the image side, so 240 px and 1024 px compare)."""
    from cmacf_viz.core.jawgroups import jaw_groups

    side = float(max(mask.shape))
    out: dict[str, Any] = {"side": side, "area_frac": float(mask.mean())}
    out["sqrt_area_frac"] = float(np.sqrt(mask.sum())) / side
    ys, xs = np.nonzero(mask)
    out["bbox_frac"] = (max(int(xs.max() - xs.min()), int(ys.max() - ys.min())) + 1) / side if len(xs) else np.nan
    # how much of its bounding box the object covers: thin, sparse shapes score low
    out["bbox_fill"] = float(mask.sum()) / ((int(np.ptp(xs)) + 1) * (int(np.ptp(ys)) + 1)) if len(xs) else np.nan
    off = np.isfinite(depth) & ~mask
    on = np.isfinite(depth) & mask
    table = float(np.median(depth[off])) if off.any() else np.nan
    nearest = float(np.percentile(depth[on], 1)) if on.any() else np.nan  # 1st percentile: robust to specks
    out.update(table_m=table, object_near_m=nearest, object_height_m=table - nearest)
    g = grasps[np.all(np.isfinite(grasps), axis=1)] if len(grasps) else np.zeros((0, 5))
    groups = jaw_groups(g)
    out["rows"] = len(g)
    out["groups"] = len(groups)
    out["rows_per_group"] = groups.sizes.tolist()
    out["opening_frac"] = (g[:, 3] / side).tolist()
    out["jaw_frac"] = (g[:, 4] / side).tolist()
    steps, mult = [], []
    for members in groups.members:
        jaws = np.sort(g[members, 4])
        gaps = np.diff(jaws)
        gaps = gaps[gaps > 1e-6]
        if len(gaps) == 0:
            continue
        step = float(gaps.min())
        steps.append(step / side)
        mult.extend((jaws / step).tolist())
    out["jaw_step_frac"] = steps
    out["jaw_multiple"] = mult
    out["opening_in_steps"] = [] if not steps else (g[:, 3] / (np.median(steps) * side)).tolist()
    out.update(light_stats(rgb, mask) if rgb is not None else dict.fromkeys(LIGHT_KEYS, np.nan))
    return out


def dataset_stats(root: str | Path, max_samples: int | None = None) -> dict[str, Any]:
    """Statistics of every sample (or ``max_samples`` spread evenly over the set) of ``root``."""
    from cmacf_viz.data.jacquard import JacquardDataset

    ds = JacquardDataset(root)
    n = len(ds)
    if n == 0:
        raise SystemExit(f"{root}: no Jacquard scenes")
    idx = np.arange(n) if not max_samples or max_samples >= n else np.linspace(0, n - 1, max_samples).round().astype(int)
    per = []
    for i in idx:
        s = ds.load(int(i))
        if s.depth is None or "mask" not in s.meta:
            raise SystemExit(f"{ds.records[int(i)].id}: needs perfect_depth.tiff and mask.png")
        per.append(sample_stats(s.depth, np.asarray(s.meta["mask"], bool), s.grasps, s.rgb))
    cat = {k: np.concatenate([np.atleast_1d(np.asarray(p[k], dtype=np.float64)) for p in per])
           for k in ("opening_frac", "jaw_frac", "jaw_step_frac", "jaw_multiple", "opening_in_steps")}
    rpg = np.concatenate([np.asarray(p["rows_per_group"], int) for p in per])
    mult = cat["jaw_multiple"]
    near = np.abs(mult[:, None] - np.array(JAW_MULTIPLES)[None, :]) <= 0.15 if len(mult) else np.zeros((0, 5), bool)
    res: dict[str, Any] = {"root": str(root), "samples": len(per), "of": n,
                           "side_px": sorted({int(p["side"]) for p in per})}
    for k in ("area_frac", "sqrt_area_frac", "bbox_frac", "bbox_fill", "table_m", "object_near_m", "object_height_m", "rows", "groups",
              *LIGHT_KEYS):
        res[k] = _q([p[k] for p in per])
    for k, v in cat.items():
        res[k] = _q(v)
    res["rows_per_group_hist"] = {str(b): int((rpg == b).sum()) for b in range(1, 6)} | {">5": int((rpg > 5).sum())}
    res["jaw_multiple_hist"] = {str(m): int(near[:, j].sum()) for j, m in enumerate(JAW_MULTIPLES)} | {
        "other": int((~near.any(axis=1)).sum()) if len(mult) else 0}
    res["opening_hist_frac"] = _hist(cat["opening_frac"], [0, 0.01, 0.02, 0.03, 0.05, 0.08, 0.12, 0.2, 1.0])
    res["jaw_hist_frac"] = _hist(cat["jaw_frac"], [0, 0.01, 0.02, 0.03, 0.04, 0.06, 0.08, 0.12, 1.0])
    return res


def _hist(values: npt.NDArray[np.float64], edges: list[float]) -> dict[str, float]:
    """Share of values per bin (so sets of any size compare)."""
    counts, _ = np.histogram(values, bins=edges)
    total = max(int(counts.sum()), 1)
    return {f"{a:g}-{b:g}": round(c / total, 3) for a, b, c in zip(edges[:-1], edges[1:], counts, strict=True)}


def _fmt(v: Any) -> str:
    if isinstance(v, list) and v and isinstance(v[0], float):
        return f"{v[2]:.3g} [{v[0]:.3g}–{v[4]:.3g}]"
    if isinstance(v, dict):
        return " ".join(f"{k}:{x}" for k, x in v.items())
    return str(v)


ROWS = [("samples", "samples (of)"), ("side_px", "side px"), ("area_frac", "mask area / image"),
        ("sqrt_area_frac", "sqrt(mask area) / side"), ("bbox_frac", "mask bbox / side"),
        ("bbox_fill", "mask area / bbox area"), ("table_m", "table depth m"),
        ("object_near_m", "nearest object depth m"), ("object_height_m", "object height m"), ("rows", "grasps / scene"),
        ("groups", "jaw groups / scene"), ("rows_per_group_hist", "rows per group (count)"),
        ("opening_frac", "opening / side"), ("opening_hist_frac", "opening / side (share)"), ("jaw_frac", "jaw / side"),
        ("jaw_hist_frac", "jaw / side (share)"), ("jaw_step_frac", "jaw step / side"),
        ("jaw_multiple_hist", "jaw / step (count)"), ("opening_in_steps", "opening / jaw step"),
        ("table_luma", "table brightness (luma)"), ("table_luma_spread", "table brightness p95-p5 / median"),
        ("table_saturation", "table saturation"), ("shadow_ring", "shadow ring (darkest tenth / table)")]


def markdown(stats: list[dict[str, Any]]) -> str:
    """One row per statistic, one column per set: median [p5–p95] for distributions."""
    head = "| statistic | " + " | ".join(Path(s["root"]).name for s in stats) + " |"
    lines = [head, "|---" * (len(stats) + 1) + "|"]
    for key, title in ROWS:
        cells = [f"{s['samples']} ({s['of']})" if key == "samples" else _fmt(s.get(key)) for s in stats]
        lines.append(f"| {title} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("roots", nargs="+", help="Jacquard-format folders")
    ap.add_argument("--max-samples", type=int, default=400, help="at most this many samples per set, spread evenly")
    ap.add_argument("--json", type=Path, help="also write the statistics here")
    args = ap.parse_args(argv)
    stats = [dataset_stats(r, args.max_samples) for r in args.roots]
    print(markdown(stats))
    if args.json:
        args.json.write_text(json.dumps(stats, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
