"""Where everything lives in a cmacf-viz recording: entity paths, frames and timelines.

One place for the names, so the session recorder, the batch recorder, the blueprint, the docs
(docs/recordings.md) and the tests agree. Plain strings; only labels that are not plain names go through rerun's path escaping.

Spaces are tied together with Rerun's named coordinate frames rather than by nesting paths, so
the 2D overlays can stay at the top level (``/gt``, ``/models/<name>``) and still sit in the
same image space as ``/input/rgb``:

* ``world`` -> ``camera``: the camera pose (a ``Transform3D`` at :data:`CAMERA`; identity,
  since datasets give no extrinsics); ``/input/points`` is in ``camera`` (metres, OpenCV axes).
* ``camera`` -> ``image``: the ``Pinhole`` at :data:`PINHOLE`; every 2D entity is in ``image``
  (original image pixels), so the 3D view also shows the image and grasps on the frustum.
* ``image`` -> ``depth``: the depth image is logged subsampled (longer side <= 512 px), placed
  by a scale at :data:`DEPTH_WINDOW`.
* ``image`` -> ``maps/<name>``: per model and sample, the network's map window (translation +
  scale, at ``/models/<name>/window``); the maps are logged at network resolution in it.
"""

from __future__ import annotations

import re

APPLICATION_ID = "cmacf-viz"

# -- timelines --------------------------------------------------------------------------------
#: dataset index of the sample (a sequence timeline)
SAMPLE_TIMELINE = "sample"
#: Rerun's own wall-clock timeline, stamped on every row logged through ``log``
WALL_TIMELINE = "log_time"

# -- frames -----------------------------------------------------------------------------------
WORLD_FRAME = "world"
CAMERA_FRAME = "camera"
IMAGE_FRAME = "image"
DEPTH_FRAME = "depth"  # the image frame scaled by the depth subsampling step

# -- inputs -----------------------------------------------------------------------------------
INPUT = "/input"
CAMERA = "/input"  # Transform3D world -> camera
PINHOLE = "/input/pinhole"  # Pinhole camera -> image
RGB = "/input/rgb"
DEPTH = "/input/depth"
POINTS = "/input/points"
DEPTH_WINDOW = "/input/depth_window"  # Transform3D image -> depth (scale = subsampling step)
INFO = "/input/info"

# -- ground truth -----------------------------------------------------------------------------
GT = "/gt"
GT_GRASPS = "/gt/grasps"
GT_NEGATIVES = "/gt/negatives"

# -- session events ---------------------------------------------------------------------------
EDITS = "/edits"
WARNINGS = "/warnings"

# -- summary ----------------------------------------------------------------------------------
SUMMARY = "/summary"
SUMMARY_TABLE = "/summary/table"

MODELS = "/models"
MAP_KINDS = ("quality", "angle", "width")
#: per-sample scalars under ``/models/<name>/metrics/``; success is one per threshold
METRIC_NAMES = ("best_iou", "angle_error_deg", "top_score", "latency_ms")

_SAFE = re.compile(r"^[A-Za-z0-9_.\-]+$")


def _part(name: str) -> str:
    """A model instance's label as one entity-path part: registry names are already safe; any
    other label (``grconvnet3·epoch_17``, spaces, ``@``) is escaped with Rerun's own rules, so
    the viewer shows it as written and two labels never map to one path."""
    if _SAFE.match(name):
        return name
    from rerun import escape_entity_path_part

    from cmacf_viz.core.modelspec import validate_label

    if validate_label(name) != name:  # no slash or control character, no edge spaces
        raise ValueError(f"model label {name!r} has leading or trailing spaces")

    return escape_entity_path_part(name)


def threshold_part(threshold: float) -> str:
    """``0.25 -> "0.25"``: the path part of a Jaccard threshold (same keys as the evaluator)."""
    return f"{float(threshold):.2f}"


def model_root(name: str) -> str:
    return f"{MODELS}/{_part(name)}"


def model_grasps(name: str) -> str:
    return f"{model_root(name)}/grasps"


def model_gt(name: str) -> str:
    """The sample's GT rectangles again, in this model's subtree: shown in the model's view by
    default and hidden there on its own (one entity per model), without touching ``/gt``."""
    return f"{model_root(name)}/gt"


def model_map(name: str, kind: str) -> str:
    if kind not in MAP_KINDS:
        raise ValueError(f"unknown map {kind!r}; one of {MAP_KINDS}")
    return f"{model_root(name)}/{kind}"


def model_window(name: str) -> str:
    """Where the map-window transform (``image`` -> ``maps/<name>``) is logged per sample."""
    return f"{model_root(name)}/window"


def map_frame(name: str) -> str:
    return f"maps/{_part(name)}"


def model_metrics(name: str) -> str:
    return f"{model_root(name)}/metrics"


def model_metric(name: str, metric: str) -> str:
    if metric not in METRIC_NAMES:
        raise ValueError(f"unknown metric {metric!r}; one of {METRIC_NAMES}")
    return f"{model_metrics(name)}/{metric}"


def model_reason(name: str) -> str:
    """The verdict's reason per sample, as a text log in the app's words (``IoU too low``...)."""
    return f"{model_metrics(name)}/reason"


def model_success(name: str, threshold: float) -> str:
    """1.0 where the sample succeeds at ``threshold`` (IoU > threshold, angle within 30 deg)."""
    return f"{model_metrics(name)}/success/{threshold_part(threshold)}"


def summary_accuracy(name: str, threshold: float) -> str:
    """Accuracy of model ``name`` over the samples recorded so far, at ``threshold``."""
    return f"{SUMMARY}/accuracy/{_part(name)}/{threshold_part(threshold)}"


def image_entities(models: list[str]) -> list[str]:
    """Every entity that lives in the ``image`` frame (2D, original pixels)."""
    out = [RGB, GT_GRASPS, GT_NEGATIVES]
    out += [model_grasps(m) for m in models] + [model_gt(m) for m in models]
    return out
