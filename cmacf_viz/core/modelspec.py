"""The one ``--model NAME[=CHECKPOINT][@LABEL]`` grammar, shared by serve, record, eval, triage
and the results tables.

``NAME`` is a registered network (``cmacf-viz models``) or the name of a shipped checkpoint in
``model/`` (whose card names its network); ``CHECKPOINT`` is any file a checkpoint is accepted
from; ``LABEL`` names the instance everywhere it is shown (panel titles, Rerun entity paths,
tables). The *last* ``@`` starts the label, so a checkpoint path may itself contain ``@`` when a
label follows. The same ``NAME`` may appear any number of times with different checkpoints.

Pure text handling: nothing here loads a model or touches the file system.
"""

from __future__ import annotations

import re
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, replace
from pathlib import PurePath

#: Separates a network name from what tells two instances of it apart: ``grconvnet3·epoch_17``.
LABEL_SEP = "·"
#: Checkpoint suffixes left out of a derived label (they say nothing about the instance).
CHECKPOINT_SUFFIXES = (".safetensors", ".json", ".pt", ".pth", ".ckpt", ".bin", ".pkl")
_BAD_LABEL = re.compile(r"[/\\\x00-\x1f\x7f]")


class ModelSpecError(ValueError):
    """A ``--model`` value that does not follow the grammar; the message quotes it."""


@dataclass(frozen=True)
class ModelSpec:
    """One model instance as asked for on the command line.

    ``label`` is what the user wrote after ``@`` (None when absent) until :func:`assign_labels`
    fills it in; ``explicit_label`` remembers whether the user chose it.
    """

    name: str
    checkpoint: str | None = None
    label: str | None = None
    explicit_label: bool = False

    def __str__(self) -> str:
        text = self.name
        if self.checkpoint is not None:
            text += f"={self.checkpoint}"
        if self.explicit_label and self.label is not None:
            text += f"@{self.label}"
        return text


def validate_label(label: str, spec_text: str = "") -> str:
    """A label is non-empty, has no slash, backslash or control character (it becomes a path
    part in recordings and results); surrounding spaces are dropped."""
    label = label.strip()
    where = f" in --model {spec_text!r}" if spec_text else ""
    if not label:
        raise ModelSpecError(f"empty label{where}: write NAME@LABEL or leave out the @")
    if _BAD_LABEL.search(label):
        raise ModelSpecError(f"label {label!r}{where} may not contain '/', '\\' or control characters")
    return label


def parse_model_spec(text: str) -> ModelSpec:
    """Parse ``NAME``, ``NAME=CHECKPOINT``, ``NAME@LABEL`` or ``NAME=CHECKPOINT@LABEL``."""
    raw = text
    body, at, label_text = text.rpartition("@")
    label: str | None = label_text if at else None
    if not at:
        body = text
    name, eq, checkpoint_text = body.partition("=")
    checkpoint: str | None = None
    name = name.strip()
    if not name:
        raise ModelSpecError(f"--model {raw!r}: expected NAME[=CHECKPOINT][@LABEL]")
    if eq:
        checkpoint = checkpoint_text.strip()
        if not checkpoint:
            raise ModelSpecError(f"--model {raw!r}: nothing after '='; write NAME=CHECKPOINT or just NAME")
    if label is not None:
        label = validate_label(label, raw)
    return ModelSpec(name=name, checkpoint=checkpoint, label=label, explicit_label=label is not None)


def checkpoint_tag(checkpoint: str) -> str:
    """What a derived label adds for a checkpoint: its file name without a checkpoint suffix
    (``runs/a/epoch_17.safetensors`` gives ``epoch_17``)."""
    name = PurePath(checkpoint).name or checkpoint
    for suffix in CHECKPOINT_SUFFIXES:
        if name.lower().endswith(suffix) and len(name) > len(suffix):
            return name[: -len(suffix)]
    return name


def _parent_tag(checkpoint: str) -> str:
    parent = PurePath(checkpoint).parent.name
    return f"{parent}/{checkpoint_tag(checkpoint)}".replace("/", "-") if parent else checkpoint_tag(checkpoint)


def assign_labels(specs: Iterable[ModelSpec | str]) -> list[ModelSpec]:
    """Give every instance a unique label, keeping the order.

    Explicit labels are kept (two equal ones are an error). Without a label the first instance
    of a name is ``NAME``; a later one is ``NAME·<checkpoint file name>``, then with its folder
    (``NAME·run2-epoch_17``) when that is still taken, then numbered (``NAME·2``).
    """
    parsed = [parse_model_spec(s) if isinstance(s, str) else s for s in specs]
    taken: dict[str, str] = {}
    for spec in parsed:
        if spec.explicit_label and spec.label is not None:
            if spec.label in taken:
                raise ModelSpecError(f"label {spec.label!r} is given twice (--model {taken[spec.label]!r} "
                                     f"and --model {str(spec)!r}); labels must be unique")
            taken[spec.label] = str(spec)
    out: list[ModelSpec] = []
    for spec in parsed:
        if spec.explicit_label and spec.label is not None:
            out.append(spec)
            continue
        candidates = [spec.name]
        if spec.checkpoint is not None:
            candidates += [f"{spec.name}{LABEL_SEP}{checkpoint_tag(spec.checkpoint)}",
                           f"{spec.name}{LABEL_SEP}{_parent_tag(spec.checkpoint)}"]
        label = next((c for c in candidates if c not in taken), None)
        n = 2
        while label is None:
            c = f"{candidates[-1] if spec.checkpoint else spec.name}{LABEL_SEP}{n}"
            label = c if c not in taken else None
            n += 1
        taken[label] = str(spec)
        out.append(replace(spec, label=label))
    return out


def parse_model_specs(texts: Sequence[str]) -> list[ModelSpec]:
    """Parse and label every ``--model`` value of one command line."""
    return assign_labels([parse_model_spec(t) for t in texts])
