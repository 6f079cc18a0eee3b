"""The typed training configuration: one dataclass, read from TOML / JSON or built from flags.

Every field has a type and a default; :meth:`TrainConfig.from_dict` refuses unknown keys,
values of the wrong type and out-of-range values with a :class:`ParameterError` that names
the field. The CLI flags of ``lidarinspect train`` have the same names (``batch_size`` is
``--batch-size``), and a TOML file holds the same keys at top level::

    model = "robotnet"
    data = "sim_out/"          # dataset folder (manifest.json), S3DIS root, or a folder of labelled files
    points = 512
    batch_size = 16
    epochs = 30
    lr = 1e-3
    scheduler = "cosine"       # or "step" (step_size, gamma) or "none"
    class_weights = "inverse-frequency"
    augment = ["rotate", "jitter:sigma=0.01,clip=0.05"]
    patience = 5
    init = "robotnet-catenary"  # optional: fine-tune from a checkpoint or a shipped model's weights
    [model_kwargs]
    k = 16
"""

from __future__ import annotations

import dataclasses
import difflib
import inspect
import json
import math
import os
import tomllib
import types
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..core.errors import ParameterError, ReadError

__all__ = ["TrainConfig", "load_config", "AUGMENT_NAMES", "SCHEDULERS", "CLASS_WEIGHTS"]

SCHEDULERS = ("cosine", "step", "none")
CLASS_WEIGHTS = ("none", "inverse-frequency", "sqrt-inverse-frequency")
DATA_KINDS = ("auto", "manifest", "s3dis", "folder")
DATASETS = ("auto", "windows", "blocks")
DEVICES = ("auto", "cpu", "cuda")
#: config names of the augmentations → classes of :mod:`lidarinspect.data.augment`
AUGMENT_NAMES = {"rotate": "RandomRotate", "flip": "RandomFlip", "jitter": "Jitter", "scale": "RandomScale", "dropout": "RandomDropout"}


@dataclass
class TrainConfig:
    """Everything that decides a training run (see the module docstring for a TOML example).

    Data: ``data`` is a dataset folder with ``manifest.json`` (or the manifest file), an S3DIS
    root (``Area_*``) or a plain folder of labelled .las/.laz/.ply/.pcd/.npy files (split by a
    stable hash of each file name, ``split_ratios``); ``data_kind`` forces one reading.
    ``dataset`` picks catenary frame windows or room blocks ('auto': windows for catenary
    data, blocks for buildings / S3DIS). ``features`` None = the dataset's default.
    ``val_split`` names the split used for validation (S3DIS has none unless ``val_area``
    is set, so 'test' there means validating on the test area, the usual protocol).
    ``recenter`` (windows only): 'travel' keeps the sensor-frame x, y of eq. 7 and centres z;
    'centroid' centres every axis; 'auto' is 'travel' for simulated catenary manifests (made
    with eq. 7) and 'centroid' for anything else. ``adaptive_windows`` also ends a window
    before it would hold more than ``points`` points (dense masts get short windows).
    ``moving_windows`` moves the training windows' aligned blocks by an offset drawn per epoch,
    so their ends fall on other frames each epoch (validation keeps the plain windows).
    Validation covers every point of every window or block (``cover``), as evaluation does.
    ``common_share`` < 1: each epoch draws every training sample that holds a rarer class but only
    this share of those holding nothing but common classes (each >= 20 % of the split's labelled
    points: a catenary survey's two wires), a fresh draw per epoch
    (:class:`lidarinspect.data.samplers.CommonShareSampler`).
    """

    data: str = ""
    model: str = "robotnet"
    model_kwargs: dict = field(default_factory=dict)
    init: str | None = None
    data_kind: str = "auto"
    schema: str | None = None
    split_ratios: list[float] = field(default_factory=lambda: [0.7, 0.15, 0.15])
    dataset: str = "auto"
    features: list[str] | None = None
    points: int = 512
    intensity_scale: float = 1.0
    frames_per_window: int = 8
    window_stride: int | None = None
    recenter: str = "auto"
    adaptive_windows: bool = False
    moving_windows: bool = False
    block_size: float = 1.0
    block_stride: float = 0.5
    test_area: int | None = 5
    val_area: int | None = None
    s3dis_cache: str | None = None
    val_split: str = "val"
    batch_size: int = 16
    epochs: int = 10
    lr: float = 1e-3
    weight_decay: float = 0.0
    scheduler: str = "cosine"
    min_lr: float = 0.0
    step_size: int = 10
    gamma: float = 0.5
    class_weights: str = "none"
    common_share: float = 1.0
    regularizer_weight: float = 1e-3
    augment: list[str] = field(default_factory=list)
    rotate_axis: str = "auto"
    patience: int | None = None
    seed: int = 0
    num_workers: int = 0
    device: str = "auto"
    max_batches_per_epoch: int | None = None
    max_val_batches: int | None = None
    cache: bool = True
    out: str = "runs/train"
    progress: bool = True

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            setattr(self, f.name, _coerce(f.name, getattr(self, f.name), _HINTS[f.name]))
        self._check()

    def _check(self) -> None:
        if not self.data:
            raise ParameterError("config field 'data' is required: a dataset folder, S3DIS root or folder of labelled files")
        _choice("scheduler", self.scheduler, SCHEDULERS)
        _choice("class_weights", self.class_weights, CLASS_WEIGHTS)
        _choice("data_kind", self.data_kind, DATA_KINDS)
        _choice("dataset", self.dataset, DATASETS)
        _choice("device", self.device, DEVICES)
        _choice("val_split", self.val_split, ("val", "test"))
        _choice("rotate_axis", self.rotate_axis, ("auto", "x", "y", "z"))
        _choice("recenter", self.recenter, ("auto", "centroid", "travel"))
        for name, minimum in (("points", 1), ("frames_per_window", 1), ("batch_size", 1), ("epochs", 1),
                              ("step_size", 1), ("seed", 0), ("num_workers", 0), ("window_stride", 1),
                              ("patience", 1), ("max_batches_per_epoch", 1), ("max_val_batches", 1)):
            value = getattr(self, name)
            if value is not None and value < minimum:
                raise ParameterError(f"config field '{name}' must be >= {minimum}, got {value}")
        for name in ("lr", "block_size", "block_stride", "intensity_scale"):
            if not getattr(self, name) > 0:
                raise ParameterError(f"config field '{name}' must be > 0, got {getattr(self, name)}")
        if not 0 < self.common_share <= 1:
            raise ParameterError(f"config field 'common_share' must be in (0, 1], got {self.common_share}")
        for name in ("weight_decay", "min_lr", "regularizer_weight", "gamma"):
            if getattr(self, name) < 0:
                raise ParameterError(f"config field '{name}' must be >= 0, got {getattr(self, name)}")
        if len(self.split_ratios) != 3 or any(r < 0 for r in self.split_ratios) or sum(self.split_ratios) <= 0:
            raise ParameterError(f"config field 'split_ratios' must be 3 shares (train, val, test) >= 0, got {self.split_ratios}")
        if self.features is not None and (not self.features or self.features[0] != "xyz"):
            raise ParameterError(f"config field 'features' must start with 'xyz', got {self.features}")
        for spec in self.augment:
            parse_augment(spec)
        _check_model(self.model, self.model_kwargs)

    # -- conversions -------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        """A JSON-able dict of every field (round-trips through :meth:`from_dict`)."""
        return json.loads(json.dumps(dataclasses.asdict(self)))

    @classmethod
    def from_dict(cls, values: Any, /, **overrides: Any) -> TrainConfig:
        """Validate a dict (from TOML, JSON or flags); ``overrides`` win over ``values``."""
        if not isinstance(values, dict):
            raise ParameterError(f"a training config is a table of fields, got {type(values).__name__}")
        merged = {**values, **overrides}
        names = [f.name for f in dataclasses.fields(cls)]
        for key in merged:
            if key not in names:
                near = difflib.get_close_matches(str(key), names, n=1)
                hint = f"; did you mean '{near[0]}'?" if near else f"; fields: {', '.join(names)}"
                raise ParameterError(f"unknown config field '{key}'{hint}")
        return cls(**merged)

    def replace(self, **changes: Any) -> TrainConfig:
        return TrainConfig.from_dict(self.to_dict(), **changes)


def parse_augment(spec: Any) -> tuple[str, dict[str, Any]]:
    """'jitter:sigma=0.01,clip=0.05' → ('Jitter', {'sigma': 0.01, 'clip': 0.05})."""
    if not isinstance(spec, str) or not spec.strip():
        raise ParameterError(f"config field 'augment': each item is a name such as 'rotate', got {spec!r}")
    name, _, rest = spec.partition(":")
    key = name.strip().lower()
    classes = {k: v for k, v in AUGMENT_NAMES.items()} | {v.lower(): v for v in AUGMENT_NAMES.values()}
    if key not in classes:
        raise ParameterError(f"config field 'augment': unknown augmentation '{name}'; known: {', '.join(AUGMENT_NAMES)}")
    kwargs: dict[str, Any] = {}
    for part in filter(None, (p.strip() for p in rest.split(","))):
        k, eq, v = part.partition("=")
        if not eq:
            raise ParameterError(f"config field 'augment': '{spec}' needs key=value options, got '{part}'")
        kwargs[k.strip()] = _scalar(v.strip())
    return classes[key], kwargs


def _scalar(text: str) -> Any:
    for conv in (int, float):
        try:
            return conv(text)
        except ValueError:
            pass
    return {"true": True, "false": False}.get(text.lower(), text)


def _check_model(name: str, kwargs: dict) -> None:
    from ..models import list_models, model_info

    if name not in (known := list_models()):
        raise ParameterError(f"config field 'model': unknown model '{name}'; registered: {', '.join(known)}")
    params = inspect.signature(model_info(name).builder).parameters
    if any(p.kind is p.VAR_KEYWORD for p in params.values()):
        return
    allowed = [p for p in params if p not in ("num_classes", "in_channels")]
    if unknown := sorted(set(kwargs) - set(allowed)):
        raise ParameterError(f"config field 'model_kwargs': model '{name}' has no option(s) {unknown}; it accepts {allowed}")


def _choice(name: str, value: str, allowed: tuple[str, ...]) -> None:
    if value not in allowed:
        raise ParameterError(f"config field '{name}' must be one of {', '.join(allowed)}, got {value!r}")


def _coerce(name: str, value: Any, hint: Any) -> Any:
    """Check ``value`` against the annotation ``hint``; ints pass for floats, paths for strings."""
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin in (types.UnionType, typing.Union):
        if value is None and type(None) in args:
            return None
        (inner,) = [a for a in args if a is not type(None)]
        return _coerce(name, value, inner)
    if origin is list:
        if isinstance(value, str):  # "xyz,rgb"; augment items hold commas, so they split on ';'
            sep = ";" if name == "augment" else ","
            value = [v.strip() if args[0] is str else _scalar(v.strip()) for v in value.split(sep) if v.strip()]
        elif name == "features" and isinstance(value, (list, tuple)):  # --features xyz,rgb --features intensity
            value = [v.strip() if isinstance(v, str) else v
                     for item in value for v in (item.split(",") if isinstance(item, str) else [item])]
        if not isinstance(value, (list, tuple)):
            raise ParameterError(f"config field '{name}' must be a list, got {value!r}")
        return [_coerce(name, v, args[0]) for v in value]
    bad = ParameterError(f"config field '{name}' must be {getattr(hint, '__name__', hint)}, got {value!r}")
    if hint is bool:
        if not isinstance(value, bool):
            raise bad
        return value
    if hint is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise bad
        return int(value)
    if hint is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise bad
        return float(value)
    if hint is str:
        if isinstance(value, os.PathLike):
            return os.fspath(value)
        if not isinstance(value, str):
            raise bad
        return value
    if hint is dict:
        if not isinstance(value, dict) or not all(isinstance(k, str) for k in value):
            raise bad
        return json.loads(json.dumps(value))  # a plain JSON-able copy
    raise AssertionError(f"unhandled config type {hint!r}")  # pragma: no cover


_HINTS = typing.get_type_hints(TrainConfig)


def load_config(path: str | os.PathLike, /, **overrides: Any) -> TrainConfig:
    """Read a TOML (or .json) training config; ``overrides`` (e.g. from flags) win over the file."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ReadError(f"cannot read the training config: {exc}", path) from None
    try:
        data = json.loads(text) if path.suffix.lower() == ".json" else tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ReadError(f"not valid TOML: {exc}", path) from None
    except json.JSONDecodeError as exc:
        raise ReadError(f"not valid JSON: {exc.msg} at line {exc.lineno}", path) from None
    try:
        return TrainConfig.from_dict(data, **overrides)
    except ParameterError as exc:
        raise ParameterError(exc.detail, path) from None
