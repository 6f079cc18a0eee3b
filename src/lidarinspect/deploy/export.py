"""Export a checkpoint's network to ONNX, with its contract embedded as metadata.

>>> export_onnx("robotnet-catenary", "robotnet.onnx")        # doctest: +SKIP

The graph takes ``points`` (B, N, C) float32 and returns ``logp`` (B, N, K) float32; B and N are
dynamic axes (any batch, any number of points ≥ the model's k). The checkpoint's contract (model
name and kwargs, class schema, input features, sampling) is stored under the metadata key
``lidarinspect.contract`` as JSON, so an exported file carries what it must be fed; the graph is
checked with ``onnx.checker`` before it is renamed into place.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

from ..core._atomic import atomic_path
from ..core.errors import MissingDependency, ParameterError
from ..models.checkpoint import Checkpoint
from ..models.pretrained import resolve_checkpoint
from .onnxruntime_backend import OPSET, model_to_onnx

__all__ = ["export_onnx", "onnx_bytes", "read_onnx_contract", "CONTRACT_KEY", "OPSET"]

CONTRACT_KEY = "lidarinspect.contract"


def _onnx() -> Any:
    try:
        import onnx
    except ImportError:
        raise MissingDependency("onnx", "deploy", "ONNX export") from None
    return onnx


def onnx_bytes(ckpt: Checkpoint, points: int = 512, opset: int = OPSET) -> bytes:
    """The checked ONNX model of ``ckpt`` as bytes (traced at 1 × ``points`` points), contract embedded."""
    onnx = _onnx()
    if points < 1:
        raise ParameterError(f"points must be >= 1, got {points}")
    channels = int(ckpt.model_kwargs.get("in_channels", 3))
    proto = onnx.load_from_string(model_to_onnx(ckpt.build_model(), channels, points, opset))
    entry = proto.metadata_props.add()
    entry.key, entry.value = CONTRACT_KEY, json.dumps(ckpt.contract, sort_keys=True)
    proto.producer_name = "lidarinspect"
    onnx.checker.check_model(proto)
    return proto.SerializeToString()


def export_onnx(model: str | os.PathLike, dest: str | os.PathLike, points: int = 512, opset: int = OPSET) -> Path:
    """Write the ONNX model of ``model`` (a pretrained name or a checkpoint path) to ``dest``."""
    dest = Path(dest)
    if dest.suffix.lower() != ".onnx":
        raise ParameterError(f"{dest}: an ONNX export is written to a .onnx file")
    data = onnx_bytes(resolve_checkpoint(str(model)), points=points, opset=opset)
    with atomic_path(dest) as tmp:
        tmp.write_bytes(data)
    return dest


def read_onnx_contract(path: str | os.PathLike) -> dict[str, Any]:
    """The contract embedded in an exported ONNX file (raises ParameterError if it has none)."""
    onnx = _onnx()
    proto = onnx.load(os.fspath(path), load_external_data=False)
    for entry in proto.metadata_props:
        if entry.key == CONTRACT_KEY:
            return json.loads(entry.value)
    raise ParameterError(f"{path}: not a lidarinspect export (no '{CONTRACT_KEY}' metadata)")
