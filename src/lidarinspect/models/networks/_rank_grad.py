"""Hand-written backward passes for RobotNet's three per-rank loops (training speed on CPU).

Eager autograd records every step of a per-rank loop (gather, subtract, ReLU, multiply-add for
each of the k neighbour ranks) and replays it in reverse with a copy, an expand and a scatter per
step: on a 2-core CPU a training step's backward took ~2.7× its forward. These functions compute
the same forward with the same loop (the same floating-point operations in the same order, so
outputs are bit-identical to the plain loop), keep only their inputs, and in the backward
recompute each rank's pair features once and add its gradient with one ``index_add_``.

Used only while autograd records (training); inference, ``torch.export`` and ONNX keep the plain
loops of :mod:`._robotnet_parts`. On CPU tensors (float32 or float64) the three forwards
and the three backwards run as Numba loop nests (:mod:`.._train_kernels`: each pass over the
table once, the neighbour rows' gradients gathered rather than scattered; the forward's
multiply-adds fused as PyTorch's vectorised addcmul fuses them, bit for bit on this project's
CPU, the backwards' sums in another order, ~1e-6 of the largest gradient); inside
:func:`torch_loops`, or on other devices, the PyTorch loops below run.

Shapes: R rows (points of the flattened batch), k ranks; the functions take the index rank-major,
``idx`` (k, R) int64 row indices, so each rank's index is contiguous.
"""

from __future__ import annotations

from typing import Any

import torch

from .. import _train_kernels

__all__ = ["rank_aggregate", "depthwise_window", "dense_window", "flat_index", "torch_loops"]

#: run the training passes as the PyTorch loops below, not the Numba kernels (comparisons, tests)
torch_loops = _train_kernels.torch_loops
_kernels_take = _train_kernels.takes


def _np(t: torch.Tensor) -> Any:
    return t.detach().contiguous().numpy()


def flat_index(idx: torch.Tensor, n: int) -> torch.Tensor:
    """(B, N, k) per-sample indices → (k, B·N) row indices of the (B·N, C) flattened features."""
    b = idx.shape[0]
    if b > 1:
        idx = idx + (torch.arange(b, device=idx.device, dtype=idx.dtype) * n).reshape(b, 1, 1)
    return idx.reshape(-1, idx.shape[-1]).t().contiguous()


class _RankAggregate(torch.autograd.Function):
    """``Σ_j ReLU(N[idx_j] − C)[:W] · ReLU(N[idx_j] − C)[W:]`` (``Block.aggregate``'s loop)."""

    @staticmethod
    def forward(ctx: Any, neighbour: torch.Tensor, centre: torch.Tensor, idx: torch.Tensor) -> torch.Tensor:
        ctx.kernels = _kernels_take(neighbour, centre)
        ctx.save_for_backward(neighbour, centre, idx)
        if ctx.kernels:
            return torch.from_numpy(_train_kernels.aggregate(_np(neighbour), _np(centre), _np(idx)))
        width = neighbour.shape[1] // 2
        total = neighbour.new_zeros(neighbour.shape[0], width)
        for j in range(idx.shape[0]):
            pair = neighbour.index_select(0, idx[j]).sub_(centre).relu_()
            total.addcmul_(pair[:, :width], pair[:, width:])
        return total

    @staticmethod
    def backward(ctx: Any, grad: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, None]:
        neighbour, centre, idx = ctx.saved_tensors
        if ctx.kernels and _kernels_take(grad):
            d_nb, d_ce = _train_kernels.aggregate_backward(_np(neighbour), _np(centre), _np(idx), _np(grad))
            return torch.from_numpy(d_nb), torch.from_numpy(d_ce), None
        width = grad.shape[1]
        grad = grad.contiguous()
        d_neighbour = torch.zeros_like(neighbour)
        d_pre = torch.zeros_like(centre)  # Σ_j of the pre-activation gradients (the centre's, negated)
        d = torch.empty_like(centre)
        for j in range(idx.shape[0]):
            pair = neighbour.index_select(0, idx[j]).sub_(centre).relu_()
            # d(e·w)/de = w, d(e·w)/dw = e; ReLU passes where its output is > 0 (where it is 0 the
            # product's other factor may be > 0, so the mask is needed). The mask as a float
            # (sign of the ReLU's output: 0 or 1): multiplying by a bool tensor is ~10× slower.
            torch.mul(pair[:, width:], grad, out=d[:, :width])
            torch.mul(pair[:, :width], grad, out=d[:, width:])
            d.mul_(pair.sign_())
            d_pre.add_(d)
            d_neighbour.index_add_(0, idx[j], d)
        return d_neighbour, d_pre.neg_(), None


class _DepthwiseWindow(torch.autograd.Function):
    """``Σ_j x[idx_j] · w[:, j]`` (``window_conv``'s depthwise loop; no bias)."""

    @staticmethod
    def forward(ctx: Any, x: torch.Tensor, weight: torch.Tensor, idx: torch.Tensor) -> torch.Tensor:
        ctx.save_for_backward(x, weight, idx)
        if _kernels_take(x, weight):
            return torch.from_numpy(_train_kernels.depthwise(_np(x), _np(weight), _np(idx)))
        out = x.index_select(0, idx[0]) * weight[:, 0]
        for j in range(1, weight.shape[1]):
            out.addcmul_(x.index_select(0, idx[j]), weight[:, j])
        return out

    @staticmethod
    def backward(ctx: Any, grad: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, None]:
        x, weight, idx = ctx.saved_tensors
        if _kernels_take(x, weight, grad):
            d_x, d_w = _train_kernels.depthwise_backward(_np(x), _np(weight), _np(idx), _np(grad))
            return torch.from_numpy(d_x), torch.from_numpy(d_w), None
        grad = grad.contiguous()
        d_x = torch.zeros_like(x)
        d_w = torch.empty_like(weight)
        for j in range(weight.shape[1]):
            d_w[:, j] = (grad * x.index_select(0, idx[j])).sum(0)
            d_x.index_add_(0, idx[j], grad * weight[:, j])
        return d_x, d_w, None


class _DenseWindow(torch.autograd.Function):
    """``Σ_j taps[idx_j, j]`` (``window_conv``'s dense form: tap j's output read at neighbour j)."""

    @staticmethod
    def forward(ctx: Any, taps: torch.Tensor, idx: torch.Tensor) -> torch.Tensor:
        ctx.save_for_backward(idx)
        ctx.rows = taps.shape[0]
        if _kernels_take(taps):
            return torch.from_numpy(_train_kernels.dense(_np(taps), _np(idx)))
        out = taps[:, 0].index_select(0, idx[0])
        for j in range(1, idx.shape[0]):
            out.add_(taps[:, j].index_select(0, idx[j]))
        return out

    @staticmethod
    def backward(ctx: Any, grad: torch.Tensor) -> tuple[torch.Tensor, None]:
        (idx,) = ctx.saved_tensors
        if _kernels_take(grad):
            return torch.from_numpy(_train_kernels.dense_backward(_np(idx), _np(grad), ctx.rows)), None
        grad = grad.contiguous()
        d_taps = grad.new_zeros(idx.shape[0], ctx.rows, grad.shape[1])
        for j in range(idx.shape[0]):
            d_taps[j].index_add_(0, idx[j], grad)
        return d_taps.transpose(0, 1), None


def rank_aggregate(neighbour: torch.Tensor, centre: torch.Tensor, idx: torch.Tensor) -> torch.Tensor:
    """Shapes: neighbour, centre (B, N, 2W), idx (B, N, k) → (B, N, W)."""
    b, n, c = neighbour.shape
    out = _RankAggregate.apply(neighbour.reshape(b * n, c), centre.reshape(b * n, c).contiguous(),
                               flat_index(idx, n))
    return out.reshape(b, n, c // 2)


def depthwise_window(x: torch.Tensor, weight: torch.Tensor, idx: torch.Tensor) -> torch.Tensor:
    """Shapes: x (B, N, C), weight (C, K), idx (B, N, k ≥ K) → (B, N, C)."""
    b, n, c = x.shape
    kk = weight.shape[1]
    out = _DepthwiseWindow.apply(x.reshape(b * n, c), weight, flat_index(idx[..., :kk], n))
    return out.reshape(b, n, c)


def dense_window(taps: torch.Tensor, idx: torch.Tensor, kk: int) -> torch.Tensor:
    """Shapes: taps (B, N, K·C_out) (point-major, then tap), idx (B, N, k ≥ K) → (B, N, C_out)."""
    b, n, kc = taps.shape
    out = _DenseWindow.apply(taps.reshape(b * n, kk, kc // kk), flat_index(idx[..., :kk], n))
    return out.reshape(b, n, kc // kk)
