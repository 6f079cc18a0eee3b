"""Inference backends: a callable from a (B, N, C) float32 batch to (B, N, K) log-probabilities.

Shapes:
    batch: (B, N, C) float32 numpy, xyz in the first 3 channels; returns (B, N, K) float32 numpy.
"""

from __future__ import annotations

from typing import Any, Protocol

import numpy as np

from ..core.errors import ParameterError

__all__ = ["BACKENDS", "Backend", "TorchBackend", "make_backend"]

#: the backend names :func:`make_backend` knows
BACKENDS = ("torch",)


class Backend(Protocol):
    name: str

    def __call__(self, batch: np.ndarray) -> np.ndarray: ...


class TorchBackend:
    """Eager PyTorch on the CPU (or CUDA), no autograd; ``threads`` sets torch's intra-op threads."""

    name = "torch"

    def __init__(self, model: Any, device: str = "cpu", threads: int | None = None) -> None:
        import torch

        if threads is not None:
            if threads < 1:
                raise ParameterError(f"threads must be >= 1, got {threads}")
            torch.set_num_threads(int(threads))
        self._torch = torch
        self.device = device
        self.model = model.to(device).eval()

    def __call__(self, batch: np.ndarray) -> np.ndarray:
        batch = np.ascontiguousarray(batch, dtype=np.float32)
        if batch.ndim != 3:
            raise ParameterError(f"a batch must be (B, N, C), got shape {batch.shape}")
        with self._torch.inference_mode():
            out = self.model(self._torch.from_numpy(batch).to(self.device))
        return out.float().cpu().numpy()

    def __repr__(self) -> str:
        return f"TorchBackend(model={type(self.model).__name__}, device={self.device!r})"


def make_backend(name: str, model: Any, **options: Any) -> Backend:
    """The backend ``name`` (see :data:`BACKENDS`) around a built model."""
    if name == "torch":
        return TorchBackend(model, **options)
    raise ParameterError(f"unknown backend '{name}'; available: {', '.join(BACKENDS)}")
