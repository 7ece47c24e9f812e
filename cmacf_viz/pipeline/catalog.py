"""The numbers ``cmacf-viz models`` prints about every registered network: parameter count and
output stride (built on torch's meta device: nothing is allocated or initialised), input, and
the CPU latency from the last ``bench/bench_models.py`` run where one exists."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

#: Written by bench/bench_models.py; read (if present) for the latency column.
BENCH_RESULTS = Path(__file__).resolve().parents[2] / "bench" / "results" / "bench_models.json"


def bench_latency(path: Path = BENCH_RESULTS) -> dict[str, float]:
    """Network name -> fp32 latency in ms from the bench results; empty when there are none."""
    try:
        rows = json.loads(path.read_text())["rows"]
        return {r["name"]: float(r["fp32_ms"]) for r in rows if r.get("fp32_ms") is not None}
    except (OSError, KeyError, ValueError, TypeError):
        return {}


def model_entries() -> list[dict[str, Any]]:
    """One entry per registered name: name, params, input, stride, reference params, latency."""
    import torch

    from cmacf_viz.models import create_model, list_models, model_info

    latency = bench_latency()
    entries = []
    for name in list_models():
        with torch.device("meta"):  # count parameters without allocating or initialising them
            model = create_model(name)
        info = model_info(name)
        entries.append(
            {
                "name": name,
                "params": sum(p.numel() for p in model.parameters()),
                "input_channels": info.input_channels,
                "modality": info.modality,
                "input_size": info.input_size,
                "stride": model.stride,
                "reference_params": info.reference_params,
                "latency_ms": latency.get(name),
                "description": info.description,
            }
        )
    return entries


def shipped_entries() -> list[dict[str, Any]]:
    """The checkpoints in ``model/``, each usable as ``--model NAME``: stem, the network its card
    names, and whether the card marks it official (no weights are loaded)."""
    from cmacf_viz.models.anyfile import card_is_official
    from cmacf_viz.models.checkpoints import CheckpointError, ModelCard
    from cmacf_viz.pipeline.instances import shipped_stems
    from cmacf_viz.pipeline.zoo import model_dir

    out = []
    for stem in shipped_stems():
        try:
            card = ModelCard.from_json(model_dir() / f"{stem}.json")
        except CheckpointError as e:
            out.append({"name": stem, "network": None, "kind": None, "error": str(e)})
            continue
        out.append({"name": stem, "network": str(card.model),
                    "kind": "official" if card_is_official(card) else "shipped"})
    return out
