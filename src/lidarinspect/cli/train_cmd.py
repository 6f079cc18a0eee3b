"""`lidarinspect train`: train a segmentation network from a TOML config and/or flags.

Every field of :class:`lidarinspect.train.TrainConfig` is a flag of the same name
(``batch_size`` → ``--batch-size``); flags win over ``--config FILE.toml``, which wins over
the config stored in a ``--resume`` checkpoint. torch is imported only when the command runs.

    lidarinspect train --data sim_out/ --model robotnet --epochs 30 --out runs/rn
    lidarinspect train --config train.toml --augment rotate --augment "jitter:sigma=0.01,clip=0.05"
    lidarinspect train --resume runs/rn/last.safetensors
    lidarinspect train --data my_labelled_las/ --schema catenary --init robotnet-catenary --epochs 10 --lr 3e-4
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Annotated, Any

import typer

from ..core.errors import ParameterError

__all__ = ["train"]

_S = str | None
_I = int | None
_F = float | None
_B = bool | None


def _opt(help: str, *names: str) -> Any:
    return typer.Option(*names, help=help, show_default=False)


def train(
    config: Annotated[Path | None, _opt("TOML (or JSON) file with config fields at top level.", "--config")] = None,
    resume: Annotated[Path | None, _opt("Checkpoint (.safetensors with its .state.pt) to continue from.", "--resume")] = None,
    out: Annotated[Path | None, _opt("Output folder: log.csv, config.json, best/last checkpoints.", "--out")] = None,
    data: Annotated[_S, _opt("Dataset folder (manifest.json), S3DIS root, or folder of labelled clouds.")] = None,
    model: Annotated[_S, _opt("Registered model name (see `lidarinspect models`).")] = None,
    model_kwargs: Annotated[_S, _opt("Model options as JSON, e.g. '{\"k\": 16}'.")] = None,
    init: Annotated[_S, _opt("Fine-tune: start from the weights of this checkpoint or shipped model (e.g. "
                             "robotnet-catenary); its model, classes, features and normalisation must match the run's.")] = None,
    data_kind: Annotated[_S, _opt("auto | manifest | s3dis | folder.")] = None,
    schema: Annotated[_S, _opt("Class schema of a plain folder of clouds (catenary, s3dis).")] = None,
    split_ratios: Annotated[_S, _opt("train,val,test shares for a plain folder (default 0.7,0.15,0.15).")] = None,
    dataset: Annotated[_S, _opt("auto | windows (catenary frames) | blocks (rooms).")] = None,
    features: Annotated[list[str] | None, _opt("Input features, xyz first: xyz,rgb,room_xyz,intensity,...")] = None,
    points: Annotated[_I, _opt("Points per sample (default 512).")] = None,
    intensity_scale: Annotated[_F, _opt("Factor applied to the intensity feature (default 1).")] = None,
    frames_per_window: Annotated[_I, _opt("Consecutive frames per catenary window (default 8).")] = None,
    window_stride: Annotated[_I, _opt("Frames between window starts (default: the window width).")] = None,
    recenter: Annotated[_S, _opt("Windows: auto | travel (keep sensor x, y; centre z) | centroid.")] = None,
    adaptive_windows: Annotated[_B, _opt("Windows: also end a window before it holds more than --points points.",
                                         "--adaptive-windows/--fixed-windows")] = None,
    moving_windows: Annotated[_B, _opt("Windows: move the training windows by an offset drawn per epoch, so their "
                                       "ends fall on other frames each epoch.", "--moving-windows/--still-windows")] = None,
    block_size: Annotated[_F, _opt("Room block edge in metres (default 1.0).")] = None,
    block_stride: Annotated[_F, _opt("Metres between block starts (default 0.5).")] = None,
    test_area: Annotated[_I, _opt("S3DIS test area (default 5).")] = None,
    val_area: Annotated[_I, _opt("S3DIS validation area (default none).")] = None,
    s3dis_cache: Annotated[_S, _opt("Folder for converted S3DIS rooms (.npz).")] = None,
    val_split: Annotated[_S, _opt("Split to validate on: val | test.")] = None,
    batch_size: Annotated[_I, _opt("Samples per batch (default 16).")] = None,
    epochs: Annotated[_I, _opt("Number of epochs (default 10).")] = None,
    lr: Annotated[_F, _opt("Adam learning rate (default 1e-3).")] = None,
    weight_decay: Annotated[_F, _opt("Adam weight decay (default 0).")] = None,
    scheduler: Annotated[_S, _opt("Learning-rate schedule: cosine | step | none.")] = None,
    min_lr: Annotated[_F, _opt("Final learning rate of the cosine schedule (default 0).")] = None,
    step_size: Annotated[_I, _opt("Epochs between steps of the step schedule (default 10).")] = None,
    gamma: Annotated[_F, _opt("Factor of the step schedule (default 0.5).")] = None,
    class_weights: Annotated[_S, _opt("none | inverse-frequency | sqrt-inverse-frequency (from the train split).")] = None,
    common_share: Annotated[_F, _opt("Share of the training windows holding only common classes (>= 20 % of the "
                                     "points: the two wires) drawn each epoch; the rest are all drawn (default 1).")] = None,
    regularizer_weight: Annotated[_F, _opt("Weight of model.regularizer() (PointNet T-Net, default 1e-3).")] = None,
    augment: Annotated[list[str] | None, _opt("Augmentation, repeatable: rotate, flip, jitter, scale, dropout[:k=v,...] (flip: mirror x, the two sides of the track).")] = None,
    rotate_axis: Annotated[_S, _opt("Rotation axis: auto (y for catenary, z for rooms) | x | y | z.")] = None,
    patience: Annotated[_I, _opt("Stop after this many epochs without a better val mIoU.")] = None,
    seed: Annotated[_I, _opt("Seed of weights, sampling, augmentation and shuffling (default 0).")] = None,
    num_workers: Annotated[_I, _opt("DataLoader worker processes (default 0).")] = None,
    device: Annotated[_S, _opt("auto | cpu | cuda.")] = None,
    max_batches_per_epoch: Annotated[_I, _opt("Train on at most this many batches per epoch.")] = None,
    max_val_batches: Annotated[_I, _opt("Validate on at most this many batches.")] = None,
    cache: Annotated[_B, _opt("Keep every scene in memory.", "--cache/--no-cache")] = None,
    progress: Annotated[_B, _opt("Show progress bars.", "--progress/--no-progress")] = None,
) -> None:
    """Train a segmentation network; writes log.csv and best/last checkpoints into --out."""
    given = {k: v for k, v in locals().items() if k not in ("config", "resume") and v is not None}
    if "out" in given:
        given["out"] = str(given["out"])
    if "model_kwargs" in given:
        try:
            given["model_kwargs"] = json.loads(given["model_kwargs"])
        except json.JSONDecodeError as exc:
            raise ParameterError(f"--model-kwargs must be a JSON object such as '{{\"k\": 16}}': {exc.msg}") from None
    if "split_ratios" in given:
        try:
            given["split_ratios"] = [float(v) for v in given["split_ratios"].split(",")]
        except ValueError:
            raise ParameterError(f"--split-ratios must be three numbers such as 0.7,0.15,0.15, got {split_ratios!r}") from None
    from ..train import fit, resolve_config

    cfg = resolve_config(config, resume, **given)
    from rich.console import Console

    console = Console(highlight=False)
    result = fit(cfg, resume=resume, console=Console(stderr=True, highlight=False))
    best = ("n/a (no validation split)" if math.isnan(result.best_miou)
            else f"{result.best_miou:.4f} (epoch {result.best_epoch})")
    console.print(f"trained {cfg.model} to epoch {result.epoch}/{cfg.epochs}"
                  f"{' (stopped early)' if result.stopped_early else ''}; best val mIoU {best}")
    console.print(f"checkpoints: {result.best}  {result.last}\nlog: {result.log}")
