"""Checkpoints that carry their contract, in the torchvision manner, without pickles.

A checkpoint is ``NAME.safetensors``: the model's ``state_dict`` (weights and buffers) as
safetensors, plus the *contract* as JSON in the safetensors metadata (key
``lidarinspect.contract``) and a SHA-256 of the tensors (``lidarinspect.sha256``), so a flipped
byte is caught. The contract says what the weights expect and where they came from::

    {"format": "lidarinspect-checkpoint", "version": 1,
     "model": {"name": "robotnet", "kwargs": {"num_classes": 8, "in_channels": 3, "k": 16}},
     "schema": {...ClassSchema.to_dict()...}, "features": ["xyz"],
     "normalization": {"dataset": "CatenaryWindows", "recenter": "travel", ...},
     "points_per_sample": 512,
     "data": {"path": ..., "source": "manifest", "kind": "catenary", "scenes": {"train": [...], ...}},
     "metrics": {"epoch": 7, "best_epoch": 7, "best_val_miou": 0.61, "per_class_iou": {...}, ...},
     "epoch": 7, "config": {...TrainConfig...},
     "versions": {"lidarinspect": "0.1.0", "torch": "2.13.0", "python": "3.11.9"}}

The optimizer, scheduler and RNG states for resuming go to ``NAME.state.pt``, written with
``torch.save`` and read with ``torch.load(weights_only=True)`` (plain tensors and containers).
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import pickle
import platform
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch
from safetensors import SafetensorError, safe_open
from safetensors.torch import save_file

from ..core._atomic import atomic_path
from ..core.errors import ParameterError, ReadError, SchemaMismatch
from ..core.schema import ClassSchema, get_schema

__all__ = ["FORMAT", "VERSION", "Checkpoint", "save_checkpoint", "load_checkpoint", "read_contract",
           "read_weights_digest", "state_path", "save_state", "load_state", "versions", "weights_digest"]

FORMAT = "lidarinspect-checkpoint"
VERSION = 1
_CONTRACT_KEY = "lidarinspect.contract"
_HASH_KEY = "lidarinspect.sha256"
_REQUIRED = ("model", "schema", "features", "normalization", "points_per_sample")


def versions() -> dict[str, str]:
    from .. import __version__

    return {"lidarinspect": __version__, "torch": torch.__version__, "python": platform.python_version()}


def state_path(path: str | os.PathLike) -> Path:
    """``run/last.safetensors`` → ``run/last.state.pt``."""
    p = Path(path)
    return p.with_name(p.name.removesuffix(".safetensors") + ".state.pt")


def weights_digest(tensors: dict[str, torch.Tensor]) -> str:
    """SHA-256 (hex) of a state dict's names, dtypes, shapes and bytes (the checkpoint's checksum)."""
    h = hashlib.sha256()
    for name in sorted(tensors):
        t = tensors[name].detach().cpu().contiguous()
        h.update(f"{name}\0{t.dtype}\0{tuple(t.shape)}\0".encode())
        h.update(t.reshape(-1).view(torch.uint8).numpy().tobytes() if t.numel() else b"")
    return h.hexdigest()


def _jsonable(value: Any) -> Any:
    """NaN/inf → None, tuples → lists, numpy/torch scalars → Python numbers."""
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if hasattr(value, "item") and not isinstance(value, (str, bytes)):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


@dataclass
class Checkpoint:
    """Weights (``state_dict``) plus the contract; :meth:`build_model` makes the network."""

    state_dict: dict[str, torch.Tensor]
    contract: dict[str, Any]
    path: Path | None = None

    @property
    def model_name(self) -> str:
        return self.contract["model"]["name"]

    @property
    def model_kwargs(self) -> dict[str, Any]:
        return dict(self.contract["model"]["kwargs"])

    @property
    def schema(self) -> ClassSchema:
        return ClassSchema.from_dict(self.contract["schema"])

    @property
    def features(self) -> tuple[str, ...]:
        return tuple(self.contract["features"])

    @property
    def points(self) -> int:
        return int(self.contract["points_per_sample"])

    @property
    def metrics(self) -> dict[str, Any]:
        return dict(self.contract.get("metrics") or {})

    @property
    def epoch(self) -> int:
        return int(self.contract.get("epoch", 0))

    def build_model(self, device: str | torch.device = "cpu") -> torch.nn.Module:
        """The network with these weights, in eval mode."""
        from .registry import create_model

        model = create_model(self.model_name, **self.model_kwargs)
        try:
            model.load_state_dict(self.state_dict, strict=True)
        except RuntimeError as exc:
            raise ReadError(f"weights do not fit model '{self.model_name}' {self.model_kwargs}: {exc}", self.path) from None
        return model.to(device).eval()


def save_checkpoint(path: str | os.PathLike, model: torch.nn.Module, contract: dict[str, Any]) -> Path:
    """Write ``model.state_dict()`` and ``contract`` to ``path`` (``.safetensors``) atomically."""
    path = Path(path)
    missing = [k for k in _REQUIRED if k not in contract]
    if missing:
        raise ParameterError(f"checkpoint contract lacks {missing}")
    tensors = {k: v.detach().cpu().contiguous() for k, v in model.state_dict().items()}
    doc = {"format": FORMAT, "version": VERSION, "versions": versions(), **_jsonable(contract)}
    meta = {_CONTRACT_KEY: json.dumps(doc, allow_nan=False), _HASH_KEY: weights_digest(tensors),
            "format": "pt"}
    with atomic_path(path) as tmp:
        save_file(tensors, str(tmp), metadata=meta)
    return path


def _open(path: Path, tensors: bool) -> tuple[dict[str, str], dict[str, torch.Tensor]]:
    if not path.is_file():
        raise ReadError("no such checkpoint file", path)
    try:
        with safe_open(str(path), framework="pt", device="cpu") as fh:
            meta = fh.metadata() or {}
            data = {k: fh.get_tensor(k) for k in fh.keys()} if tensors else {}
    except (SafetensorError, OSError, ValueError, RuntimeError) as exc:
        raise ReadError(f"not a readable safetensors checkpoint (damaged or truncated?): {exc}", path) from None
    return meta, data


def _parse_contract(meta: dict[str, str], path: Path) -> dict[str, Any]:
    if _CONTRACT_KEY not in meta:
        raise ReadError("a safetensors file without a lidarinspect contract; it was not written by lidarinspect train", path)
    try:
        doc = json.loads(meta[_CONTRACT_KEY])
    except json.JSONDecodeError as exc:
        raise ReadError(f"damaged checkpoint contract: {exc.msg}", path) from None
    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        raise ReadError(f"checkpoint contract is not '{FORMAT}'", path)
    if doc.get("version") != VERSION:
        raise ReadError(f"checkpoint contract version {doc.get('version')!r}; this lidarinspect reads {VERSION}", path)
    if missing := [k for k in _REQUIRED if k not in doc]:
        raise ReadError(f"checkpoint contract lacks {missing}", path)
    try:
        ClassSchema.from_dict(doc["schema"])
        str(doc["model"]["name"]), dict(doc["model"]["kwargs"])
    except (ParameterError, KeyError, TypeError, ValueError) as exc:
        raise ReadError(f"damaged checkpoint contract: {exc}", path) from None
    return doc


def read_contract(path: str | os.PathLike) -> dict[str, Any]:
    """The contract of a checkpoint, without loading its weights."""
    path = Path(path)
    return _parse_contract(_open(path, tensors=False)[0], path)


def read_weights_digest(path: str | os.PathLike) -> str | None:
    """The SHA-256 of a checkpoint's weights as written (:func:`weights_digest`), without loading them."""
    path = Path(path)
    meta = _open(path, tensors=False)[0]
    _parse_contract(meta, path)
    return meta.get(_HASH_KEY)


def _same_schema(a: ClassSchema, b: ClassSchema) -> bool:
    return [(c.id, c.name) for c in a.classes] == [(c.id, c.name) for c in b.classes]


def _describe(schema: ClassSchema) -> str:
    return f"'{schema.name}' ({len(schema)} classes: {', '.join(schema.names)})"


def load_checkpoint(
    path: str | os.PathLike,
    expect_schema: str | ClassSchema | dict | None = None,
    expect_features: Any = None,
    expect_model: str | None = None,
) -> Checkpoint:
    """Read a checkpoint and check its contract against what the caller has.

    ``expect_schema`` (name, ClassSchema or dict) must have the same class ids and names (colours
    may differ), ``expect_features`` the same feature names in order — else :class:`SchemaMismatch`;
    ``expect_model`` must be the model name — else :class:`ParameterError`. Both sides are named.
    A missing, damaged or foreign file raises :class:`ReadError`.
    """
    path = Path(path)
    meta, tensors = _open(path, tensors=True)
    contract = _parse_contract(meta, path)
    if meta.get(_HASH_KEY) != weights_digest(tensors):
        raise ReadError("checkpoint weights do not match their checksum (the file is damaged)", path)
    ckpt = Checkpoint(tensors, contract, path)
    if expect_schema is not None:
        want = ClassSchema.from_dict(expect_schema) if isinstance(expect_schema, dict) else get_schema(expect_schema)
        if not _same_schema(want, ckpt.schema):
            raise SchemaMismatch(
                f"checkpoint was trained with schema {_describe(ckpt.schema)} but the data uses {_describe(want)}", path)
    if expect_features is not None:
        want_f = (expect_features,) if isinstance(expect_features, str) else tuple(expect_features)
        if want_f != ckpt.features:
            raise SchemaMismatch(
                f"checkpoint expects input features {list(ckpt.features)} but the data gives {list(want_f)}", path)
    if expect_model is not None and expect_model != ckpt.model_name:
        raise ParameterError(f"checkpoint holds model '{ckpt.model_name}' but '{expect_model}' was requested", path)
    return ckpt


def save_state(path: str | os.PathLike, state: dict[str, Any]) -> Path:
    """Write a resume state (tensors, numbers, strings, lists, dicts only) next to a checkpoint."""
    dest = state_path(path) if str(path).endswith(".safetensors") else Path(path)
    with atomic_path(dest) as tmp:
        torch.save(state, tmp)
    return dest


def load_state(path: str | os.PathLike) -> dict[str, Any]:
    """Read a resume state with ``torch.load(weights_only=True)``; damage → :class:`ReadError`."""
    dest = state_path(path) if str(path).endswith(".safetensors") else Path(path)
    if not dest.is_file():
        raise ReadError("no resume state beside this checkpoint (expected *.state.pt)", dest)
    try:
        state = torch.load(dest, map_location="cpu", weights_only=True)
    except (RuntimeError, EOFError, KeyError, ValueError, OSError, pickle.UnpicklingError, zipfile.BadZipFile) as exc:
        raise ReadError(f"damaged resume state: {str(exc).splitlines()[0] if str(exc) else type(exc).__name__}", dest) from None
    if not isinstance(state, dict) or "epoch" not in state:
        raise ReadError("not a lidarinspect resume state (no 'epoch')", dest)
    return state
