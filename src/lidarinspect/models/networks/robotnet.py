"""RobotNet: a lightweight kNN point network with DP modules and attention (seed 000 §3.1).

Reference: Tu et al., "LiDAR Point Cloud Recognition and Visualization with Deep Learning for
Overhead Contact Inspection", Sensors 2022 (seed 000), Figs. 2–3, eqs. (1)–(4).

Shapes: points (B, N, C_in), xyz in the first 3 channels → (B, N, num_classes) log-probabilities.
Works for any N ≥ 1 (for N < k the neighbour list is padded with the farthest neighbour found).

What the paper states, and how it is built here
-----------------------------------------------
* Feature model: kNN on xyz with k = 16 (as Lin et al. [13]); every point is a centre; the
  coordinate differences (neighbour − centre) and the point features feed Block1, Block2, Block3.
  One kNN per forward (:func:`lidarinspect.models.ops.knn`), reused by all three blocks.
* Block1, Block3: 2D convolution → local feature module → 1D convolution. Block2: 2D convolution →
  local feature module → DP module. Every 1D / 2D convolution in the blocks is followed by a ReLU.
* Local feature module: a 1D convolution turns the coordinate differences into new coordinate
  differences; these multiply the k neighbours' features; the products are summed over the
  neighbours and aggregated with the centre point's own features.
* DP module: depthwise 1D convolution, kernel 3, depth 128, grouped; pointwise 1D convolution,
  kernel 5, depth 64.
* Attention after each block (three modules): C_attention, eq. (1) (average and max pooling over
  the points, shared C0 with C/16 output channels and C1, sigmoid), then S_attention, eq. (2)
  (channel-wise max and mean, concatenated, one 1D convolution of kernel 7, sigmoid), applied as
  eqs. (3)–(4). The paper's counts, 512 parameters for C_attention and 14 for S_attention, fix the
  block width at 64 channels (64·4 + 4·64 = 512) and bias-free attention convolutions (2·7 = 14).
* Head: the three attended features are fused into a 1D convolution for a global feature; jump
  (skip) connections combine the point features of the three blocks with it; two DP modules; a 1D
  convolution down to the class count; transpose / reshape; log-softmax; reshape.

Choices where the paper is silent (and why)
-------------------------------------------
1. The kNN includes the point itself (``ops.knn``: it is its own nearest, at rank 0), so k = 16
   means the point and its 15 nearest others (as DGCNN-style kNN does). Its coordinate difference
   is 0, and it starts every kernel window of choice 5.
2. Block input / "point features": Block1's point features are the input channels (xyz and any
   extra channels); Block2's are Block1's attended output, Block3's Block2's. The 2D convolution
   (kernel 1) sees ``[coordinate difference (3); neighbour's features]`` on each of the N × k pairs;
   its output is "the features of the k neighbouring points" that the local feature module weights.
3. Local feature module: its 1D convolution (kernel 1, 3 → 64, + ReLU) maps each coordinate
   difference to 64 values, one per feature channel, so the multiplication is channel-wise; the
   aggregation with the centre's own features is a concatenation (Block1's centre has only the
   C_in input channels, so an addition would need an extra projection the paper does not list).
4. Block width 64 throughout (forced by the 512-parameter C_attention). Block2's aggregated
   features are therefore 64 + 64 = 128 channels, which is exactly the DP module's depthwise depth
   128: the depthwise layer is grouped with groups = 128 (depth multiplier 1), the pointwise layer
   128 → 64. The kernel-1 1D convolution of Block1 / Block3 maps the aggregate (64 + C_in, resp.
   128) to 64.
5. Kernels wider than 1 (DP: 3 and 5; S_attention: 7) slide over each point's distance-ordered
   window of its nearest points (itself, 1st, 2nd, … neighbour; see ``_robotnet_parts.window_conv``),
   not over the storage order of the points. The paper's reason for these kernels is to capture
   "different scales of detailed features", which a window of 3 / 5 / 7 nearest points is; a kernel
   sliding along the input order would mix unrelated points and make the output depend on how the
   points happen to be stored (a point set has no order). Parameters and MACs equal those of the
   same Conv1d sliding along N with "same" padding, so the paper's counts are unaffected, and the
   padding question does not arise (a window always holds K points).
6. ReLU after C0 in C_attention, as in CBAM [31] (eq. (1) is CBAM's equation, which omits it too);
   without it the two pooled branches would collapse into one linear map.
7. Global feature: the concatenation of the three attended features (3·64 = 192) → kernel-1 1D
   convolution to 64 + ReLU → max over the points (as PointNet / DGCNN) → repeated to every point.
8. Jump connections and head: the attended outputs of Block1, Block2 and Block3 (all 64 wide) are
   added (residual-style skips from every layer) and concatenated with the global feature, giving
   64 + 64 = 128 channels, the DP module's depthwise depth. So both head DP modules are the paper's
   DP module (depthwise kernel 3 depth 128, pointwise kernel 5 depth 64): the first with depth
   multiplier 1 (128 → 128 → 64), the second with multiplier 2 (64 → 128 → 64). Concatenating all
   four (256 channels) would break the stated depth 128 and cost 2× the pointwise MACs. Then a
   kernel-1 1D convolution 64 → num_classes (the logits: no ReLU).
9. Biases: every convolution has a bias except those of the attention modules (C0, C1 and the
   kernel-7 convolution; the paper's 512 / 14 counts exclude biases). No normalisation layers: the paper lists convolutions and ReLUs only;
   train and eval behave identically.
10. Initialisation: Kaiming-normal (fan-in, ReLU gain) for the convolutions, zero biases, which
    keeps activations of this normalisation-free stack at a stable scale.
11. Block's 2D convolution and the local feature module's 1D convolution of the coordinate
    differences are evaluated in factored form (``Block.aggregate``): a kernel-1 convolution is
    linear, so W·[x_j − x_i; f_j] = (W_Δ·x + W_f·f)_j − (W_Δ·x)_i, and both run once per point
    rather than once per (point, neighbour) pair; the k neighbour ranks are then summed one at a
    time, so the (B, N, k, 64) pair tensors are never held. Same function and parameters (the
    literal forms are kept and tested equal), ~3× faster on a 2-core CPU than the literal
    form; the modules are still an ``nn.Conv2d`` / ``nn.Conv1d``. The depthwise kernels of the
    DP modules run as per-rank products (not counted by FlopCounterMode: 0.35 M MACs at 300
    points).
12. Layout: every tensor is channels last ((B, N, C), (B, N, k, C)), the convention of
    ``models.ops``; the convolutions run as the equal matrix products on it (see
    ``_robotnet_parts``). The paper's final "transpose and reshape" (from the convolutions'
    (B, C, N) to (B·N, C) for the log-softmax and back) are then no-ops: log-softmax runs over the
    last axis of (B, N, C) directly (the legacy ONNX exporter also mis-exports the reshaped form).

Size with 8 classes and 3 input channels: 161,586 parameters, 47.6 M MACs at 1 × 300 points
(``lidarinspect.models.complexity``; 53.1 M before the coordinate differences were factored too).
Against the paper's claims (``benchmarks/complexity.py``): ≥ 83 % fewer parameters than every
baseline here (claim: ≥ 9.30 %), but only ~15 % fewer MACs than our ``pointnet2_ssg`` at 300
points (claim: ≥ 25 %). The three DP modules with the stated sizes
alone cost ~37 M MACs there (123 k per point), ~78 % of that budget; our PointNet++ scales its
sampled centres with N (N/4 …), whereas the reference samples 1024/256/64/16 whatever N is.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from ...core.errors import ParameterError
from ..ops import knn
from ..registry import register_model
from ..segments import Segments
from ._robotnet_parts import Attention, Block, DPModule, pointwise, rank_loops

__all__ = ["RobotNet", "robotnet", "rank_loops"]

_REFERENCE = "Tu et al., Sensors 2022: LiDAR recognition for overhead contact inspection (seed 000 §3.1)"


class RobotNet(nn.Module):
    """RobotNet segmentation network (see the module docstring for the layer list and choices).

    Shapes: points (B, N, C_in) float32, xyz first → (B, N, num_classes) log-probabilities.
    """

    #: :meth:`forward_with_neighbours` takes ``segments`` (see :mod:`lidarinspect.models.segments`)
    supports_segments = True

    def __init__(self, num_classes: int = 8, in_channels: int = 3, k: int = 16) -> None:
        super().__init__()
        if not isinstance(k, int) or k < 7:
            raise ParameterError(f"k must be an integer >= 7 (S_attention's kernel spans 7 points), got {k!r}")
        self.k = k
        self.num_classes = num_classes
        width = 64
        self.block1 = Block(in_channels, width)
        self.block2 = Block(width, width, dp=True)
        self.block3 = Block(width, width)
        self.attention1 = Attention(width)
        self.attention2 = Attention(width)
        self.attention3 = Attention(width)
        self.global_conv = nn.Conv1d(3 * width, width, 1)
        self.dp1 = DPModule(2 * width, 128, 64)  # depthwise 128 (multiplier 1), pointwise 64
        self.dp2 = DPModule(width, 128, 64)  # depthwise 128 (multiplier 2), pointwise 64
        self.classifier = nn.Conv1d(64, num_classes, 1)
        self._init_weights()

    def _init_weights(self) -> None:
        for m in self.modules():
            if isinstance(m, nn.Conv1d | nn.Conv2d):
                nn.init.kaiming_normal_(m.weight, nonlinearity="relu")
                if m.bias is not None:
                    nn.init.zeros_(m.bias)

    def neighbours(self, xyz: torch.Tensor, query: torch.Tensor | None = None) -> torch.Tensor:
        """kNN index (B, N, k), nearest first, the point itself first; padded when N < k.
        ``query`` (B, Q, 3): only the neighbours (among ``xyz``) of these points of ``xyz``, (B, Q, k);
        each row is the row :meth:`neighbours` gives that point (tested)."""
        n = xyz.shape[1]
        kk = min(self.k, n)
        idx = knn(xyz if query is None else query, xyz, kk)
        if kk < self.k:
            idx = torch.cat([idx, idx[..., -1:].expand(-1, -1, self.k - kk)], -1)
        return idx

    def forward(self, points: torch.Tensor) -> torch.Tensor:
        return self.forward_with_neighbours(points, self.neighbours(points[..., :3].contiguous()))

    def forward_with_neighbours(self, points: torch.Tensor, idx: torch.Tensor,
                                segments: Segments | None = None) -> torch.Tensor:
        """The network given the kNN index ``idx`` (B, N, k) of :meth:`neighbours` (compilers
        that run the neighbour search elsewhere use this). With ``segments``, ``points`` (1, M, C)
        is a row of several samples' distinct points and ``idx`` (1, M, k) indexes that row: the
        pooling over points then runs per sample, copies counted (:func:`..segments.forward_distinct`)."""
        xyz = points[..., :3].contiguous()
        a1 = self.attention1(self.block1(points, xyz, idx), idx, segments)  # (B, N, 64)
        a2 = self.attention2(self.block2(a1, xyz, idx), idx, segments)
        a3 = self.attention3(self.block3(a2, xyz, idx), idx, segments)

        fused = torch.cat([a1, a2, a3], -1)  # (B, N, 192)
        per_point = F.relu(pointwise(self.global_conv, fused))
        if segments is None:
            glob = per_point.max(1, keepdim=True).values  # (B, 1, 64)
        else:
            glob = segments.spread(segments.max(per_point))  # (1, M, 64): each sample's own
        jump = a1 + a2 + a3  # jump connections: point features of the three blocks (B, N, 64)
        x = torch.cat([glob.expand_as(jump), jump], -1)  # (B, N, 128)
        x = self.dp2(self.dp1(x, idx), idx)
        logits = pointwise(self.classifier, x)  # (B, N, classes): channels last, no transpose
        return F.log_softmax(logits, dim=-1)


@register_model("robotnet", "RobotNet: kNN (k=16) blocks with DP modules and channel/spatial attention", _REFERENCE)
def robotnet(num_classes: int = 8, in_channels: int = 3, k: int = 16) -> RobotNet:
    """RobotNet (seed 000 §3.1), k nearest neighbours per point (the point included)."""
    return RobotNet(num_classes=num_classes, in_channels=in_channels, k=k)
