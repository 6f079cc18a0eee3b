"""OpenVINO backend: the model's ONNX graph (cached, as for ONNX Runtime) compiled for the CPU.

``precision='f32'`` keeps parity with eager PyTorch. OpenVINO's own default on CPUs with AMX is
bf16, which for a kNN network changes the neighbours (distances in bf16) and with them the labels
(measured on RobotNet: 76 % identical labels), so bf16 is only used when asked for.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..core.errors import MissingDependency, ParameterError
from .onnxruntime_backend import GraphBackend, cached_onnx

__all__ = ["OpenVinoBackend", "PRECISIONS"]

PRECISIONS = ("f32", "bf16")


class OpenVinoBackend(GraphBackend):
    """The model through OpenVINO Runtime on the CPU, at ``precision`` (f32 or bf16)."""

    name = "openvino"

    def __init__(self, model: Any, device: str = "cpu", threads: int | None = None, precision: str = "f32") -> None:
        try:
            import openvino
        except ImportError:
            raise MissingDependency("openvino", "openvino", "the openvino backend") from None
        if device != "cpu":
            raise ParameterError(f"the openvino backend runs on the CPU here, not {device!r}")
        if precision not in PRECISIONS:
            raise ParameterError(f"precision must be one of {', '.join(PRECISIONS)}, got {precision!r}")
        if threads is not None and threads < 1:
            raise ParameterError(f"threads must be >= 1, got {threads}")
        self._ov, self.model, self.threads, self.precision = openvino, model.eval(), threads, precision
        self._request: Any = None
        if precision != "f32":
            self.name = f"openvino-{precision}"

    def _open(self, channels: int) -> None:
        path = cached_onnx(self.model, channels)
        config: dict[str, Any] = {"INFERENCE_PRECISION_HINT": self.precision}
        if self.threads is not None:
            config["INFERENCE_NUM_THREADS"] = int(self.threads)
        compiled = self._ov.Core().compile_model(str(path), "CPU", config)
        self._request, self.path = compiled.create_infer_request(), path

    def _run(self, batch: np.ndarray) -> np.ndarray:
        return np.array(self._request.infer({0: batch})[0], dtype=np.float32, copy=True)

    def __repr__(self) -> str:
        return f"OpenVinoBackend(model={type(self.model).__name__}, precision={self.precision!r})"
