"""Fused CPU kernels (Numba) for the per-rank loops of RobotNet's eager inference.

Eager PyTorch runs a block's neighbour aggregation as k = 16 rounds of four kernels (gather,
subtract, ReLU, multiply-add), each a pass over a (rows, 128) table; the depthwise window of
a DP module as 3 gathers and 3 multiply-adds. Here each is one loop nest that reads every
neighbour row once and keeps the sums in registers. The arithmetic is the loops', in the same
order (each multiply-add fused, as PyTorch's vectorised addcmul computes it), so on this project's 2-core AMD EPYC the outputs were the eager ones bit for bit on
every ``segment`` batch tried (the tests allow 1e-5, for other CPUs). Used only where :func:`fused_kernels` is active and the forward is
plain eager inference on float32 CPU tensors; autograd, ``torch.export`` and the compilers
keep the PyTorch forms.

Numba compiles each kernel on first use (~1 s) and caches it on disk for later processes.

Shapes: R rows (B·N points), W channels, k neighbours; ``idx`` (R, k) int64 row indices.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from contextvars import ContextVar
from typing import Any

import numpy as np
import torch

from ..core.errors import MissingDependency

__all__ = ["fused_kernels", "active", "rank_aggregate", "depthwise_window"]

_ACTIVE = ContextVar("fused_kernels", default=False)
_JIT: dict[str, Any] = {}


@contextmanager
def fused_kernels(on: bool = True) -> Iterator[None]:
    """Run RobotNet's per-rank loops as this module's kernels inside the block (compiles them
    on first use; a missing Numba raises :class:`MissingDependency` here, not mid-forward)."""
    if on:
        _kernels()
    token = _ACTIVE.set(on)
    try:
        yield
    finally:
        _ACTIVE.reset(token)


def active(*tensors: torch.Tensor) -> bool:
    """Whether the fused kernels take these tensors: inside :func:`fused_kernels`, float32 CPU
    tensors, no autograd recording."""
    return (_ACTIVE.get() and not torch.is_grad_enabled()
            and all(t.device.type == "cpu" and t.dtype == torch.float32 for t in tensors))


def _kernels() -> dict[str, Any]:
    if not _JIT:
        try:
            import numba
        except ImportError:
            raise MissingDependency("numba", "fast", "kernels='numba' (fused CPU loops)") from None
        # "contract": a·b + c as one fused multiply-add, as PyTorch's vectorised addcmul computes it
        jit = numba.njit(cache=True, boundscheck=False, nogil=True, fastmath={"contract"})
        _JIT["aggregate"] = jit(_aggregate)
        _JIT["depthwise"] = jit(_depthwise)
    return _JIT


def _aggregate(neighbour: np.ndarray, centre: np.ndarray, idx: np.ndarray, out: np.ndarray) -> None:  # pragma: no cover - compiled
    rows, k = idx.shape
    width = out.shape[1]
    zero = np.float32(0.0)
    acc = np.empty(width, dtype=np.float32)  # one point's sums, kept in registers / L1
    for i in range(rows):
        acc[:] = zero
        for j in range(k):
            r = idx[i, j]
            for c in range(width):
                e = neighbour[r, c] - centre[i, c]
                w = neighbour[r, width + c] - centre[i, width + c]
                e = zero if e < zero else e  # float32 throughout (a literal 0.0 would make these float64);
                w = zero if w < zero else w  # NaN stays NaN, as in torch.relu
                acc[c] += e * w
        out[i, :] = acc


def _depthwise(x: np.ndarray, idx: np.ndarray, taps: np.ndarray, out: np.ndarray) -> None:  # pragma: no cover - compiled
    rows = idx.shape[0]
    count, channels = taps.shape  # (K, C): tap j's weights contiguous over the channels
    for i in range(rows):
        r = idx[i, 0]
        for c in range(channels):
            out[i, c] = x[r, c] * taps[0, c]
        for j in range(1, count):
            r = idx[i, j]
            for c in range(channels):
                out[i, c] += x[r, c] * taps[j, c]


def _rows(values: torch.Tensor, idx: torch.Tensor) -> tuple[np.ndarray, np.ndarray]:
    """``values`` (B, N, C) as (B·N, C) rows and ``idx`` (B, N, k) as row indices (R, k)."""
    b, n, c = values.shape
    table = values.reshape(b * n, c).contiguous().numpy()
    if b > 1:
        idx = idx + (torch.arange(b, dtype=idx.dtype) * n).reshape(b, 1, 1)
    return table, np.ascontiguousarray(idx.reshape(b * n, -1).numpy(), dtype=np.int64)


def rank_aggregate(neighbour: torch.Tensor, centre: torch.Tensor, idx: torch.Tensor) -> torch.Tensor:
    """``Σ_j ReLU(n_j − c)[:W] · ReLU(n_j − c)[W:]`` over each point's neighbours j (the loop of
    :meth:`Block.aggregate`). Shapes: neighbour, centre (B, N, 2W), idx (B, N, k) → (B, N, W)."""
    b, n, two_w = neighbour.shape
    table, rows = _rows(neighbour, idx)
    cen = centre.reshape(b * n, two_w).contiguous().numpy()
    out = np.empty((b * n, two_w // 2), dtype=np.float32)
    _kernels()["aggregate"](table, cen, rows, out)
    return torch.from_numpy(out).reshape(b, n, two_w // 2)


def depthwise_window(x: torch.Tensor, idx: torch.Tensor, weight: torch.Tensor) -> torch.Tensor:
    """``Σ_j w[c, j] · x[nbr_j, c]`` over the first K neighbours (no bias; the depthwise branch of
    :func:`window_conv`). Shapes: x (B, N, C), idx (B, N, k ≥ K), weight (C, K) → (B, N, C)."""
    b, n, c = x.shape
    table, rows = _rows(x, idx[..., : weight.shape[1]])
    out = np.empty((b * n, c), dtype=np.float32)
    taps = np.ascontiguousarray(weight.detach().numpy().T, dtype=np.float32)  # (K, C)
    _kernels()["depthwise"](table, rows, taps, out)
    return torch.from_numpy(out).reshape(b, n, c)
