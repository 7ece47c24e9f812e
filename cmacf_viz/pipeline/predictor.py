"""One way to run any registered model on a sample: preprocess -> forward -> decode.

Grasps come back in the *original* image's pixels (the window maps them back), with the maps at
network resolution and per-stage timings, as a :class:`~cmacf_viz.core.prediction.Prediction`.
"""

from __future__ import annotations

import contextlib
import dataclasses
import time
from collections.abc import Iterator, Sequence
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import torch

from cmacf_viz.core.maps import DecodeParams, decode_maps
from cmacf_viz.core.prediction import MapWindow, Prediction
from cmacf_viz.data.sample import Sample
from cmacf_viz.pipeline import cards
from cmacf_viz.pipeline.preprocess import (
    PreprocessConfig,
    grasps_to_image,
    map_px_scale,
    network_input,
)
from cmacf_viz.pipeline.zoo import shipped_checkpoint

PRECISIONS = ("fp32", "bf16")
#: What an instance's weights are, as its title says: random init, a checkpoint shipped in
#: ``model/``, an official release (opened from the authors' file, or a shipped card marked
#: official), or any other file (the title then shows just its name).
KINDS = ("untrained", "shipped", "official", "file")


def _weights(stem: Path) -> Path:
    return stem.with_name(stem.name + ".safetensors")


def _in_model_dir(path: Path) -> bool:
    from cmacf_viz.pipeline.zoo import model_dir

    try:
        return path.resolve().parent == model_dir().resolve()
    except OSError:
        return False


class PredictorError(RuntimeError):
    """A model that cannot be loaded or run as asked (names the model and checkpoint)."""


def split_outputs(out: Any) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """Models return (pos, cos, sin, width) as a tuple/list or a dict; accept both."""
    if isinstance(out, dict):
        return out["pos"], out["cos"], out["sin"], out["width"]
    pos, cos, sin, width = out
    return pos, cos, sin, width


def autocast(device: torch.device | str, precision: str) -> contextlib.AbstractContextManager[Any]:
    """bf16 autocast on CPU (AMX) or CUDA; fp32 is a no-op context."""
    if precision not in PRECISIONS:
        raise ValueError(f"unknown precision {precision!r}; choose one of {PRECISIONS}")
    if precision == "fp32":
        return contextlib.nullcontext()
    return torch.autocast(device_type=torch.device(device).type, dtype=torch.bfloat16)


class Predictor:
    """A model, its card and the decoding settings; call :meth:`predict` per sample."""

    def __init__(self, model: torch.nn.Module, card: Any, *, device: str = "cpu",
                 precision: str = "fp32", decode: DecodeParams | None = None,
                 checkpoint: str | Path | None = None,
                 preprocess: PreprocessConfig | None = None, threads: int | None = None,
                 fold_bn: bool = True, label: str | None = None, kind: str | None = None) -> None:
        """``fold_bn``: run a copy of ``model`` with its BatchNorms folded into the convolutions
        (same outputs to float rounding, one pass less over every feature map; see
        ``bench/bench_models.py``). ``model`` itself is left as it is (only put in eval mode).

        ``label`` names this instance wherever it is shown (default: the network name); ``kind``
        is one of :data:`KINDS` (default: untrained without a checkpoint, else file)."""
        if precision not in PRECISIONS:
            raise ValueError(f"unknown precision {precision!r}; choose one of {PRECISIONS}")
        if threads is not None:
            torch.set_num_threads(int(threads))
        self.device = torch.device(device)
        self.precision = precision
        self.model = model.to(self.device).eval()
        if fold_bn:
            from cmacf_viz.models.fuse import fold_batchnorm

            self.model = fold_batchnorm(self.model)
        self.card = card
        self.name: str = cards.card_name(card)
        self.decode = decode if decode is not None else cards.decode_params(card)
        self.preprocess = preprocess if preprocess is not None else cards.preprocess_config(card)
        self.checkpoint = str(checkpoint) if checkpoint is not None else None
        self.label: str = label if label is not None else self.name
        if kind is None:
            kind = "untrained" if self.checkpoint is None else "file"
        if kind not in KINDS:
            raise ValueError(f"unknown kind {kind!r}; one of {KINDS}")
        self.kind: str = kind

    @property
    def checkpoint_file(self) -> str | None:
        """The checkpoint's file name (no folder), None when untrained."""
        return Path(self.checkpoint).name if self.checkpoint is not None else None

    @property
    def title(self) -> str:
        """What a panel is titled: label, checkpoint file name and kind where it applies
        (``grconvnet3 · grconvnet3.safetensors · shipped``, ``grconvnet3 · untrained``); the file
        name is left out where the label already spells it (a label derived from the file)."""
        parts = [self.label]
        if self.checkpoint_file is not None and self.checkpoint_file not in self.label:
            parts.append(self.checkpoint_file)
        if self.kind != "file":
            parts.append(self.kind)
        return " · ".join(parts)

    # -- construction -----------------------------------------------------------------------
    @classmethod
    def load(cls, name: str, checkpoint: str | Path | None = None, *, device: str = "cpu",
             precision: str = "fp32", init: str | None = None,
             decode: DecodeParams | None = None, preprocess: PreprocessConfig | None = None,
             threads: int | None = None, trust_pickle: bool = False,
             label: str | None = None) -> Predictor:
        """``checkpoint`` given: open it (any accepted format, told from the content: see
        :func:`cmacf_viz.models.anyfile.open_checkpoint`); else the shipped ``model/<name>``;
        else, with ``init="random"``, a freshly initialised model whose card says so; else an
        error. ``trust_pickle`` lets a GR-ConvNet whole-module pickle through the restricted
        unpickler. See :mod:`cmacf_viz.pipeline.instances` for ``--model`` specs."""
        from cmacf_viz.models.anyfile import card_is_official, open_checkpoint
        from cmacf_viz.models.checkpoints import CheckpointError, load_checkpoint
        from cmacf_viz.models.registry import create_model, list_models

        if name not in list_models():
            raise PredictorError(f"unknown model {name!r}; registered: {', '.join(list_models())}")
        if init not in (None, "random"):
            raise ValueError(f"unknown init {init!r}; only 'random' is supported")
        make = partial(cls, device=device, precision=precision, decode=decode, preprocess=preprocess,
                       threads=threads, label=label)
        stem: Path | None = None
        if checkpoint is not None:
            try:
                opened = open_checkpoint(checkpoint, name, trust_pickle=trust_pickle)
            except CheckpointError as e:  # names the file; subclasses say not found / wrong net / pickle
                raise PredictorError(str(e)) from e
            official = opened.upstream or card_is_official(opened.card)
            kind = "official" if official else ("shipped" if _in_model_dir(opened.path) else "file")
            return make(opened.model, opened.card, checkpoint=opened.path, kind=kind)
        if init is None:
            stem = shipped_checkpoint(name)
            if stem is None:
                raise PredictorError(
                    f"no shipped checkpoint for {name!r} (looked for {cards.expected_shipped(name)}); "
                    "pass a checkpoint (--checkpoint PATH) or init='random' for untrained weights")
        if stem is None:
            model = create_model(name)
            card = cards.random_init_card(name, model)
            return make(model, card, kind="untrained")
        try:
            model, card = load_checkpoint(stem)
        except ValueError as e:  # CheckpointError names the file
            raise PredictorError(str(e)) from e
        if cards.card_name(card) != name:
            raise PredictorError(f"{stem}: checkpoint holds model {cards.card_name(card)!r}, not {name!r}")
        return make(model, card, checkpoint=_weights(stem), kind="official" if card_is_official(card) else "shipped")

    # -- running ----------------------------------------------------------------------------
    def forward(self, x: npt.NDArray[np.float32] | torch.Tensor) -> npt.NDArray[np.float32]:
        """``B x C x S x S`` input -> ``B x 4 x S x S`` float32 maps (pos, cos, sin, width)."""
        t = torch.as_tensor(x).to(self.device, non_blocking=True)
        with torch.inference_mode(), autocast(self.device, self.precision):
            maps = torch.cat([m.float() for m in split_outputs(self.model(t))], dim=1)
        return maps.cpu().numpy()

    def predict(self, sample: Sample, top_k: int = 5) -> Prediction:
        return self.predict_batch([sample], top_k)[0]

    def predict_batch(self, samples: Sequence[Sample], top_k: int = 5) -> list[Prediction]:
        """One forward for all samples; per-sample timings share the batch forward equally."""
        if not samples:
            return []
        t0 = time.perf_counter()
        inputs, windows, pre_ms = [], [], []
        for s in samples:
            ts = time.perf_counter()
            x, win = network_input(s, self.preprocess)
            inputs.append(x)
            windows.append(win)
            pre_ms.append((time.perf_counter() - ts) * 1e3)
        ts = time.perf_counter()
        maps = self.forward(np.stack(inputs))
        fwd_ms = (time.perf_counter() - ts) * 1e3 / len(samples)
        params = dataclasses.replace(self.decode, num_peaks=int(top_k))
        out = []
        for s, win, m, p_ms in zip(samples, windows, maps, pre_ms, strict=True):
            ts = time.perf_counter()
            pred = self._decode(s.id, m, win, params)
            dec_ms = (time.perf_counter() - ts) * 1e3
            pred.timings_ms = {"preprocess": p_ms, "forward": fwd_ms, "decode": dec_ms,
                               "total": p_ms + fwd_ms + dec_ms}
            out.append(pred)
        if len(samples) == 1:  # the single path: total is the wall time of the whole call
            out[0].timings_ms["total"] = (time.perf_counter() - t0) * 1e3
        return out

    def _decode(self, sample_id: str, m: npt.NDArray[np.float32], win: MapWindow,
                params: DecodeParams) -> Prediction:
        grasps, scores, dmaps = decode_maps(m[0], m[1], m[2], m[3], params)
        grasps = grasps_to_image(grasps, win)
        scale = np.float32(map_px_scale(win))
        maps = {"quality": np.asarray(dmaps["quality"], dtype=np.float32),
                "angle": np.asarray(dmaps["angle"], dtype=np.float32),
                "width": np.asarray(dmaps["width"], dtype=np.float32) * scale}
        return Prediction(self.label, sample_id, grasps, np.asarray(scores, dtype=np.float64),
                          maps, win, {}, self.checkpoint)

    def iter_predict(self, samples: Sequence[Sample], top_k: int = 5,
                     batch_size: int = 1) -> Iterator[Prediction]:
        for i in range(0, len(samples), batch_size):
            yield from self.predict_batch(samples[i:i + batch_size], top_k)

    def __repr__(self) -> str:
        return (f"Predictor({self.name!r}, label={self.label!r}, kind={self.kind!r}, checkpoint={self.checkpoint!r}, device={str(self.device)!r}, "
                f"precision={self.precision!r}, size={self.preprocess.size}, policy={self.preprocess.policy!r})")
