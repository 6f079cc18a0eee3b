"""Building blocks of RobotNet (seed 000 §3.1): the neighbourhood-window 1D convolution, the
attention module (C_attention + S_attention, eqs. 1–4), the DP module and the local feature module.

See :mod:`lidarinspect.models.networks.robotnet` for the network and for every choice made where
the paper is silent. All convolutions keep ``nn.Conv1d`` / ``nn.Conv2d`` modules, so their
parameters and MACs are exactly those of the paper's layer descriptions.

Shapes: B batches, N points, k neighbours, C channels, channels last throughout (as
:mod:`lidarinspect.models.ops`): per-point features (B, N, C), per-pair features (B, N, k, C);
``idx`` is the (B, N, k) kNN index, nearest first, the point itself first. The convolutions are
stored as ``nn.Conv1d`` / ``nn.Conv2d`` (their weights, parameter counts and MACs are the
paper's), and evaluated on channels-last tensors as the equal matrix products (``pointwise``,
``window_conv``): no layout copies, and ~3× faster on CPU than ``conv1d`` on B·N tiny windows.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from contextvars import ContextVar

import torch
import torch.nn.functional as F
from torch import nn

from .. import _fused
from .._train_kernels import plain_eager as _plain_eager
from .._train_kernels import torch_loops
from ..ops import gather
from ..segments import Segments
from ._rank_grad import dense_window, depthwise_window, rank_aggregate

__all__ = ["rank_loops", "autograd_loops", "rank_major", "pointwise", "window_conv", "pair_difference", "CAttention", "SAttention", "Attention", "DPModule", "LocalFeature", "Block"]


_RANK_LOOPS = ContextVar("rank_loops", default=False)


@contextmanager
def rank_loops() -> Iterator[None]:
    """Keep the per-rank loops while ``torch.export`` traces (for TorchInductor, which fuses the
    unrolled chain into one loop nest; see :func:`_graph_export`)."""
    token = _RANK_LOOPS.set(True)
    try:
        yield
    finally:
        _RANK_LOOPS.reset(token)


def _graph_export() -> bool:
    """Whether ``torch.export`` is tracing for TVM. The per-rank loops that keep eager PyTorch in
    cache unroll there into chains of k gathers that TVM fuses into one huge kernel MetaSchedule
    cannot tune; traced, the ranks are gathered at once and summed (same function, the sum in
    another order). Inside :func:`rank_loops` (AOTInductor) the loops stay."""
    return torch.compiler.is_exporting() and not _RANK_LOOPS.get()


_AUTOGRAD_LOOPS = ContextVar("autograd_loops", default=False)


@contextmanager
def autograd_loops() -> Iterator[None]:
    """Let autograd record the per-rank loops step by step, as before the written-out backward
    passes of :mod:`._rank_grad` (for comparisons: ``benchmarks/train_step_bench.py``, tests); the
    per-sample max pooling then runs as PyTorch's too (:func:`.._train_kernels.torch_loops`)."""
    token = _AUTOGRAD_LOOPS.set(True)
    try:
        with torch_loops():
            yield
    finally:
        _AUTOGRAD_LOOPS.reset(token)


def _recording(*tensors: torch.Tensor) -> bool:
    """Plain eager with autograd recording for one of ``tensors`` (training): the per-rank loops
    then run as :mod:`._rank_grad`'s functions, whose backward is written out (same forward)."""
    return (torch.is_grad_enabled() and _plain_eager() and not _AUTOGRAD_LOOPS.get()
            and any(t.requires_grad for t in tensors))


def rank_major(idx: torch.Tensor) -> torch.Tensor:
    """The kNN index with the rank first, contiguous: ``rank_major(idx)[j]`` is every point's
    j-th neighbour without a copy (``idx[..., j]`` is strided, and a gather through it copies it
    first: one copy per rank and layer). Shapes: (B, N, k) → (k, B, N)."""
    return idx.permute(2, 0, 1).contiguous()  # (not movedim(-1, 0): ONNX gets a perm of -1)


def pointwise(conv: nn.Conv1d | nn.Conv2d, x: torch.Tensor) -> torch.Tensor:
    """A kernel-1 convolution applied to channels-last ``x``: (..., C_in) → (..., C_out)."""
    return F.linear(x, conv.weight.reshape(conv.out_channels, -1), conv.bias)


def window_conv(conv: nn.Conv1d, x: torch.Tensor, idx: torch.Tensor) -> torch.Tensor:
    """Apply a kernel-K ``conv`` to each point's window of its K nearest points (itself first).

    The window is the distance-ordered sequence point, 1st neighbour, …, (K-1)th neighbour, so the
    convolution slides along an order the point set defines, not along the storage order of the
    points (which a point set does not have). One output per point, no padding. A dense
    convolution applies each kernel tap to every point and sums tap j's result at neighbour j; a
    depthwise one is the window times the (K, C) kernel, summed over K.

    Shapes: x (B, N, C), idx (B, N, k ≥ K) → (B, N, C_out).
    """
    kk, c_out = conv.kernel_size[0], conv.out_channels
    if conv.groups == 1:
        # Σ_j W_j·x_{nbr_j} = Σ_j (W_j·x)_{nbr_j}: every point meets each of the K kernel taps once
        # (one (K·C_out, C) matrix product, the same MACs), then rank j's output is gathered from
        # neighbour j — C_out-wide rows instead of the (B, N, K, C) window
        b, n, c = x.shape
        taps = F.linear(x, conv.weight.permute(2, 0, 1).reshape(kk * c_out, c))  # (B, N, K·C_out)
        rows = taps.reshape(b * n * kk, c_out)
        offsets = (torch.arange(b, device=idx.device, dtype=idx.dtype) * n).reshape(b, 1, 1)
        tap = torch.arange(kk, device=idx.device, dtype=idx.dtype)
        pick = (idx[..., :kk] + offsets) * kk + tap  # row of (neighbour j, tap j), (B, N, K)
        if _graph_export():  # one gather and one sum: a compact reduction for graph compilers
            out = rows.index_select(0, pick.reshape(-1)).reshape(b, n, kk, c_out).sum(2)
            return out + conv.bias if conv.bias is not None else out
        if _recording(taps):  # training: the same sum, its backward written out (no index sort)
            out = dense_window(taps, idx, kk)
            return out + conv.bias if conv.bias is not None else out
        if _plain_eager():  # the gather-and-sum in one kernel, no (B·N, C_out) temporary per tap
            out = F.embedding_bag(pick.reshape(b * n, kk), rows, mode="sum").reshape(b, n, c_out)
            return out + conv.bias if conv.bias is not None else out
        out = rows.index_select(0, pick[..., 0].reshape(-1))
        for j in range(1, kk):
            out = out + rows.index_select(0, pick[..., j].reshape(-1))
        out = out.reshape(b, n, c_out)
        return out + conv.bias if conv.bias is not None else out
    if conv.groups != conv.in_channels:
        raise ValueError("window_conv supports dense or depthwise (groups = in_channels) convolutions")
    if c_out != conv.in_channels:
        # depth multiplier m: output channel c·m + j reads input channel c; repeating the input
        # channels makes it a multiplier-1 depthwise convolution (same weights, same MACs, and
        # much faster on CPU than PyTorch's grouped kernel with a multiplier)
        b, n, c = x.shape
        m = c_out // c
        x = x.unsqueeze(-1).expand(b, n, c, m).reshape(b, n, c * m)  # repeat_interleave
    if _graph_export():
        out = (gather(x, idx[..., :kk]) * conv.weight[:, 0, :].t()).sum(2)
        return out + conv.bias if conv.bias is not None else out
    if _recording(x, conv.weight):
        out = depthwise_window(x, conv.weight[:, 0, :], idx)
        return out + conv.bias if conv.bias is not None else out
    if _plain_eager() and _fused.active(x):  # one fused loop (bit-identical to the one below)
        out = _fused.depthwise_window(x, idx, conv.weight[:, 0, :])
        return out + conv.bias if conv.bias is not None else out
    ranks = rank_major(idx[..., :kk])
    out = gather(x, ranks[0]) * conv.weight[:, 0, 0]  # Σ_j w[c, j] · x[nbr_j, c]
    for j in range(1, kk):
        out.addcmul_(gather(x, ranks[j]), conv.weight[:, 0, j])
    return out + conv.bias if conv.bias is not None else out


class CAttention(nn.Module):
    """Channel attention, eq. (1): ``σ(C1(C0(P_avg(x))) + C1(C0(P_max(x))))``, pooling over points.

    C0 (C → C/16) and C1 (C/16 → C) are bias-free kernel-1 convolutions shared by both branches,
    with a ReLU after C0 as in CBAM (Woo et al. [31], whose equation eq. (1) copies and which also
    leaves that ReLU out of the formula). At C = 64: 64·4 + 4·64 = 512 parameters.

    Shapes: x (B, N, C) → weights (B, 1, C).
    """

    def __init__(self, channels: int, reduction: int = 16) -> None:
        super().__init__()
        hidden = max(1, channels // reduction)
        self.c0 = nn.Conv1d(channels, hidden, 1, bias=False)
        self.c1 = nn.Conv1d(hidden, channels, 1, bias=False)

    def forward(self, x: torch.Tensor, segments: Segments | None = None) -> torch.Tensor:
        """``segments``: x is a row of several samples' distinct points (see :mod:`..segments`);
        each sample is pooled on its own and the weights are spread to its points (1, M, C)."""
        if segments is None:
            avg, mx = x.mean(1, keepdim=True), x.max(1, keepdim=True).values
        else:
            avg, mx = segments.mean(x), segments.max(x)
        branch = [pointwise(self.c1, F.relu(pointwise(self.c0, p))) for p in (avg, mx)]
        weights = torch.sigmoid(branch[0] + branch[1])
        return weights if segments is None else segments.spread(weights)


class SAttention(nn.Module):
    """Spatial attention, eq. (2): ``σ(C([P_max(x); P_mean(x)]))``, pooling over channels.

    C is one bias-free 1D convolution of kernel 7 from 2 channels to 1: 2·7 = 14 parameters. It
    runs over each point's window of its 7 nearest points (see :func:`window_conv`).

    Shapes: x (B, N, C), idx (B, N, k ≥ 7) → weights (B, N, 1).
    """

    def __init__(self, kernel_size: int = 7) -> None:
        super().__init__()
        self.conv = nn.Conv1d(2, 1, kernel_size, bias=False)

    def forward(self, x: torch.Tensor, idx: torch.Tensor) -> torch.Tensor:
        pooled = torch.cat([x.max(-1, keepdim=True).values, x.mean(-1, keepdim=True)], -1)
        return torch.sigmoid(window_conv(self.conv, pooled, idx))


class Attention(nn.Module):
    """The attention module of Fig. 3: C_attention then S_attention, eqs. (3)–(4).

    ``Input2 = Output1 × Input1`` and ``Output3 = Output2 × Input2``. Shapes: (B, N, C) → (B, N, C).
    """

    def __init__(self, channels: int) -> None:
        super().__init__()
        self.c_attention = CAttention(channels)
        self.s_attention = SAttention()

    def forward(self, x: torch.Tensor, idx: torch.Tensor, segments: Segments | None = None) -> torch.Tensor:
        x = self.c_attention(x, segments) * x
        return self.s_attention(x, idx) * x


class DPModule(nn.Module):
    """Depthwise (kernel 3, grouped) then pointwise (kernel 5, dense) 1D convolution, each + ReLU.

    ``depth`` is the depthwise layer's number of kernels (a multiple of ``in_channels``: groups =
    ``in_channels``); ``out_channels`` the pointwise layer's. Both kernels run over the point's
    window of nearest points (:func:`window_conv`). Shapes: x (B, N, C_in), idx → (B, N, C_out).
    """

    def __init__(self, in_channels: int, depth: int, out_channels: int) -> None:
        super().__init__()
        self.depthwise = nn.Conv1d(in_channels, depth, 3, groups=in_channels)
        self.pointwise = nn.Conv1d(depth, out_channels, 5)

    def forward(self, x: torch.Tensor, idx: torch.Tensor) -> torch.Tensor:
        x = F.relu(window_conv(self.depthwise, x, idx))
        return F.relu(window_conv(self.pointwise, x, idx))


def pair_difference(per_point: torch.Tensor, idx: torch.Tensor) -> torch.Tensor:
    """``per_point[j] − per_point[i]`` for every (centre i, neighbour j) pair.

    A kernel-1 convolution W of a coordinate difference is linear, so ``W·(x_j − x_i) =
    (W·x)_j − (W·x)_i``: project each point once, then gather and subtract, instead of projecting
    the N·k differences. Shapes: per_point (B, N, C), idx (B, N, k) → (B, N, k, C).
    """
    return gather(per_point, idx) - per_point.unsqueeze(2)


class LocalFeature(nn.Module):
    """The local feature module: weights from coordinate differences, summed over neighbours.

    A kernel-1 1D convolution (+ ReLU) turns each coordinate difference (3) into a "new coordinate
    difference" of ``channels`` values; it multiplies the neighbour's features channel by channel;
    the products are summed over the k neighbours and concatenated with the centre's own features.
    The convolution of the differences is evaluated per point (:func:`pair_difference`).

    Shapes: h (B, N, k, C), xyz (B, N, 3), idx (B, N, k), centre (B, N, C_c) → (B, N, C + C_c).
    """

    def __init__(self, channels: int) -> None:
        super().__init__()
        self.delta_conv = nn.Conv1d(3, channels, 1)

    def weights(self, xyz: torch.Tensor, idx: torch.Tensor) -> torch.Tensor:
        """ReLU(delta_conv(x_j − x_i)). Shapes: → (B, N, k, C)."""
        w = self.delta_conv.weight.reshape(self.delta_conv.out_channels, 3)
        return F.relu(pair_difference(F.linear(xyz, w), idx) + self.delta_conv.bias)

    def weights_direct(self, delta: torch.Tensor) -> torch.Tensor:
        """The same as :meth:`weights`, computed literally on the differences (B, N, k, 3)."""
        return F.relu(pointwise(self.delta_conv, delta))

    def forward(self, h: torch.Tensor, xyz: torch.Tensor, idx: torch.Tensor, centre: torch.Tensor) -> torch.Tensor:
        return torch.cat([(self.weights(xyz, idx) * h).sum(2), centre], -1)


class Block(nn.Module):
    """Block1/2/3: 2D convolution → local feature module → 1D convolution (or DP module).

    Layer 1 is a kernel-1 2D convolution (+ ReLU) over each (centre, neighbour) pair of
    ``[coordinate difference; neighbour's features]``. Layer 3 is a kernel-1 1D convolution (+ ReLU)
    (Block1, Block3) or, with ``dp=True``, a DP module whose depthwise depth is the width of its input
    (``width + in_channels`` = 128 for Block2). Shapes: feats (B, N, C_in), xyz (B, N, 3),
    idx (B, N, k) → (B, N, width).

    The 2D convolution is evaluated in factored form: for a kernel-1 convolution W = [W_Δ | W_f],
    ``W·[x_j − x_i; f_j] + b = (W_Δ·x + W_f·f)_j − (W_Δ·x)_i + b``, so both parts run once per
    point and are gathered for the neighbours (as in EdgeConv implementations). The result is the
    same (up to float rounding: :meth:`edge_features_direct` is the literal form); the cost drops
    from N·k·(3 + C_in)·64 to N·(3 + C_in)·64 multiply-accumulates.
    """

    def __init__(self, in_channels: int, width: int = 64, dp: bool = False) -> None:
        super().__init__()
        self.edge_conv = nn.Conv2d(3 + in_channels, width, 1)
        self.local = LocalFeature(width)
        mixed = width + in_channels
        self.third: nn.Module = DPModule(mixed, mixed, width) if dp else nn.Conv1d(mixed, width, 1)
        self.dp = dp

    def edge_features(self, feats: torch.Tensor, xyz: torch.Tensor, idx: torch.Tensor) -> torch.Tensor:
        """ReLU(2D convolution of [x_j − x_i; f_j]), factored. Shapes: → (B, N, k, width)."""
        w = self.edge_conv.weight.reshape(self.edge_conv.out_channels, -1)
        moved = F.linear(xyz, w[:, :3])  # (B, N, width): W_Δ·x
        neighbour = F.linear(feats, w[:, 3:], self.edge_conv.bias) + moved  # W_Δ·x + W_f·f + b
        return F.relu(gather(neighbour, idx) - moved.unsqueeze(2))

    def edge_features_direct(self, feats: torch.Tensor, xyz: torch.Tensor, idx: torch.Tensor) -> torch.Tensor:
        """The same as :meth:`edge_features`, computed literally on the gathered pairs."""
        delta = gather(xyz, idx) - xyz.unsqueeze(2)
        return F.relu(pointwise(self.edge_conv, torch.cat([delta, gather(feats, idx)], -1)))

    def aggregate(self, feats: torch.Tensor, xyz: torch.Tensor, idx: torch.Tensor) -> torch.Tensor:
        """The local feature module's output, ``[Σ_j w_ij · h_ij; f_i]``, one neighbour rank at a time.

        Equal to ``self.local(self.edge_features(...), xyz, idx, feats)``, but it never holds the
        (B, N, k, width) pair tensors: each rank j adds ``ReLU(edge_j) · ReLU(weight_j)``, computed
        from (B, N, width) per-point projections that stay in cache (~2× faster on CPU, and the
        peak memory of a forward drops by the two pair tensors). Shapes: → (B, N, width + C_in).
        """
        width = self.edge_conv.out_channels
        we = self.edge_conv.weight.reshape(width, -1)
        wd = self.local.delta_conv.weight.reshape(width, 3)
        moved = F.linear(xyz, torch.cat([we[:, :3], wd]))  # [W_Δ·x; W_d·x], (B, N, 2·width)
        # neighbour side [W_Δ·x + W_f·f + b; W_d·x], centre side [W_Δ·x; W_d·x − b_d]: then
        # ReLU(neighbour_j − centre_i) is [edge feature; weight] of the pair (i, j)
        neighbour = moved + F.pad(F.linear(feats, we[:, 3:], self.edge_conv.bias), (0, width))
        centre = moved - F.pad(self.local.delta_conv.bias, (width, 0))
        if _graph_export():  # all ranks at once: one fused reduction in TVM (see _graph_export)
            pair = (gather(neighbour, idx) - centre.unsqueeze(2)).relu()  # (B, N, k, 2·width)
            return torch.cat([(pair[..., :width] * pair[..., width:]).sum(2), feats], -1)
        if _recording(neighbour, centre):  # training: the same loop, its backward written out
            return torch.cat([rank_aggregate(neighbour, centre, idx), feats], -1)
        if _plain_eager() and _fused.active(neighbour, centre):  # the loop below as one fused loop
            return torch.cat([_fused.rank_aggregate(neighbour, centre, idx), feats], -1)
        total = torch.zeros_like(moved[..., :width])
        ranks = rank_major(idx)
        for j in range(idx.shape[-1]):
            pair = gather(neighbour, ranks[j]).sub_(centre).relu_()  # (B, N, 2·width)
            total = total.addcmul_(pair[..., :width], pair[..., width:])
        return torch.cat([total, feats], -1)

    def forward(self, feats: torch.Tensor, xyz: torch.Tensor, idx: torch.Tensor) -> torch.Tensor:
        mixed = self.aggregate(feats, xyz, idx)
        if self.dp:
            return self.third(mixed, idx)
        return F.relu(pointwise(self.third, mixed))
