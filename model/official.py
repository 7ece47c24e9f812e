"""The official published checkpoints shipped beside ours: where each came from and how it is
converted (used by model/ship.py).

Each is converted once from the file in ``../shared/data/checkpoints`` into
``model/<name>.safetensors`` + card. The card keeps the provenance a reader needs to trust the
comparison: the upstream repository and file, what the weights were trained on, the paper, the
licence (both upstream repositories are BSD-3-Clause; their copyright lines and licence text are
in model/NOTICE), and the preprocessing used at inference.

Preprocessing follows the upstream rules, not a search on our evaluation sets: the networks were
trained on square crops of Cornell's 480-row frames (GG-CNN and GG-CNN2: 300 px; GR-ConvNet:
224 px) with inpainted depth, so inference crops the same *share* of any frame around its centre
(``crop_fraction``: 640 px of a 1024-px Jacquard frame for GG-CNN) and inpaints missing depth.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from cmacf_viz.models.checkpoints import ModelCard, file_sha256, load_checkpoint
from cmacf_viz.models.legacy import convert

BSD3 = "BSD-3-Clause"


@dataclass(frozen=True)
class OfficialSource:
    network: str
    file: str  # under ../shared/data/checkpoints
    repository: str
    upstream_path: str
    trained_on: str
    paper: str
    copyright: str
    trust_pickle: bool = False


OFFICIAL: dict[str, OfficialSource] = {
    "grconvnet3-cornell": OfficialSource(
        network="grconvnet3",
        file="grconvnet3-cornell-rgbd-ch16/epoch_17_iou_0.96",
        repository="https://github.com/skumra/robotic-grasping",
        upstream_path="trained-models/cornell-randsplit-rgbd-grconvnet3-drop1-ch16/epoch_17_iou_0.96",
        trained_on="Cornell grasping dataset, image-wise (random) split, RGB-D, 224 px crops; "
                   "16 channels, dropout 0.1 (reported 96 % IoU accuracy on its validation split)",
        paper="S. Kumra, S. Joshi, F. Sahin, 'Antipodal Robotic Grasping using Generative Residual "
              "Convolutional Neural Network', IROS 2020 (arXiv:1909.04810)",
        copyright="Copyright (c) 2019, Sulabh Kumra, Multi-Agent Bio-Robotics Laboratory (MABL), Rochester "
                  "Institute of Technology",
        trust_pickle=True,  # a whole-module pickle (torch 1.3): read once here with the restricted unpickler
    ),
    "ggcnn-cornell": OfficialSource(
        network="ggcnn",
        file="ggcnn-cornell/ggcnn_epoch_23_cornell_statedict.pt",
        repository="https://github.com/dougsm/ggcnn",
        upstream_path="release v0.1, ggcnn_weights_cornell.zip: ggcnn_weights_cornell/ggcnn_epoch_23_cornell_statedict.pt",
        trained_on="Cornell grasping dataset, depth only, 300 px crops",
        paper="D. Morrison, P. Corke, J. Leitner, 'Closing the Loop for Robotic Grasping: A Real-time, "
              "Generative Grasp Synthesis Approach', RSS 2018 (arXiv:1804.05172)",
        copyright="Copyright (c) 2018, Douglas Morrison, ARC Centre of Excellence for Robotic Vision (ACRV), "
                  "Queensland University of Technology",
    ),
    "ggcnn2-cornell": OfficialSource(
        network="ggcnn2",
        file="ggcnn2-cornell/epoch_50_cornell_statedict.pt",
        repository="https://github.com/dougsm/ggcnn",
        upstream_path="release v0.1, ggcnn2_weights_cornell.zip: ggcnn2_weights_cornell/epoch_50_cornell_statedict.pt",
        trained_on="Cornell grasping dataset, depth only, 300 px crops",
        paper="D. Morrison, P. Corke, J. Leitner, 'Learning robust, real-time, reactive robotic grasping', "
              "IJRR 39(2-3), 2020",
        copyright="Copyright (c) 2018, Douglas Morrison, ARC Centre of Excellence for Robotic Vision (ACRV), "
                  "Queensland University of Technology",
    ),
}


def provenance(src: OfficialSource, path: Path) -> dict[str, Any]:
    return {"official": True, "repository": src.repository, "upstream_file": src.upstream_path,
            "file_sha256": file_sha256(path), "trained_on": src.trained_on, "paper": src.paper,
            "licence": BSD3, "copyright": src.copyright, "notice": "model/NOTICE",
            "storage": "fp32"}


def convert_official(name: str, checkpoints: Path, model_dir: Path) -> ModelCard:
    """Convert ``name``'s official file into ``model_dir/name`` (unless the converted weights are
    already there from the same file) and return its card."""
    src = OFFICIAL[name]
    path = checkpoints / src.file
    if not path.is_file():
        raise FileNotFoundError(f"{path}: the official {src.network} checkpoint is not there")
    stem = model_dir / name
    prov = provenance(src, path)
    if stem.with_suffix(".json").is_file() and stem.with_suffix(".safetensors").is_file():
        _, card = load_checkpoint(stem)
        if card.extra.get("file_sha256") == prov["file_sha256"]:
            return card
    convert(path, stem, model=src.network, trust_pickle=src.trust_pickle,
            notes=(f"Official {src.network} weights from {src.repository} ({src.upstream_path}), trained on "
                   f"{src.trained_on}; converted to safetensors by model/ship.py, weights unchanged. "
                   "Accuracy: top-1, raster IoU, angle < 30 deg."),
            extra=prov)
    _, card = load_checkpoint(stem)
    card.training_data = {**card.training_data, "dataset": "cornell", "origin": "official release of the original "
                          "authors", "trained_on": src.trained_on, "repository": src.repository,
                          "status": "as published (not trained by us)"}
    return card
