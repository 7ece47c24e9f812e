"""``serve`` with no ``--model`` opens every checkpoint in model/: ours and the official ones."""

from __future__ import annotations

import pytest

from cmacf_viz.commands.serve import load_models
from cmacf_viz.pipeline.zoo import model_dir

OURS = ("cmacf", "ggcnn", "grconvnet3", "se-resunet", "tf-grasp")
OFFICIAL = ("ggcnn-cornell", "ggcnn2-cornell", "grconvnet3-cornell")


def test_default_models_are_ours_then_the_official_ones() -> None:
    missing = [n for n in OURS + OFFICIAL if not (model_dir() / f"{n}.safetensors").is_file()]
    if missing:
        pytest.skip(f"not shipped: {missing}")
    predictors, notice = load_models([], "cpu", "fp32", threads=1)
    labels = [p.label for p in predictors]
    assert sorted(labels[:len(OURS)]) == sorted(OURS) and labels[len(OURS):] == list(OFFICIAL)
    assert notice == ""  # every one has trained weights
    kinds = {p.label: p.kind for p in predictors}
    assert all(kinds[n] == "official" for n in OFFICIAL) and all(kinds[n] == "shipped" for n in OURS)
    networks = {p.label: p.name for p in predictors}
    assert networks["ggcnn2-cornell"] == "ggcnn2" and networks["grconvnet3-cornell"] == "grconvnet3"
    assert all("official" in p.title for p in predictors if p.label in OFFICIAL)
