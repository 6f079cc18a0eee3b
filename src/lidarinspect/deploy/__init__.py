"""Running a trained network: inference backends (PyTorch now; ONNX Runtime and TVM build on it).

A backend turns a batch of samples into per-point log-probabilities:

>>> backend = TorchBackend(checkpoint.build_model())     # doctest: +SKIP
>>> logp = backend(batch)      # batch (B, N, C) float32 → (B, N, K) float32 numpy

Imports ``models`` and ``core`` only.
"""

from .backends import (
    ALIASES,
    BACKENDS,
    KERNELS,
    KNN_BACKENDS,
    KNN_SEARCHES,
    Backend,
    CompiledBackend,
    TorchBackend,
    make_backend,
)

__all__ = ["ALIASES", "BACKENDS", "KERNELS", "KNN_BACKENDS", "KNN_SEARCHES", "Backend", "CompiledBackend", "TorchBackend", "make_backend"]
