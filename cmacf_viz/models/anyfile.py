"""Open any checkpoint file this tool accepts, telling the format from the file's *content*.

Accepted: our ``.safetensors`` + ``.json`` card (given as the weights, the card or the stem), a
torch state_dict (GG-CNN / GG-CNN2 / GR-ConvNet, zip or legacy torch format, read with
``weights_only=True``) and, only with ``trust_pickle``, a GR-ConvNet 2020 whole-module pickle
(read by :mod:`cmacf_viz.models.legacy`'s restricted unpickler). The suffix is never trusted:
GR-ConvNet's official file has none, and a ``.pt`` may hold a state dict or a module.

Each failure has its own error class and one-line message naming the file: not found
(:class:`CheckpointNotFound`), another network (:class:`WrongNetwork`), a pickle refused
(:class:`~cmacf_viz.models.legacy.PickleRefused`), anything else (:class:`CheckpointError`).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from torch import nn

from cmacf_viz.models.checkpoints import CheckpointError, ModelCard, load_checkpoint_pair

#: What :func:`detect_format` can answer.
FORMATS = ("safetensors", "card", "torch-zip", "torch-legacy", "pickle", "unknown")
#: The magic number a legacy (pre-1.6, non-zip) ``torch.save`` file pickles first.
_TORCH_LEGACY_MAGIC = (0x1950A86A20F9469CFC6C).to_bytes(10, "little")


class CheckpointNotFound(CheckpointError):
    """No file (nor ``<path>.safetensors``) where a checkpoint was named."""


class WrongNetwork(CheckpointError):
    """A readable checkpoint of another network than the one asked for."""


def detect_format(path: str | Path) -> str:
    """The format of the file at ``path`` from its first bytes (see :data:`FORMATS`)."""
    p = Path(path)
    with p.open("rb") as f:
        head = f.read(64)
    size = p.stat().st_size
    if head[:4] == b"PK\x03\x04":
        return "torch-zip"  # torch >= 1.6 saves a zip archive (data.pkl + tensor storages)
    if len(head) >= 9 and head[8:9] == b"{":
        n = int.from_bytes(head[:8], "little")
        if 2 <= n <= size - 8:
            return "safetensors"  # u64 header length, then a JSON header
    if head[:1] == b"\x80":  # pickle PROTO opcode
        return "torch-legacy" if _TORCH_LEGACY_MAGIC in head[:16] else "pickle"
    if head.lstrip()[:1] == b"{":
        return "card"
    return "unknown"


@dataclass
class OpenedCheckpoint:
    """A model rebuilt from a file, its card, where it came from and in which format."""

    model: nn.Module
    card: ModelCard
    path: Path
    format: str

    @property
    def network(self) -> str:
        return str(self.card.model)

    @property
    def upstream(self) -> bool:
        """Read from the original authors' own file format (torch state dict or module pickle)."""
        return self.format not in ("safetensors", "card")


def _card_beside(weights: Path) -> Path | None:
    """The card of ``weights``: ``x.json`` for ``x.safetensors``, ``x.json`` or ``x.<ext>.json``
    for a safetensors file with another name."""
    cands = [weights.with_suffix(".json")] if weights.suffix else []
    cands.append(weights.with_name(weights.name + ".json"))
    return next((c for c in cands if c.is_file()), None)


def resolve_path(path: str | Path) -> Path:
    """The file ``path`` names: itself, else ``<path>.safetensors`` (a checkpoint stem)."""
    p = Path(path).expanduser()
    if p.is_file():
        return p
    if p.is_dir():
        raise CheckpointError(f"{p}: is a folder, not a checkpoint file")
    alt = p.with_name(p.name + ".safetensors")
    if alt.is_file():
        return alt
    raise CheckpointNotFound(f"{p}: checkpoint not found")


def _check_network(path: Path, found: str, expect: str | None) -> None:
    if expect is not None and found != expect:
        raise WrongNetwork(f"{path}: holds a {found!r} checkpoint, not {expect!r} "
                           f"(open it as --model {found}={path})")


def open_checkpoint(path: str | Path, expect: str | None = None, *, trust_pickle: bool = False,
                    map_location: str = "cpu") -> OpenedCheckpoint:
    """Rebuild the model in the file at ``path``; ``expect`` is the network it must be."""
    p = resolve_path(path)
    fmt = detect_format(p)
    if fmt in ("safetensors", "card"):
        if fmt == "card":
            card_path, weights = p, p.with_suffix(".safetensors")
            if not weights.is_file():
                raise CheckpointError(f"{p}: a model card whose weights {weights.name} are missing")
        else:
            weights, card_path = p, _card_beside(p)
            if card_path is None:
                raise CheckpointError(f"{p}: safetensors weights without their model card "
                                      f"({p.with_suffix('.json').name} expected beside them)")
        card = ModelCard.from_json(card_path)
        _check_network(p, str(card.model), expect)
        model, card = load_checkpoint_pair(weights, card_path, map_location)
        return OpenedCheckpoint(model, card, weights, fmt)
    if fmt in ("torch-zip", "torch-legacy", "pickle"):
        from cmacf_viz.models.legacy import load_official, official_card

        model, prov = load_official(p, None, trust_pickle)
        _check_network(p, prov["model"], expect)
        return OpenedCheckpoint(model.to(map_location), official_card(model, prov, p), p, fmt)
    raise CheckpointError(f"{p}: not a checkpoint this tool reads (expected safetensors with a card, "
                          "a torch state_dict or a GR-ConvNet module pickle)")


def card_is_official(card: Any) -> bool:
    """A card marks itself official with ``"official": true`` (kept in ``extra``) or a
    ``training_data.origin`` that starts with "official" (what ``convert`` writes)."""
    extra = getattr(card, "extra", None) or {}
    if extra.get("official") is True:
        return True
    origin = str((getattr(card, "training_data", None) or {}).get("origin", ""))
    return origin.lower().startswith("official")
