"""The training loop: Adam + cosine/step schedule, NLLLoss (ignore 255), validation mIoU, early
stopping, best/last checkpoints and exact resume.

>>> from lidarinspect.train import TrainConfig, fit
>>> result = fit(TrainConfig(data="sim_out/", model="robotnet", epochs=20, patience=5))  # doctest: +SKIP
>>> result.best, result.best_miou                                                      # doctest: +SKIP

Loss (seed 000 §4.1): ``NLLLoss(weight, ignore_index=255)`` on the models' log-probabilities,
plus ``regularizer_weight * model.regularizer()`` for models that have one (PointNet's
feature T-Net, weight 1e-3). The learning rate steps once per epoch.

Determinism: the run seeds torch, numpy and ``random`` with ``seed``; samples are drawn from
``(seed, epoch, item)`` by the datasets and the shuffling generator of an epoch is a function
of ``(seed, epoch)``. Each checkpoint's ``*.state.pt`` holds the optimizer, scheduler, RNG
states, best metric and patience counter at the end of its epoch, so ``fit(cfg,
resume="out/last.safetensors")`` continues with the next epoch exactly as the uninterrupted
run would have (same final weights on the same machine).
"""

from __future__ import annotations

import json
import math
import random
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from ..core.errors import ParameterError, WriteError
from ..core.metrics import ConfusionMatrix
from ..core.schema import IGNORE
from ..models import create_model
from ..models.checkpoint import (
    load_checkpoint,
    load_state,
    read_contract,
    save_checkpoint,
    save_state,
)
from ..models.segments import forward_distinct, search_for
from ._data import DataBundle, build_data, epoch_sampler, inverse_frequency_weights, make_loader
from ._log import CSVLog, EpochProgress
from .config import TrainConfig, load_config

__all__ = ["TrainResult", "fit", "resolve_config", "train_step", "make_loss", "make_optimizer",
           "make_scheduler", "pick_device", "validate", "rng_state", "set_rng_state"]

EpochCallback = Callable[[int, dict[str, Any]], Any]


@dataclass
class TrainResult:
    """Where a run wrote its files and how it went (``history``: the CSV rows of this call)."""

    config: TrainConfig
    out: Path
    last: Path
    best: Path
    log: Path
    epoch: int
    best_epoch: int | None
    best_miou: float
    stopped_early: bool
    history: list[dict[str, Any]] = field(default_factory=list)


def pick_device(name: str) -> torch.device:
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if name == "cuda" and not torch.cuda.is_available():
        raise ParameterError("config field 'device' is 'cuda' but no CUDA device is available; use 'cpu' or 'auto'")
    return torch.device(name)


def make_loss(weights: torch.Tensor | None = None) -> nn.NLLLoss:
    return nn.NLLLoss(weight=weights, ignore_index=IGNORE)


def make_optimizer(model: nn.Module, cfg: TrainConfig) -> torch.optim.Optimizer:
    return torch.optim.Adam(model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)


def make_scheduler(opt: torch.optim.Optimizer, cfg: TrainConfig) -> torch.optim.lr_scheduler.LRScheduler:
    if cfg.scheduler == "cosine":
        return torch.optim.lr_scheduler.CosineAnnealingLR(opt, T_max=cfg.epochs, eta_min=cfg.min_lr)
    if cfg.scheduler == "step":
        return torch.optim.lr_scheduler.StepLR(opt, step_size=cfg.step_size, gamma=cfg.gamma)
    return torch.optim.lr_scheduler.StepLR(opt, step_size=1, gamma=1.0)


def rng_state() -> dict[str, Any]:
    """torch (CPU and CUDA), numpy and ``random`` states as plain tensors / lists (weights_only-safe)."""
    kind, keys, pos, has_gauss, gauss = np.random.get_state()
    py = random.getstate()
    return {"torch": torch.get_rng_state(),
            "cuda": torch.cuda.get_rng_state_all() if torch.cuda.is_available() else [],
            "numpy": {"kind": kind, "keys": torch.from_numpy(keys.astype(np.int64)), "pos": int(pos),
                      "has_gauss": int(has_gauss), "gauss": float(gauss)},
            "python": {"version": py[0], "state": list(py[1]), "gauss": py[2]}}


def set_rng_state(state: dict[str, Any]) -> None:
    torch.set_rng_state(state["torch"])
    if state.get("cuda") and torch.cuda.is_available():
        torch.cuda.set_rng_state_all(state["cuda"])
    n = state["numpy"]
    np.random.set_state((n["kind"], n["keys"].numpy().astype(np.uint32), n["pos"], n["has_gauss"], n["gauss"]))
    p = state["python"]
    random.setstate((p["version"], tuple(p["state"]), p["gauss"]))


def _seed_all(seed: int) -> None:
    torch.manual_seed(seed)
    np.random.seed(seed % 2**32)
    random.seed(seed)


def train_step(model: nn.Module, batch: dict[str, Any], optimizer: torch.optim.Optimizer, loss_fn: nn.Module,
               regularizer_weight: float = 1e-3, device: torch.device | str = "cpu") -> tuple[float, int, int]:
    """One optimisation step on ``batch``; returns (loss, correct labelled points, labelled points).
    A batch without labelled points is skipped (loss NaN)."""
    points, labels = batch["points"].to(device), batch["labels"].to(device)
    mask = labels != IGNORE
    if not bool(mask.any()):
        return math.nan, 0, 0
    model.train()
    optimizer.zero_grad(set_to_none=True)
    # repeated points evaluated once (same loss and gradients); the kNN on the host grid on CPU
    logp = forward_distinct(model, points, search=search_for(points))
    loss = loss_fn(logp.reshape(-1, logp.shape[-1]), labels.reshape(-1))
    if regularizer_weight and callable(getattr(model, "regularizer", None)):
        loss = loss + regularizer_weight * model.regularizer()
    loss.backward()
    optimizer.step()
    correct = int((logp.detach().argmax(-1) == labels)[mask].sum())
    return float(loss.detach()), correct, int(mask.sum())


@torch.no_grad()
def validate(model: nn.Module, loader: Any, loss_fn: nn.Module, num_classes: int,
             device: torch.device | str = "cpu", max_batches: int | None = None) -> tuple[float, ConfusionMatrix]:
    """(mean batch loss, confusion matrix) of ``model`` in eval mode over ``loader``."""
    model.eval()
    cm = ConfusionMatrix(num_classes, ignore_index=IGNORE)
    losses = []
    for b, batch in enumerate(loader):
        if max_batches is not None and b >= max_batches:
            break
        points, labels = batch["points"].to(device), batch["labels"].to(device)
        logp = forward_distinct(model, points, search=search_for(points))
        if bool((labels != IGNORE).any()):
            losses.append(float(loss_fn(logp.reshape(-1, logp.shape[-1]), labels.reshape(-1))))
        cm.update(logp.argmax(-1).reshape(-1).cpu(), labels.reshape(-1).cpu())
    return (float(np.mean(losses)) if losses else math.nan), cm


def resolve_config(config: TrainConfig | dict | str | Path | None = None, resume: str | Path | None = None,
                   /, **overrides: Any) -> TrainConfig:
    """The run's config: the resumed checkpoint's config (if any), then ``config`` (a TrainConfig,
    dict or TOML/JSON path), then ``overrides``, each winning over the one before."""
    base: dict[str, Any] = dict(read_contract(resume).get("config") or {}) if resume is not None else {}
    if isinstance(config, TrainConfig):
        base.update(config.to_dict())
    elif isinstance(config, dict):
        base.update(config)
    elif config is not None:
        base.update(load_config(config).to_dict() if not base else _raw_file(config))
    return TrainConfig.from_dict(base, **overrides)


def _raw_file(path: str | Path) -> dict[str, Any]:
    """Only the keys a config file sets (so they override a resumed config, defaults do not)."""
    import tomllib

    cfg = load_config(path)  # validates and gives good errors
    text = Path(path).read_text(encoding="utf-8")
    keys = json.loads(text) if Path(path).suffix.lower() == ".json" else tomllib.loads(text)
    return {k: getattr(cfg, k) for k in keys}


#: normalisation entries that change what the weights see (the others are sampling choices a
#: fine-tuning run may change: window width, stride, frame spacing, rotation axis)
_INIT_MUST_MATCH = ("dataset", "recenter", "rgb", "room_xyz", "intensity_scale")
_INIT_FLAGS = ("recenter", "intensity_scale")  # the ones a config field sets


def _load_init(cfg: TrainConfig, data: DataBundle, model: nn.Module) -> dict[str, Any]:
    """Load the weights of ``cfg.init`` (a checkpoint or pretrained name) into ``model`` after
    checking its contract against the run; returns what the new contract records about it."""
    from ..models.pretrained import resolve_checkpoint

    ckpt = resolve_checkpoint(cfg.init, expect_schema=data.schema, expect_features=data.features)
    where = ckpt.path
    if ckpt.model_name != cfg.model:
        raise ParameterError(f"config field 'init': the checkpoint holds model '{ckpt.model_name}' but this run "
                             f"trains '{cfg.model}'; pass --model {ckpt.model_name}", where)
    if ckpt.model_kwargs != model.model_kwargs:
        raise ParameterError(f"config field 'init': the checkpoint's model options {ckpt.model_kwargs} differ from "
                             f"this run's {model.model_kwargs}", where)
    theirs = ckpt.contract.get("normalization") or {}
    for key in _INIT_MUST_MATCH:
        if key in theirs and key in data.normalization and theirs[key] != data.normalization[key]:
            hint = f"; pass --{key.replace('_', '-')} {theirs[key]}" if key in _INIT_FLAGS else ""
            raise ParameterError(f"config field 'init': the checkpoint was trained with {key} = {theirs[key]!r} but "
                                 f"this run's data gives {data.normalization[key]!r}{hint}", where)
    model.load_state_dict(ckpt.state_dict)
    return {"from": str(cfg.init), "epoch": ckpt.contract.get("epoch"), "data": ckpt.contract.get("data"),
            "pretrained": ckpt.contract.get("pretrained")}


def _contract(cfg: TrainConfig, data: DataBundle, model: nn.Module, epoch: int, metrics: dict,
              init: dict[str, Any] | None = None) -> dict[str, Any]:
    contract = {"model": {"name": cfg.model, "kwargs": model.model_kwargs}, "schema": data.schema.to_dict(),
                "features": list(data.features), "normalization": data.normalization, "points_per_sample": cfg.points,
                "data": data.description, "metrics": metrics, "epoch": epoch, "config": cfg.to_dict()}
    if init is not None:
        contract["init"] = init
    return contract


def _stretch_cosine(scheduler: Any, epochs: int) -> None:
    """Give a resumed cosine schedule a new length: the lr becomes the closed form at its epoch."""
    scheduler.T_max = epochs
    t = scheduler.last_epoch
    for group, base in zip(scheduler.optimizer.param_groups, scheduler.base_lrs, strict=True):
        group["lr"] = scheduler.eta_min + (base - scheduler.eta_min) * (1 + math.cos(math.pi * t / epochs)) / 2
    scheduler._last_lr = [g["lr"] for g in scheduler.optimizer.param_groups]


def _better(value: float, best: float) -> bool:
    return not math.isnan(value) and (math.isnan(best) or value > best)


def fit(config: TrainConfig | dict, resume: str | Path | None = None, on_epoch_end: EpochCallback | None = None,
        console: Any = None) -> TrainResult:
    """Train as ``config`` says (resuming from checkpoint ``resume``); returns a :class:`TrainResult`.

    Writes into ``config.out``: ``log.csv``, ``config.json``, ``last.safetensors`` (+ ``.state.pt``)
    after every epoch and ``best.safetensors`` (+ state) whenever the validation mIoU improves
    (every epoch when there is no validation split). ``on_epoch_end(epoch, row)`` is called after
    the epoch's files are written; returning True stops the run there.
    """
    cfg = config if isinstance(config, TrainConfig) else resolve_config(config)
    out = Path(cfg.out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise WriteError(f"cannot create the output folder: {exc.strerror or exc}", out) from None
    device = pick_device(cfg.device)
    _seed_all(cfg.seed)
    data = build_data(cfg)
    in_channels = int(data.train[0]["points"].shape[1])
    model = create_model(cfg.model, num_classes=len(data.schema), in_channels=in_channels, **cfg.model_kwargs)
    if resume is not None:  # the resumed weights win; the contract keeps what they started from
        init = read_contract(resume).get("init")
    else:
        init = _load_init(cfg, data, model) if cfg.init is not None else None
    model.to(device)
    optimizer = make_optimizer(model, cfg)
    scheduler = make_scheduler(optimizer, cfg)
    power = {"inverse-frequency": 1.0, "sqrt-inverse-frequency": 0.5}.get(cfg.class_weights)
    weights = inverse_frequency_weights(data.train, len(data.schema), power) if power is not None else None
    loss_fn = make_loss(None if weights is None else weights.to(device))
    start, best, best_epoch, bad = 1, math.nan, None, 0
    if resume is not None:
        ckpt = load_checkpoint(resume, expect_schema=data.schema, expect_features=data.features, expect_model=cfg.model)
        if ckpt.model_kwargs != model.model_kwargs:
            raise ParameterError(f"checkpoint model options {ckpt.model_kwargs} differ from this run's {model.model_kwargs}", resume)
        model.load_state_dict(ckpt.state_dict)
        state = load_state(resume)
        optimizer.load_state_dict(state["optimizer"])
        scheduler.load_state_dict(state["scheduler"])
        if cfg.scheduler == "cosine" and scheduler.T_max != cfg.epochs:  # --epochs changed on resume
            _stretch_cosine(scheduler, cfg.epochs)
        start, best, best_epoch, bad = state["epoch"] + 1, state["best_miou"], state["best_epoch"], state["bad_epochs"]
        set_rng_state(state["rng"])
    log = CSVLog(out / "log.csv", keep_until=start - 1 if resume is not None else None)
    (out / "config.json").write_text(json.dumps(cfg.to_dict(), indent=2) + "\n", encoding="utf-8")
    result = TrainResult(cfg, out, out / "last.safetensors", out / "best.safetensors", log.path, start - 1,
                         best_epoch, best, False)
    names = data.schema.names
    sampler = None
    with EpochProgress(cfg.progress, console) as bars:
        for epoch in range(start, cfg.epochs + 1):
            t0 = time.perf_counter()
            data.train.set_epoch(epoch - 1)
            sampler = epoch_sampler(data.train, cfg, len(names), sampler)
            loader = make_loader(data.train, cfg, shuffle=True, epoch=epoch, sampler=sampler)
            n_batches = min(len(loader), cfg.max_batches_per_epoch or len(loader))
            lr = float(optimizer.param_groups[0]["lr"])
            losses, correct, count = [], 0, 0
            task = bars.start(f"epoch {epoch}/{cfg.epochs}", n_batches)
            for b, batch in enumerate(loader):
                if b >= n_batches:
                    break
                loss, c, n = train_step(model, batch, optimizer, loss_fn, cfg.regularizer_weight, device)
                if n:
                    losses.append(loss)
                    correct, count = correct + c, count + n
                bars.advance(task, loss)
            val_loss, cm = math.nan, None
            if data.val is not None:
                val_loss, cm = validate(model, make_loader(data.val, cfg, shuffle=False), loss_fn, len(names),
                                        device, cfg.max_val_batches)
            scheduler.step()
            miou = cm.miou() if cm is not None else math.nan
            row = {"epoch": epoch, "lr": lr, "train_loss": float(np.mean(losses)) if losses else math.nan,
                   "train_acc": correct / count if count else math.nan, "val_loss": val_loss,
                   "val_acc": cm.overall_accuracy() if cm is not None else math.nan, "val_miou": miou}
            improved = _better(miou, best) or data.val is None or best_epoch is None
            if improved:
                best, best_epoch, bad = miou, epoch, 0
            else:
                bad += 1
            per_class = dict(zip(names, cm.per_class_iou().tolist(), strict=True)) if cm is not None else {}
            metrics = {**{k: v for k, v in row.items() if k != "epoch"}, "epoch": epoch, "per_class_iou": per_class,
                       "best_epoch": best_epoch, "best_val_miou": best}
            contract = _contract(cfg, data, model, epoch, metrics, init)
            state = {"epoch": epoch, "optimizer": optimizer.state_dict(), "scheduler": scheduler.state_dict(),
                     "rng": rng_state(), "best_miou": best, "best_epoch": best_epoch, "bad_epochs": bad}
            for path, write in ((result.last, True), (result.best, improved)):
                if write:
                    save_checkpoint(path, model, contract)
                    save_state(path, state)
            row["seconds"] = time.perf_counter() - t0
            log.append(row)
            result.history.append(row)
            result.epoch, result.best_epoch, result.best_miou = epoch, best_epoch, best
            bars.epoch_done(row)
            if cfg.patience is not None and data.val is not None and bad >= cfg.patience:
                result.stopped_early = True
                break
            if on_epoch_end is not None and on_epoch_end(epoch, row) is True:
                break
    return result
