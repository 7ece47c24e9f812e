"""Our checkpoint format: ``<stem>.safetensors`` (weights) + ``<stem>.json`` (the model card).

Loading never unpickles: safetensors holds only tensors, the card is JSON, and the model is
rebuilt from the registry with the card's config. Any torch file read elsewhere in the zoo is
read with ``weights_only=True`` (see :mod:`cmacf_viz.models.legacy` for the one opt-in exception).
"""

from __future__ import annotations

import datetime as _dt
import hashlib
import json
import os
import tempfile
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any

import torch
from safetensors import SafetensorError
from safetensors.torch import load_file, save_file
from torch import nn

FORMAT = "cmacf-viz-checkpoint/1"
ACCURACY_KEYS = ("0.25", "0.30", "0.35", "0.40")


class CheckpointError(ValueError):
    """A checkpoint that cannot be read or does not fit its model; the message names the file."""


@dataclass
class ModelCard:
    """Everything needed to rebuild, feed and judge a model, stored next to its weights.

    ``metrics["accuracy"]`` (when present) maps the Jaccard thresholds "0.25", "0.30", "0.35",
    "0.40" to grasp accuracies in [0, 1]. ``preprocessing`` records the crop/resize policy the
    weights were trained with; ``normalisation`` how the channels were scaled.
    """

    model: str
    config: dict[str, Any] = field(default_factory=dict)
    modality: str = "rgbd"
    input_channels: int = 4
    input_size: int = 224
    normalisation: dict[str, str] = field(default_factory=dict)
    preprocessing: dict[str, Any] = field(default_factory=dict)
    training_data: dict[str, Any] = field(default_factory=dict)
    metrics: dict[str, Any] = field(default_factory=dict)
    date: str = field(
        default_factory=lambda: _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")
    )
    code_version: str = field(default_factory=lambda: code_version())
    source: str | None = None
    notes: str = ""
    extra: dict[str, Any] = field(default_factory=dict)
    format: str = FORMAT

    def __post_init__(self) -> None:
        acc = self.metrics.get("accuracy")
        if acc is not None:
            if not isinstance(acc, Mapping):
                raise ValueError("metrics['accuracy'] must be an object keyed by IoU threshold")
            bad = [k for k in acc if k not in ACCURACY_KEYS]
            if bad:
                raise ValueError(
                    f"metrics['accuracy'] keys must be among {ACCURACY_KEYS}, got {bad}"
                )
            for k, v in acc.items():
                if v is not None and not (0.0 <= float(v) <= 1.0):
                    raise ValueError(f"metrics['accuracy'][{k!r}] = {v} is not in [0, 1]")

    @classmethod
    def for_model(cls, model: nn.Module, **kwargs: Any) -> ModelCard:
        """A card whose name, config, modality, size and normalisation come from the model and
        its registry entry; ``kwargs`` fill or override the rest."""
        from cmacf_viz.models.registry import info_for_config

        name = getattr(model, "model_name", None)
        if name is None:
            raise ValueError("model has no model_name; build it with create_model()")
        config = dict(getattr(model, "config", {}))
        info = info_for_config(name, config)
        base: dict[str, Any] = dict(
            model=name,
            config=config,
            modality=info.modality,
            input_channels=info.input_channels,
            input_size=info.input_size,
            normalisation=dict(info.normalisation),
        )
        return cls(**{**base, **kwargs})

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), indent=2, sort_keys=False) + "\n"

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], source: str = "<card>") -> ModelCard:
        if not isinstance(data, Mapping) or "model" not in data:
            raise CheckpointError(f"{source}: not a model card (no 'model' field)")
        known = {f.name for f in fields(cls)}
        kwargs = {k: v for k, v in data.items() if k in known}
        extra = dict(kwargs.pop("extra", {}) or {})
        extra.update({k: v for k, v in data.items() if k not in known})
        try:
            return cls(**kwargs, extra=extra)
        except (TypeError, ValueError) as e:
            raise CheckpointError(f"{source}: invalid model card: {e}") from e

    @classmethod
    def from_json(cls, text_or_path: str | Path) -> ModelCard:
        """Parse a card from JSON text or from a ``.json`` file path."""
        if isinstance(text_or_path, Path) or not str(text_or_path).lstrip().startswith("{"):
            path = Path(text_or_path)
            try:
                text = path.read_text(encoding="utf-8")
            except OSError as e:
                raise CheckpointError(f"{path}: cannot read model card: {e}") from e
            source = str(path)
        else:
            text, source = str(text_or_path), "<card>"
        try:
            data = json.loads(text)
        except json.JSONDecodeError as e:
            raise CheckpointError(f"{source}: line {e.lineno}: invalid JSON: {e.msg}") from e
        return cls.from_dict(data, source)


def code_version() -> str:
    """Package version, plus the git commit when running from a checkout (read, not executed)."""
    from cmacf_viz import __version__

    head = Path(__file__).resolve().parents[2] / ".git" / "HEAD"
    try:
        ref = head.read_text().strip()
        if ref.startswith("ref: "):
            sha = (head.parent / ref[5:]).read_text().strip()
        else:
            sha = ref
        return f"{__version__}+g{sha[:10]}"
    except OSError:
        return __version__


def file_sha256(path: str | Path) -> str:
    """Hex sha256 of a file's bytes, read in 1 MiB blocks (what identifies a checkpoint: its
    content, not its name or date)."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def checkpoint_paths(stem_or_path: str | Path) -> tuple[Path, Path]:
    """``x``, ``x.safetensors`` or ``x.json`` → (``x.safetensors``, ``x.json``)."""
    p = Path(stem_or_path)
    stem = p.with_suffix("") if p.suffix in (".safetensors", ".json") else p
    return stem.with_name(stem.name + ".safetensors"), stem.with_name(stem.name + ".json")


def _atomic_write(path: Path, write: Any) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=path.name + ".", suffix=".tmp", dir=path.parent)
    os.close(fd)
    try:
        write(tmp)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def save_checkpoint(
    model: nn.Module, card: ModelCard, stem: str | Path, half: bool = False
) -> tuple[Path, Path]:
    """Write ``<stem>.safetensors`` and ``<stem>.json``; ``half`` stores float tensors as fp16
    (they are cast back to the model's dtype on load). Returns the two paths."""
    name = getattr(model, "model_name", card.model)
    if name != card.model:
        raise ValueError(f"card says model {card.model!r} but the module is {name!r}")
    if not card.config and getattr(model, "config", None):
        card.config = dict(model.config)
    weights_path, card_path = checkpoint_paths(stem)
    state: dict[str, torch.Tensor] = {}
    for k, v in model.state_dict().items():
        t = v.detach().to("cpu")
        if half and t.is_floating_point():
            t = t.to(torch.float16)
        state[k] = t.contiguous().clone()
    meta = {"format": FORMAT, "model": card.model, "storage": "fp16" if half else "native"}
    _atomic_write(weights_path, lambda tmp: save_file(state, tmp, metadata=meta))
    _atomic_write(card_path, lambda tmp: Path(tmp).write_text(card.to_json(), encoding="utf-8"))
    return weights_path, card_path


def load_state_strict(
    model: nn.Module, state: Mapping[str, torch.Tensor], source: str | Path
) -> None:
    """Load ``state`` into ``model`` or raise a :class:`CheckpointError` naming the file and the
    missing, unexpected and mis-shaped keys (torch's own message buries them)."""
    own = model.state_dict()
    missing = [k for k in own if k not in state]
    unexpected = [k for k in state if k not in own]
    shapes = [
        f"{k}: file {tuple(state[k].shape)} vs model {tuple(own[k].shape)}"
        for k in own
        if k in state and tuple(state[k].shape) != tuple(own[k].shape)
    ]
    if missing or unexpected or shapes:
        name = getattr(model, "model_name", type(model).__name__)
        parts = []
        if missing:
            parts.append(f"missing keys {missing}")
        if unexpected:
            parts.append(f"unexpected keys {unexpected}")
        if shapes:
            parts.append(f"shape mismatch {shapes}")
        raise CheckpointError(f"{source}: does not fit model {name!r}: " + "; ".join(parts))
    cast = {k: state[k].to(own[k].dtype) for k in own}
    model.load_state_dict(cast, strict=True)


def load_checkpoint(
    stem_or_path: str | Path, map_location: str | torch.device = "cpu"
) -> tuple[nn.Module, ModelCard]:
    """Rebuild the card's model from the registry, load its weights, return it in eval mode."""
    weights_path, card_path = checkpoint_paths(stem_or_path)
    return load_checkpoint_pair(weights_path, card_path, map_location)


def load_checkpoint_pair(
    weights_path: Path, card_path: Path, map_location: str | torch.device = "cpu"
) -> tuple[nn.Module, ModelCard]:
    """:func:`load_checkpoint` for weights and card given as two paths (a file whose name does
    not follow the ``<stem>.safetensors`` convention, found by its content)."""
    from cmacf_viz.models.registry import create_model

    weights_path, card_path = Path(weights_path), Path(card_path)
    if not card_path.is_file():
        raise CheckpointError(f"{card_path}: model card not found (expected next to the weights)")
    if not weights_path.is_file():
        raise CheckpointError(f"{weights_path}: weights not found")
    card = ModelCard.from_json(card_path)
    try:
        model = create_model(card.model, **card.config)
    except (KeyError, TypeError, ValueError) as e:
        raise CheckpointError(f"{card_path}: cannot build model {card.model!r}: {e}") from e
    try:
        state = load_file(str(weights_path), device=str(map_location))
    except (SafetensorError, OSError) as e:
        raise CheckpointError(f"{weights_path}: not a readable safetensors file: {e}") from e
    load_state_strict(model, state, weights_path)
    return model.to(map_location).eval(), card
