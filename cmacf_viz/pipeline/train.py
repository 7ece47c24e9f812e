"""Training: the paper's recipe (Adam 1e-3 with exponential decay, batch 32, Smooth-L1 on the
four maps, early stopping on validation accuracy at IoU 0.25), seeded, resumable, DDP-ready.

Runs as is in one process, or under ``torchrun --nproc_per_node N`` (gloo on CPU, nccl on GPU):
each rank reads its share through a DistributedSampler; rank 0 validates, decides (the
decision is broadcast), and is the only one that writes. ``--batch-size`` is the global batch
(each rank takes ``batch // world``).

Outputs in ``out``: ``<name>.safetensors`` + ``<name>.json`` (best weights + card, test
accuracy at 0.25/0.30/0.35/0.40), ``metrics.jsonl`` (one JSON object per step/epoch/test),
``last_state.*`` (resume), ``test/summary.json`` + ``test/per_sample.csv`` + plot.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import platform
import sys
import time
import warnings
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from torch.utils.data import DataLoader, DistributedSampler

from cmacf_viz.pipeline import cards
from cmacf_viz.pipeline.augment import AugmentConfig, GraspTorchDataset
from cmacf_viz.pipeline.distributed import (
    DistContext,
    barrier,
    broadcast_floats,
    init_distributed,
    shutdown,
)
from cmacf_viz.pipeline.evaluate import THRESHOLDS, EvalResult, evaluate
from cmacf_viz.pipeline.predictor import PRECISIONS, Predictor, autocast, split_outputs
from cmacf_viz.pipeline.preprocess import PreprocessConfig
from cmacf_viz.pipeline.resume import has_state, load_state, save_state
from cmacf_viz.pipeline.splitting import SplitSpec, data_manifest, select_split

#: Named recipes: ``paper`` is the default (the paper's settings: an epoch is 1,000 batches of 32,
#: Adam 1e-3 with exponential decay, early stopping after 20 epochs without a better validation
#: accuracy, 224 px inputs); ``cpu-fast`` is what the shipped checkpoints used on a 2-core CPU (one
#: pass over the split per epoch, batches of 8, 112 px). Options given on the command line win;
#: the card records the preset and every resolved value.
PRESETS: dict[str, dict[str, Any]] = {
    "paper": {"epochs": 200, "steps_per_epoch": 1000, "batch_size": 32, "size": 224, "lr": 1e-3,
              "lr_gamma": 0.98, "patience": 20},
    "cpu-fast": {"epochs": 20, "steps_per_epoch": None, "batch_size": 8, "size": 112, "lr": 1e-3,
                 "lr_gamma": 0.98, "patience": 20},
}


def preset_values(preset: str, **given: Any) -> dict[str, Any]:
    """The preset's values, overridden by those given (None = not given). ``steps_per_epoch=0``
    asks for one pass over the training split whatever the preset says."""
    if preset not in PRESETS:
        raise ValueError(f"unknown preset {preset!r}; choose one of {tuple(PRESETS)}")
    out = dict(PRESETS[preset])
    out.update({k: v for k, v in given.items() if v is not None})
    if out.get("steps_per_epoch") == 0:
        out["steps_per_epoch"] = None
    return out


@dataclass
class TrainConfig:
    """Everything a run depends on (recorded in the card and the resume state)."""

    model: str
    data: str
    out: str
    format: str | None = None
    name: str | None = None
    model_config: dict[str, Any] = field(default_factory=dict)
    epochs: int = 200  # the defaults are the ``paper`` preset (PRESETS)
    steps_per_epoch: int | None = 1000
    batch_size: int = 32
    lr: float = 1e-3
    lr_gamma: float = 0.98
    patience: int = 20
    size: int = 224
    policy: str | None = None
    crop: int | None = None
    split: SplitSpec = field(default_factory=SplitSpec)
    val_fraction: float = 0.1
    seed: int = 123
    precision: str = "fp32"
    device: str = "auto"
    workers: int = 0
    augment: bool = True
    zoom_min: float = 0.5
    width_scale: float = 150.0
    iou_mode: str = "raster"
    cache: bool = False
    resume: bool = False
    progress: bool = True
    command: str = ""
    preset: str = "paper"
    #: warm start: a checkpoint of the same model and config whose weights start this run; its
    #: card's epochs count as done (the learning-rate decay goes on from there), ``epochs`` is the
    #: total. Its optimizer state is not in a checkpoint: Adam starts afresh (the card says so).
    init: str | None = None
    #: share of training examples whose depth is the scene's ``stereo_depth.tiff`` (Jacquard
    #: format) instead of its perfect depth; validation and test keep the dataset's depth
    stereo_share: float = 0.0

    def __post_init__(self) -> None:
        if self.precision not in PRECISIONS:
            raise ValueError(f"unknown precision {self.precision!r}; choose one of {PRECISIONS}")
        if self.epochs < 1 or self.batch_size < 1:
            raise ValueError("epochs and batch size must be at least 1")
        if self.steps_per_epoch is not None and self.steps_per_epoch < 1:
            raise ValueError("steps per epoch must be at least 1")
        if not 0.0 <= self.val_fraction < 1.0:
            raise ValueError(f"val fraction must be in [0, 1), got {self.val_fraction}")
        if not 0.0 <= self.stereo_share <= 1.0:
            raise ValueError(f"stereo share must be in [0, 1], got {self.stereo_share}")

    @property
    def stem_name(self) -> str:
        return self.name or self.model

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["split"] = self.split.to_dict()
        return d


@dataclass
class TrainResult:
    model: torch.nn.Module
    card: Any
    checkpoint: Path
    best_epoch: int
    epochs_run: int
    test: EvalResult | None
    history: list[dict[str, Any]]
    #: sha256 of this rank's parameters after the last step (before the best weights are loaded)
    params_sha256: str = ""


def params_sha256(model: torch.nn.Module) -> str:
    """Hash of the parameters (not the BN buffers: DDP re-syncs those at each forward)."""
    h = hashlib.sha256()
    for name, p in model.named_parameters():
        h.update(name.encode())
        h.update(p.detach().cpu().contiguous().numpy().tobytes())
    return h.hexdigest()


def smooth_l1_maps(out: Any, y: torch.Tensor) -> tuple[torch.Tensor, list[float]]:
    """Sum of the four Smooth-L1 terms (β=1, mean), and each term for the log."""
    terms = [F.smooth_l1_loss(m.float(), y[:, i:i + 1]) for i, m in enumerate(split_outputs(out))]
    return sum(terms, torch.zeros((), device=y.device)), [float(t.detach()) for t in terms]


def train_step(net: torch.nn.Module, optimizer: torch.optim.Optimizer, x: torch.Tensor, y: torch.Tensor,
               precision: str = "fp32") -> tuple[float, list[float]]:
    """One optimizer step (bf16: autocast forward, fp32 loss and master weights)."""
    with autocast(x.device, precision):
        pred = net(x)
    loss, terms = smooth_l1_maps(pred, y)
    optimizer.zero_grad(set_to_none=True)
    loss.backward()
    optimizer.step()
    return float(loss.detach()), terms


def hardware() -> dict[str, Any]:
    info: dict[str, Any] = {"platform": platform.platform(), "cpu": _cpu_model(),
                            "cpu_count": os.cpu_count(), "python": platform.python_version(),
                            "torch": torch.__version__, "threads": torch.get_num_threads()}
    if torch.cuda.is_available():
        info["cuda"] = torch.cuda.get_device_name(0)
    return info


def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor()


class _Log:
    """metrics.jsonl on rank 0 (appended on resume)."""

    def __init__(self, path: Path, enabled: bool, append: bool) -> None:
        self.fh = open(path, "a" if append else "w") if enabled else None  # noqa: SIM115

    def write(self, **rec: Any) -> None:
        if self.fh is not None:
            self.fh.write(json.dumps(rec) + "\n")
            self.fh.flush()

    def close(self) -> None:
        if self.fh is not None:
            self.fh.close()


def _preprocess_for(cfg: TrainConfig, dataset: Any, modality: str) -> PreprocessConfig:
    policy = cfg.policy or ("label-crop" if getattr(dataset, "format", "") == "cornell" else "resize")
    return PreprocessConfig(size=cfg.size, policy=policy, crop=cfg.crop, modality=modality)


def warm_start(model: torch.nn.Module, cfg: TrainConfig) -> dict[str, Any]:
    """Load ``cfg.init``'s weights into ``model``; what the card records about them.

    The checkpoint must be of the same model with the same config (else its weights would start
    a different network); its card's epochs become the epochs already done."""
    from cmacf_viz.models.checkpoints import (
        CheckpointError,
        checkpoint_paths,
        file_sha256,
        load_checkpoint,
    )

    assert cfg.init is not None
    weights_path, _ = checkpoint_paths(cfg.init)
    init_model, card = load_checkpoint(cfg.init)
    own = getattr(model, "config", cfg.model_config)
    if card.model != cfg.model or dict(card.config) != dict(own):
        raise CheckpointError(f"{weights_path}: --init needs a {cfg.model} checkpoint with this run's config; "
                              f"it holds {card.model} {card.config}")
    model.load_state_dict(init_model.state_dict())
    done = int((card.training_data or {}).get("epochs") or 0)
    if done >= cfg.epochs:
        raise ValueError(f"{weights_path}: already trained {done} epochs; --epochs ({cfg.epochs}) is the total, "
                         "so it must be larger")
    return {"checkpoint": str(weights_path), "sha256": file_sha256(weights_path), "epochs": done,
            "optimizer": "fresh Adam (a checkpoint holds no optimizer state)",
            "command": (card.training_data or {}).get("command")}


def stereo_reader(cfg: TrainConfig, dataset: Any) -> Any:
    """The same scenes read with Jacquard's stereo depth, for ``stereo_share`` (None without)."""
    if cfg.stereo_share <= 0:
        return None
    if getattr(dataset, "format", "") != "jacquard":
        raise ValueError(f"{cfg.data}: a stereo share needs a Jacquard-format dataset (its stereo_depth.tiff), "
                         f"not {getattr(dataset, 'format', 'this format')}")
    return dataset.with_depth("stereo")


def _expand(indices: list[int], needed: int) -> list[int]:
    """Repeat a short training split so an epoch of fixed steps has enough samples."""
    if not indices:
        raise ValueError("the training split is empty")
    reps = max(1, math.ceil(needed / len(indices)))
    return indices * reps


def train(cfg: TrainConfig) -> TrainResult:
    """Run (or resume) one training; every rank returns the same trained model."""
    from cmacf_viz.data.open import open_dataset
    from cmacf_viz.models.checkpoints import save_checkpoint
    from cmacf_viz.models.registry import create_model, info_for_config

    ctx = init_distributed(cfg.device)
    try:
        return _train(cfg, ctx, open_dataset, create_model, info_for_config, save_checkpoint)
    finally:
        shutdown(ctx)


def _train(cfg: TrainConfig, ctx: DistContext, open_dataset: Any, create_model: Any,
           info_for_config: Any, save_checkpoint: Any) -> TrainResult:
    out = Path(cfg.out)
    if ctx.is_main:
        out.mkdir(parents=True, exist_ok=True)
    barrier(ctx)
    torch.manual_seed(cfg.seed)  # model init and dropout; augmentation seeds itself per example

    dataset = open_dataset(cfg.data, cfg.format)
    split = select_split(dataset, cfg.split, val_fraction=cfg.val_fraction)
    if not split.train:
        raise ValueError(f"{cfg.data}: the training split is empty ({len(dataset)} samples, split {cfg.split.kind})")
    model = create_model(cfg.model, **cfg.model_config)
    info = info_for_config(cfg.model, getattr(model, "config", cfg.model_config))
    pre = _preprocess_for(cfg, dataset, info.modality)
    model.to(ctx.device)

    optimizer = torch.optim.Adam(model.parameters(), lr=cfg.lr)
    scheduler = torch.optim.lr_scheduler.ExponentialLR(optimizer, gamma=cfg.lr_gamma)
    start_epoch, best, bad_epochs, best_epoch, elapsed = 0, (-1.0, -math.inf), 0, -1, 0.0
    warm: dict[str, Any] | None = None
    resumed = cfg.resume and has_state(out)
    if cfg.init and not resumed:
        warm = warm_start(model, cfg)
        start_epoch = int(warm["epochs"])
        with warnings.catch_warnings():  # stepping before any optimizer step is the point here
            warnings.simplefilter("ignore", UserWarning)
            for _ in range(start_epoch):  # the decay goes on where the first run stopped
                scheduler.step()
    if cfg.resume and not resumed and ctx.is_main:
        print(f"no resumable state in {out}; starting fresh", file=sys.stderr)
    if resumed:
        _check_resumable(out, cfg)
        meta = load_state(out, model, optimizer, scheduler)
        start_epoch = int(meta["epoch"]) + 1
        best = (float(meta["best_acc"]), float(meta["best_tiebreak"]))
        bad_epochs, best_epoch = int(meta["bad_epochs"]), int(meta["best_epoch"])
        elapsed = float(meta.get("elapsed_s", 0.0))
        warm = meta.get("init")
    net: torch.nn.Module = model
    if ctx.enabled:
        net = torch.nn.parallel.DistributedDataParallel(
            model, device_ids=[ctx.device.index] if ctx.device.type == "cuda" else None)

    per_rank = max(1, cfg.batch_size // ctx.world_size)
    steps = cfg.steps_per_epoch
    train_idx = list(split.train)
    if steps is not None:
        train_idx = _expand(train_idx, steps * per_rank * ctx.world_size)
    aug = AugmentConfig(enabled=cfg.augment, zoom_min=cfg.zoom_min)
    tds = GraspTorchDataset(dataset, train_idx, pre, aug, seed=cfg.seed, width_scale=cfg.width_scale,
                            cache=cfg.cache, alt_dataset=stereo_reader(cfg, dataset),
                            alt_share=cfg.stereo_share)
    sampler = DistributedSampler(tds, num_replicas=ctx.world_size, rank=ctx.rank, shuffle=True,
                                 seed=cfg.seed, drop_last=False)
    loader = DataLoader(tds, batch_size=per_rank, sampler=sampler, num_workers=cfg.workers,
                        drop_last=False, persistent_workers=False)
    n_steps = min(steps, len(loader)) if steps is not None else len(loader)
    log = _Log(out / "metrics.jsonl", ctx.is_main, append=resumed)
    history: list[dict[str, Any]] = []
    log.write(kind="start", resumed=resumed, start_epoch=start_epoch, world_size=ctx.world_size,
              train=len(split.train), val=len(split.val), test=len(split.test), config=cfg.to_dict())

    best_stem = out / cfg.stem_name
    best_path = out / f"{cfg.stem_name}.safetensors"
    done = start_epoch  # epochs completed so far
    shard: list[int] = []
    t_run = time.perf_counter()
    for epoch in range(start_epoch, cfg.epochs if bad_epochs < cfg.patience else start_epoch):
        t_ep = time.perf_counter()
        sampler.set_epoch(epoch)
        tds.set_epoch(epoch)
        shard = list(iter(sampler))[: n_steps * per_rank]  # this rank's example positions
        net.train()
        sums, n_seen = np.zeros(5), 0
        bar = _bar(n_steps, f"epoch {epoch + 1}/{cfg.epochs}", cfg.progress and ctx.is_main)
        for step, (x, y, _) in enumerate(loader):
            if step >= n_steps:
                break
            x, y = x.to(ctx.device, non_blocking=True), y.to(ctx.device, non_blocking=True)
            loss, terms = train_step(net, optimizer, x, y, cfg.precision)
            sums += np.array([loss, *terms]) * len(x)
            n_seen += len(x)
            log.write(kind="step", epoch=epoch, step=step, loss=loss, lr=optimizer.param_groups[0]["lr"])
            if bar is not None:
                bar.update(1)
                bar.set_postfix(loss=f"{loss:.4f}")
        if bar is not None:
            bar.close()
        scheduler.step()
        train_s = time.perf_counter() - t_ep
        mean = sums / max(n_seen, 1)
        val_acc = _validate(model, cfg, pre, dataset, split.val, ctx)
        tiebreak = -float(mean[0])
        improved = (val_acc, tiebreak) > best
        if improved:
            best, best_epoch, bad_epochs = (val_acc, tiebreak), epoch, 0
        else:
            bad_epochs += 1
        rec = {"kind": "epoch", "epoch": epoch, "train_loss": float(mean[0]),
               "loss_pos": float(mean[1]), "loss_cos": float(mean[2]), "loss_sin": float(mean[3]),
               "loss_width": float(mean[4]), "val_acc_0.25": val_acc, "best": improved,
               "lr": optimizer.param_groups[0]["lr"], "train_s": train_s,
               "samples_per_s": n_seen * ctx.world_size / max(train_s, 1e-9),
               "epoch_s": time.perf_counter() - t_ep}
        history.append(rec)
        log.write(**rec)
        if ctx.is_main:
            if improved:
                card = _card(cfg, model, pre, split, dataset, epoch + 1, elapsed + time.perf_counter() - t_run,
                             ctx, None, val_acc, warm)
                save_checkpoint(model, card, best_stem)
            save_state(out, model, optimizer, scheduler, {
                "epoch": epoch, "best_acc": best[0], "best_tiebreak": best[1], "bad_epochs": bad_epochs,
                "best_epoch": best_epoch, "elapsed_s": elapsed + time.perf_counter() - t_run,
                "config": cfg.to_dict(), "init": warm})
        barrier(ctx)
        done = epoch + 1
        if bad_epochs >= cfg.patience:
            break

    # DDP keeps replicas identical; check it rather than trust it
    last_hash = params_sha256(model)
    if ctx.enabled:
        hashes: list[Any] = [None] * ctx.world_size
        shards: list[Any] = [None] * ctx.world_size
        torch.distributed.all_gather_object(hashes, last_hash)
        torch.distributed.all_gather_object(shards, shard)
        log.write(kind="replicas", params_sha256=hashes, last_epoch_positions=shards)
        if len(set(hashes)) != 1:
            raise RuntimeError(f"DDP replicas diverged: parameter hashes {hashes}")

    # the best weights, evaluated once on the test split; the card records it
    from cmacf_viz.models.checkpoints import load_checkpoint

    barrier(ctx)
    if best_path.is_file():
        best_model, _ = load_checkpoint(best_stem)
        model.load_state_dict(best_model.state_dict())
    test: EvalResult | None = None
    card = None
    if ctx.is_main:
        test = _test(model, cfg, pre, dataset, split.test, out)
        card = _card(cfg, model, pre, split, dataset, done, elapsed + time.perf_counter() - t_run,
                     ctx, test, best[0], warm)
        save_checkpoint(model, card, best_stem)
        log.write(kind="test", best_epoch=best_epoch,
                  accuracy=test.accuracy_dict() if test is not None else None)
    log.close()
    barrier(ctx)
    return TrainResult(model.cpu(), card, best_path, best_epoch, done - start_epoch, test, history, last_hash)


RESUME_MUST_MATCH = ("model", "model_config", "size", "policy", "crop", "data", "split", "seed", "stereo_share")


def _check_resumable(out: Path, cfg: TrainConfig) -> None:
    """Resuming with another model, input or split would silently train something else."""
    saved = json.loads((out / "last_state.json").read_text()).get("config", {})
    now = cfg.to_dict()
    diff = [k for k in RESUME_MUST_MATCH if k in saved and saved[k] != now[k]]
    if diff:
        raise ValueError(f"{out / 'last_state.json'}: cannot resume, the run was started with other "
                         + ", ".join(f"{k} ({saved[k]!r} vs {now[k]!r})" for k in diff))


def _bar(total: int, desc: str, enabled: bool) -> Any:
    if not enabled:
        return None
    from tqdm.auto import tqdm

    return tqdm(total=total, desc=desc, leave=False, dynamic_ncols=True)


def _predictor(model: torch.nn.Module, cfg: TrainConfig, pre: PreprocessConfig,
               device: torch.device) -> Predictor:
    decode = cards.decode_params(width_scale=cfg.width_scale)
    return Predictor(model, cards.training_card_stub(cfg.model, model, pre, cfg.width_scale), device=str(device),
                     precision=cfg.precision, decode=decode, preprocess=pre)


def _validate(model: torch.nn.Module, cfg: TrainConfig, pre: PreprocessConfig, dataset: Any,
              indices: list[int], ctx: DistContext) -> float:
    """Accuracy at IoU 0.25 on the validation split (rank 0 computes, every rank agrees)."""
    acc = 0.0
    if ctx.is_main and indices:
        res = evaluate(_predictor(model, cfg, pre, ctx.device), dataset, indices,
                       iou_mode=cfg.iou_mode, top_n=1, batch_size=8)
        acc = res.accuracy[0.25]
    model.train()
    return broadcast_floats([acc], ctx)[0]


def _test(model: torch.nn.Module, cfg: TrainConfig, pre: PreprocessConfig, dataset: Any,
          indices: list[int], out: Path) -> EvalResult | None:
    if not indices:
        return None
    from cmacf_viz.pipeline.plots import plot_accuracy_vs_threshold
    from cmacf_viz.pipeline.report import write_per_sample_csv, write_summary

    res = evaluate(_predictor(model, cfg, pre, next(model.parameters()).device), dataset, indices,
                   iou_mode=cfg.iou_mode, top_n=1, batch_size=8)
    res.model, res.checkpoint = cfg.model, str(out / f"{cfg.stem_name}.safetensors")
    test_dir = out / "test"
    write_summary(res, test_dir, extra={"split": cfg.split.to_dict()})
    write_per_sample_csv(res, test_dir / "per_sample.csv")
    plot_accuracy_vs_threshold({cfg.stem_name: res}, test_dir / "accuracy_vs_threshold.png")
    return res


def _card(cfg: TrainConfig, model: torch.nn.Module, pre: PreprocessConfig, split: Any, dataset: Any,
          epochs: int, seconds: float, ctx: DistContext, test: EvalResult | None, val_acc: float,
          init: dict[str, Any] | None = None) -> Any:
    training = {
        "command": cfg.command, "data": data_manifest(dataset, cfg.data), "split": split.describe(),
        "epochs": epochs, "time_s": round(seconds, 2), "hardware": hardware(),
        "world_size": ctx.world_size, "precision": cfg.precision, "seed": cfg.seed,
        "optimizer": {"name": "Adam", "lr": cfg.lr, "scheduler": "ExponentialLR", "gamma": cfg.lr_gamma},
        "batch_size": cfg.batch_size, "steps_per_epoch": cfg.steps_per_epoch, "patience": cfg.patience,
        "preset": cfg.preset,
        "loss": "sum of Smooth-L1 (beta=1) on pos, cos, sin, width",
        "augmentation": AugmentConfig(enabled=cfg.augment, zoom_min=cfg.zoom_min).to_dict(),
        "val_accuracy_0.25": val_acc, "width_scale": cfg.width_scale,
    }
    if cfg.stereo_share > 0:
        training["stereo_share"] = cfg.stereo_share
    if init is not None:
        training["init"] = init
    accuracy = test.accuracy_dict() if test is not None else None
    return cards.trained_card(cfg.model, model, pre, training, accuracy, test_samples=len(split.test))


__all__ = ["PRESETS", "THRESHOLDS", "TrainConfig", "TrainResult", "preset_values", "train"]
