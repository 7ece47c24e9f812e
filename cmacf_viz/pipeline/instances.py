"""Model *instances* from ``--model NAME[=CHECKPOINT][@LABEL]`` specs: one loaded
:class:`~cmacf_viz.pipeline.predictor.Predictor` per spec, labelled.

The grammar and the labels are :mod:`cmacf_viz.core.modelspec`'s; this module only turns a
labelled spec into weights. ``NAME`` is a registered network, or the stem of a checkpoint shipped
in ``model/`` whose card names the network (``grconvnet3-cornell`` -> network ``grconvnet3``
with ``model/grconvnet3-cornell``). ``CHECKPOINT`` is any file
:func:`~cmacf_viz.models.anyfile.open_checkpoint` reads (format told from the content).
Every command that loads models (serve, record, predict, eval) goes through
:func:`load_instance`, so they accept the same files and fail with the same messages.
"""

from __future__ import annotations

from collections.abc import Sequence
from functools import partial
from pathlib import Path

from cmacf_viz.core.modelspec import ModelSpec, assign_labels, parse_model_specs
from cmacf_viz.pipeline.predictor import Predictor, PredictorError
from cmacf_viz.pipeline.zoo import model_dir, shipped_checkpoint

#: What to do for a spec without a checkpoint: "never" use random weights (an error when nothing
#: is shipped), "fallback" to them when nothing is shipped, or "always" use them.
UNTRAINED = ("never", "fallback", "always")


def shipped_stems() -> list[str]:
    """Names of the checkpoints in ``model/`` (``<stem>.safetensors`` with a ``<stem>.json``)."""
    d = model_dir()
    if not d.is_dir():
        return []
    return sorted(p.name[: -len(".safetensors")] for p in d.glob("*.safetensors")
                  if p.with_suffix(".json").is_file())


def resolve_name(name: str) -> tuple[str, Path | None]:
    """``NAME`` -> (network, the shipped checkpoint stem it stands for, or None).

    A registered network stands for itself (its shipped checkpoint, if any, is looked up later);
    any other name must be a shipped checkpoint, whose card says the network."""
    from cmacf_viz.models.checkpoints import CheckpointError, ModelCard
    from cmacf_viz.models.registry import list_models

    if name in list_models():
        return name, None
    stem = shipped_checkpoint(name)
    if stem is None or not stem.with_name(f"{name}.json").is_file():
        shipped = [s for s in shipped_stems() if s not in list_models()]
        raise PredictorError(
            f"unknown model {name!r}: not a registered network ({', '.join(list_models())})"
            + (f" nor a checkpoint in {model_dir()} ({', '.join(shipped)})" if shipped
               else f" nor a checkpoint in {model_dir()}"))
    try:
        card = ModelCard.from_json(stem.with_name(f"{name}.json"))
    except CheckpointError as e:
        raise PredictorError(str(e)) from e
    return str(card.model), stem


def load_instance(spec: ModelSpec | str, *, device: str = "cpu", precision: str = "fp32",
                  threads: int | None = None, trust_pickle: bool = False,
                  untrained: str = "never") -> Predictor:
    """The predictor for one spec, carrying its ``label``, network ``name``, ``checkpoint`` and
    ``kind``/``title``. An unlabelled spec is labelled as if it were alone on the command line.
    Raises :class:`PredictorError` with a one-line message that names the file."""
    if untrained not in UNTRAINED:
        raise ValueError(f"untrained={untrained!r}; one of {UNTRAINED}")
    if isinstance(spec, str) or spec.label is None:
        spec = assign_labels([spec])[0]
    network, stem = resolve_name(spec.name)
    load = partial(Predictor.load, device=device, precision=precision, threads=threads, trust_pickle=trust_pickle,
                   label=spec.label)
    if spec.checkpoint is not None:
        return load(network, spec.checkpoint)
    if stem is not None:
        return load(network, stem)
    if untrained == "always" or (untrained == "fallback" and shipped_checkpoint(network) is None):
        return load(network, None, init="random")
    return load(network, None)


def load_instances(specs: Sequence[ModelSpec | str], **kwargs: object) -> list[Predictor]:
    """:func:`load_instance` for every ``--model`` value of one command line, labelled together
    (so two instances of one network get distinct labels)."""
    texts = [s for s in specs if isinstance(s, str)]
    if len(texts) == len(specs):
        labelled = parse_model_specs(texts)
    else:
        labelled = assign_labels(list(specs))
    return [load_instance(s, **kwargs) for s in labelled]  # type: ignore[arg-type]


def spec_for(name: str, checkpoint: str | Path | None = None, label: str | None = None) -> ModelSpec:
    """The spec behind ``--model NAME --checkpoint CKPT --label LABEL`` (eval, predict)."""
    from cmacf_viz.core.modelspec import validate_label

    if label is not None:
        label = validate_label(label)
    spec = ModelSpec(name=name, checkpoint=None if checkpoint is None else str(checkpoint),
                     label=label, explicit_label=label is not None)
    return assign_labels([spec])[0]
