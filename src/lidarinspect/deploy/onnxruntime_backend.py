"""ONNX Runtime backend: the model exported once to ONNX (cached on disk), run by ORT's CPU provider."""

from __future__ import annotations

import io as _io
from pathlib import Path
from typing import Any

import numpy as np

from ..core._atomic import atomic_path
from ..core.errors import MissingDependency, ParameterError
from ._cache import cache_root, model_key

__all__ = ["GraphBackend", "OnnxRuntimeBackend", "OPSET", "cached_onnx", "model_to_onnx"]

OPSET = 17


def model_to_onnx(model: Any, channels: int, points: int = 512, opset: int = OPSET) -> bytes:
    """ONNX bytes of a built model; B and N are dynamic axes. Shapes: points (B, N, C) → logp (B, N, K)."""
    import torch

    example = torch.rand(1, points, channels, generator=torch.Generator().manual_seed(0))
    buf = _io.BytesIO()
    with torch.no_grad():
        torch.onnx.export(model.eval(), (example,), buf, dynamo=False, opset_version=opset, input_names=["points"],
                          output_names=["logp"], dynamic_axes={"points": {0: "batch", 1: "n"},
                                                               "logp": {0: "batch", 1: "n"}})
    return buf.getvalue()


def cached_onnx(model: Any, channels: int) -> Path:
    """The ONNX file of ``model`` in the cache (exported now if the cache has none for its weights)."""
    import torch

    key = model_key(model, channels, OPSET, torch.__version__)
    path = cache_root() / "onnx" / f"{type(model).__name__.lower()}-{key}.onnx"
    if not path.is_file():
        path.parent.mkdir(parents=True, exist_ok=True)
        data = model_to_onnx(model, channels)
        with atomic_path(path) as tmp:
            tmp.write_bytes(data)
    return path


class GraphBackend:
    """A backend that runs the model's cached ONNX graph: opened on the first batch (its channel
    count is known then), and the batch checked on every call. Subclasses give ``_open`` / ``_run``."""

    name = "graph"
    _channels: int | None = None

    def _open(self, channels: int) -> None:
        raise NotImplementedError

    def _run(self, batch: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def __call__(self, batch: np.ndarray) -> np.ndarray:
        batch = np.ascontiguousarray(batch, dtype=np.float32)
        if batch.ndim != 3:
            raise ParameterError(f"a batch must be (B, N, C), got shape {batch.shape}")
        if self._channels is None:
            self._open(batch.shape[2])
            self._channels = batch.shape[2]
        elif batch.shape[2] != self._channels:
            raise ParameterError(f"this backend was built for {self._channels} input channels, got {batch.shape[2]}")
        return self._run(batch)

    def warmup(self, shape: tuple[int, int, int]) -> None:
        self(np.zeros(shape, dtype=np.float32))


class OnnxRuntimeBackend(GraphBackend):
    """The model through ONNX Runtime (CPU). The ONNX graph is exported on the first batch (its
    channel count is known then) and cached under ``cache_root()/onnx`` by a hash of the weights."""

    name = "onnxruntime"

    def __init__(self, model: Any, device: str = "cpu", threads: int | None = None) -> None:
        try:
            import onnxruntime
        except ImportError:
            raise MissingDependency("onnxruntime", "deploy", "the onnxruntime backend") from None
        if device != "cpu":
            raise ParameterError(f"the onnxruntime backend runs on the CPU, not {device!r}")
        if threads is not None and threads < 1:
            raise ParameterError(f"threads must be >= 1, got {threads}")
        self._ort, self.model, self.threads = onnxruntime, model.eval(), threads
        self._session: Any = None
        self.path: Path | None = None

    def _open(self, channels: int) -> None:
        path = cached_onnx(self.model, channels)
        options = self._ort.SessionOptions()
        if self.threads is not None:
            options.intra_op_num_threads = int(self.threads)
        options.graph_optimization_level = self._ort.GraphOptimizationLevel.ORT_ENABLE_ALL
        self._session = self._ort.InferenceSession(str(path), options, providers=["CPUExecutionProvider"])
        self.path = path

    def _run(self, batch: np.ndarray) -> np.ndarray:
        (out,) = self._session.run(None, {"points": batch})
        return out

    def __repr__(self) -> str:
        return f"OnnxRuntimeBackend(model={type(self.model).__name__}, path={self.path})"
