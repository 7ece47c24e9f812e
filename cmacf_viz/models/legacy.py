"""Import of the official baseline checkpoints into our modules, converted once to our format.

- GG-CNN / GG-CNN2: plain state_dicts, read with ``torch.load(weights_only=True)``.
- GR-ConvNet (2020): ``torch.save(net)`` of the whole module, i.e. a pickle that names the
  classes ``inference.models.grconvnet3.GenerativeResnet`` and ``…ResidualBlock``. Unpickling
  can run arbitrary code, so it is only done with an explicit ``trust_pickle=True``, and even then
  through :class:`RestrictedUnpickler`: it resolves only those classes (and the few torch/nn/
  collections names such a file needs) to inert stand-ins that merely collect their state; any
  other global raises. The tensors are then copied out of the stand-ins into our model.
"""

from __future__ import annotations

import collections
import pickle
import types
import warnings
from pathlib import Path
from typing import Any

import torch
from torch import nn

from cmacf_viz.models.checkpoints import (
    CheckpointError,
    ModelCard,
    load_state_strict,
    save_checkpoint,
)
from cmacf_viz.models.registry import create_model, model_info

#: Width target divisor the original training used: GR-ConvNet clips to S/2 and divides by S/2
#: (112 at 224, though its post-processing multiplies by 150); GG-CNN clips and divides by 150.
ORIGINAL_WIDTH_SCALE = {"grconvnet3": 112.0, "ggcnn": 150.0, "ggcnn2": 150.0}


class PickleRefused(CheckpointError):
    """A file that needs full unpickling was given without ``trust_pickle``."""


class _StandIn:
    """Inert replacement for a pickled class: keeps the state dict pickle hands it, runs nothing."""

    dump_patches = False  # torch's source-change check reads this on container classes
    pickled_as = ""

    def __setstate__(self, state: Any) -> None:
        if not isinstance(state, dict):
            raise pickle.UnpicklingError(
                f"{self.pickled_as}: unexpected pickled state {type(state)}"
            )
        self.__dict__.update(state)


def _stand_in(path: str) -> type[_StandIn]:
    return type(path.rsplit(".", 1)[-1], (_StandIn,), {"pickled_as": path, "__module__": __name__})


#: Module classes that may appear in an official GR-ConvNet pickle (2020 and later layouts).
KNOWN_MODULE_CLASSES = (
    "inference.models.grconvnet3.GenerativeResnet",
    "inference.models.grconvnet3.ResidualBlock",
    "inference.models.grasp_model.ResidualBlock",
    "inference.models.grasp_model.GraspModel",
    "torch.nn.modules.conv.Conv2d",
    "torch.nn.modules.conv.ConvTranspose2d",
    "torch.nn.modules.batchnorm.BatchNorm2d",
    "torch.nn.modules.dropout.Dropout",
)
_STAND_INS = {p: _stand_in(p) for p in KNOWN_MODULE_CLASSES}
#: Functions/classes that rebuild tensors; the same ones torch's weights-only unpickler allows.
_SAFE_GLOBALS: dict[str, Any] = {
    "collections.OrderedDict": collections.OrderedDict,
    "torch._utils._rebuild_tensor_v2": torch._utils._rebuild_tensor_v2,
    "torch._utils._rebuild_parameter": torch._utils._rebuild_parameter,
    "torch.Size": torch.Size,
}


class RestrictedUnpickler(pickle.Unpickler):
    """Resolves only the known GR-ConvNet/nn classes (to stand-ins) and tensor rebuilders."""

    def find_class(self, module: str, name: str) -> Any:
        path = f"{module}.{name}"
        if path in _STAND_INS:
            return _STAND_INS[path]
        if path in _SAFE_GLOBALS:
            return _SAFE_GLOBALS[path]
        if module == "torch" and name.endswith("Storage"):
            return getattr(torch, name)  # typed storage classes (torch resolves these itself too)
        raise pickle.UnpicklingError(
            f"refusing to unpickle global {path!r}: only the known GR-ConvNet classes are allowed"
        )


def _restricted_pickle_module() -> types.ModuleType:
    """A module object with pickle's interface, for ``torch.load(pickle_module=…)``."""
    mod = types.ModuleType("cmacf_viz_restricted_pickle")
    mod.Unpickler = RestrictedUnpickler  # type: ignore[attr-defined]
    mod.load = lambda f, **kw: RestrictedUnpickler(f, **kw).load()  # type: ignore[attr-defined]
    mod.UnpicklingError = pickle.UnpicklingError  # type: ignore[attr-defined]
    return mod


def _collect_state(obj: Any, prefix: str = "") -> dict[str, torch.Tensor]:
    """Walk stand-ins like ``nn.Module.state_dict`` does: parameters, persistent buffers, children."""
    if not isinstance(obj, _StandIn):
        raise CheckpointError(
            f"unexpected object in module tree at {prefix or '<root>'}: {type(obj)}"
        )
    d = obj.__dict__
    out: dict[str, torch.Tensor] = {}
    for key in ("_parameters", "_buffers"):
        for name, t in (d.get(key) or {}).items():
            if t is not None and name not in (d.get("_non_persistent_buffers_set") or set()):
                out[prefix + name] = t.detach().clone()
    for name, child in (d.get("_modules") or {}).items():
        if child is not None:
            out.update(_collect_state(child, f"{prefix}{name}."))
    return out


def refusal_message(path: str | Path) -> str:
    """One line: the file, that it is a pickled module, the flag that opens it, the conversion."""
    return (f"{path}: is a pickled torch module (GR-ConvNet's torch.save(net)), not a state_dict; "
            "unpickling can run arbitrary code, so it is refused: add --trust-pickle to read it with "
            f"the restricted unpickler, or convert it once: cmacf-viz convert {path} OUT --trust-pickle")


def read_module_pickle(
    path: str | Path, trust_pickle: bool = False
) -> tuple[_StandIn, dict[str, torch.Tensor]]:
    """Read a whole-module pickle with the restricted unpickler → (root stand-in, state dict)."""
    path = Path(path)
    if not trust_pickle:
        raise PickleRefused(refusal_message(path))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # torch warns that the saved class source differs
        try:
            root = torch.load(
                path,
                map_location="cpu",
                weights_only=False,
                pickle_module=_restricted_pickle_module(),
            )
        except pickle.UnpicklingError as e:
            raise CheckpointError(f"{path}: {e}") from e
    return root, _collect_state(root)


def _grconvnet_config(root: _StandIn, state: dict[str, torch.Tensor], path: Path) -> dict[str, Any]:
    if "conv1.weight" not in state or "res1.conv1.weight" not in state:
        raise CheckpointError(f"{path}: does not look like a GR-ConvNet3 module (no conv1/res1)")
    w = state["conv1.weight"]
    dropout = bool(root.__dict__.get("dropout", False))
    drop_mod = (root.__dict__.get("_modules") or {}).get("dropout_pos")
    prob = float(drop_mod.__dict__.get("p", 0.0)) if drop_mod is not None else 0.0
    return dict(
        input_channels=int(w.shape[1]),
        output_channels=int(state["pos_output.weight"].shape[0]),
        channel_size=int(w.shape[0]),
        dropout=dropout,
        prob=prob,
    )


def infer_model_from_state(state: dict[str, torch.Tensor]) -> tuple[str, dict[str, Any]]:
    """Name and config of the zoo model that a baseline state_dict belongs to, from its keys."""
    if "features.0.weight" in state:
        f = [int(state[f"features.{i}.weight"].shape[0]) for i in (0, 5, 10, 15)]
        return "ggcnn2", dict(
            input_channels=int(state["features.0.weight"].shape[1]), filter_sizes=f
        )
    if "convt1.weight" in state:
        return "ggcnn", dict(input_channels=int(state["conv1.weight"].shape[1]))
    if "res1.conv1.weight" in state:
        w = state["conv1.weight"]
        return "grconvnet3", dict(input_channels=int(w.shape[1]), channel_size=int(w.shape[0]))
    raise CheckpointError("cannot tell which model this state_dict belongs to; pass --model NAME")


def _read_state_dict(path: Path) -> dict[str, torch.Tensor] | None:
    """``torch.load(weights_only=True)``; None when the file needs full unpickling."""
    try:
        obj = torch.load(path, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError:
        return None
    except (RuntimeError, OSError, EOFError) as e:
        raise CheckpointError(f"{path}: not a readable torch file: {e}") from e
    if isinstance(obj, dict):
        for key in ("state_dict", "model_state_dict", "model"):
            if isinstance(obj.get(key), dict):
                obj = obj[key]
                break
    if not isinstance(obj, dict) or not all(isinstance(v, torch.Tensor) for v in obj.values()):
        raise CheckpointError(f"{path}: holds {type(obj).__name__}, not a state_dict of tensors")
    return dict(obj)


def load_official(
    path: str | Path, model: str | None = None, trust_pickle: bool = False
) -> tuple[nn.Module, dict[str, Any]]:
    """Official checkpoint → (our model in eval mode with its weights, provenance info)."""
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"{path}: file not found")
    state = _read_state_dict(path)
    if state is not None:
        name, cfg = infer_model_from_state(state)
        kind = "state_dict (weights_only=True)"
    else:
        root, state = read_module_pickle(path, trust_pickle)
        cls = type(root).pickled_as
        if cls != "inference.models.grconvnet3.GenerativeResnet":
            raise CheckpointError(f"{path}: pickled root is {cls!r}, not a GR-ConvNet3 module")
        name, cfg, kind = (
            "grconvnet3",
            _grconvnet_config(root, state, path),
            f"whole-module pickle ({cls})",
        )
    if model is not None and model != name:
        raise CheckpointError(f"{path}: looks like a {name!r} checkpoint, not {model!r}")
    net = create_model(name, **cfg)
    load_state_strict(net, state, path)
    return net.eval(), {"kind": kind, "source": str(path), "model": name, "config": cfg}


def convert(
    src: str | Path,
    dst: str | Path,
    model: str | None = None,
    trust_pickle: bool = False,
    **card_fields: Any,
) -> tuple[Path, Path]:
    """Convert an official checkpoint to ``dst.safetensors`` + ``dst.json`` (done once)."""
    net, prov = load_official(src, model, trust_pickle)
    fields_ = {"notes": "converted from the official checkpoint by cmacf-viz convert", **card_fields}
    return save_checkpoint(net, official_card(net, prov, src, **fields_), dst)


#: Rows of a Cornell frame (640 x 480): the field of view a Cornell-trained network learned from.
CORNELL_ROWS = 480


def official_card(net: nn.Module, prov: dict[str, Any], src: str | Path, **card_fields: Any) -> ModelCard:
    """The card an official checkpoint gets (on conversion, or when opened directly): marked
    ``official``, centre-crop inference, the width scale the original training used."""
    name = prov["model"]
    size = model_info(name).input_size
    lowered = str(src).lower()
    dataset = next((d for d in ("cornell", "jacquard") if d in lowered), "unknown")
    defaults: dict[str, Any] = dict(
        source=f"{Path(src).name}: {prov['kind']}",
        notes="read directly from the official checkpoint",
        # Raw frames have no labels to crop around, so inference crops the centre; the
        # official Cornell training cropped around the GT centre ("label-crop").
        preprocessing={
            "size": size,
            "policy": "center-crop",
            "training_policy": "label-crop" if dataset == "cornell" else "resize",
            "width_scale": ORIGINAL_WIDTH_SCALE.get(name, 150.0),
            # A Cornell-trained net saw a size-px square of a 480-row frame: keep that share of
            # any frame so objects appear at the scale it learned (640 px of a 1024-px Jacquard
            # frame for GG-CNN); the original code inpainted Cornell's missing depth.
            **({"crop_fraction": round(size / CORNELL_ROWS, 4), "depth_fill": "inpaint"}
               if dataset == "cornell" else {}),
        },
        training_data={"dataset": dataset, "origin": "official release of the original authors"},
        extra={"official": True},
    )
    return ModelCard.for_model(net, **{**defaults, **card_fields})
