"""Samples laid end to end in one row, each point standing for one or more copies of itself.

A batch of B samples of N points, where a sample repeats some of its points (cover sampling tops
a short window up with copies of its own points), costs B·N point evaluations although only M
distinct points exist. A network whose only operations across points are gathers through the
kNN index and pooling over each sample can run on the M distinct points instead: the gathers
need the index mapped to the distinct points, the pooling needs to know which sample each point
belongs to and how many copies it stands for. :class:`Segments` carries that, and
:func:`forward_distinct` drives it; the result equals the padded forward up to float rounding
(the order of a mean's sum), because identical inputs give identical outputs.

Shapes: M distinct points of S samples; row tensors (1, M, C); ``seg`` (M,) int64 sample of each
point; ``weight`` (M,) copies per point.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

from . import _train_kernels
from ._distinct import distinct_slots, expand_copies

__all__ = ["Segments", "Search", "distinct_rows", "distinct_neighbours", "forward_distinct", "grid_search", "search_for"]

#: a kNN search over samples laid end to end: (xyz (M, 3) float32, bounds (S + 1,), k) → (M, k) int64
#: row indices, each sample's rows among its own points (e.g. :func:`.host_knn.kdtree_rows`)
Search = Callable[[np.ndarray, np.ndarray, int], np.ndarray]


@dataclass(frozen=True)
class Segments:
    """Sample membership and multiplicity of the points of one row (see the module docstring)."""

    seg: torch.Tensor  # (M,) int64, non-decreasing: samples lie end to end
    weight: torch.Tensor  # (M, 1) float32 copies each point stands for
    total: torch.Tensor  # (S, 1) float32 points per sample, copies counted
    count: int  # S
    bounds: np.ndarray | None = None  # (S + 1,) int64 where each sample starts in the row (from ``seg``)

    @classmethod
    def from_arrays(cls, seg: np.ndarray, weight: np.ndarray, count: int, device: Any = "cpu") -> Segments:
        seg = np.ascontiguousarray(seg, dtype=np.int64)
        weight = np.ascontiguousarray(weight, dtype=np.float32).reshape(-1)
        total = np.bincount(seg, weights=weight, minlength=count).astype(np.float32)  # (copy counts: exact)
        return cls(torch.as_tensor(seg, device=device), torch.as_tensor(weight, device=device).reshape(-1, 1),
                   torch.as_tensor(total, device=device).reshape(-1, 1), int(count),
                   np.searchsorted(seg, np.arange(count + 1)).astype(np.int64))

    def mean(self, x: torch.Tensor) -> torch.Tensor:
        """Per-sample mean over its points, copies counted. Shapes: (1, M, C) → (1, S, C).

        Compiled or exported, the sums are one (S, M) × (M, C) product with the copy counts:
        a compiled scatter-add adds in whatever order its threads meet the rows, which made the
        output depend on the calls before it (~1e-6); a product sums in a fixed order."""
        rows = x[0]
        if torch.compiler.is_compiling() or torch.compiler.is_exporting():
            samples = torch.arange(self.count, device=rows.device).unsqueeze(1)
            member = (self.seg.unsqueeze(0) == samples).to(rows.dtype) * self.weight.reshape(1, -1)  # (S, M)
            return (member @ rows / self.total).unsqueeze(0)
        out = torch.zeros(self.count, rows.shape[1], dtype=rows.dtype, device=rows.device)
        return (out.index_add_(0, self.seg, rows * self.weight) / self.total).unsqueeze(0)

    def max(self, x: torch.Tensor) -> torch.Tensor:
        """Per-sample maximum over its points. Shapes: (1, M, C) → (1, S, C).

        Training on CPU (autograd recording, plain eager), one pass over the rows and a backward
        that shares each maximum's gradient among its ties as ``scatter_reduce``'s does
        (:func:`._train_kernels.segment_max`; its generic backward cost ~1 ms a pooling)."""
        rows = x[0]
        if (rows.requires_grad and torch.is_grad_enabled() and _train_kernels.plain_eager() and _train_kernels.takes(rows)):
            bounds = self.bounds if self.bounds is not None else \
                np.searchsorted(self.seg.cpu().numpy(), np.arange(self.count + 1)).astype(np.int64)
            return _SegmentMax.apply(rows, bounds).unsqueeze(0)
        # -inf, not torch.empty: scatter_reduce's backward splits the gradient among the elements
        # equal to the maximum, and with include_self=False it still compares ``out``'s initial
        # values, so uninitialised memory that happened to equal the maximum (often 0.0, a ReLU
        # output) took a share: training gradients changed from run to run
        out = torch.full((self.count, rows.shape[1]), float("-inf"), dtype=rows.dtype, device=rows.device)
        index = self.seg.unsqueeze(1).expand_as(rows)
        return out.scatter_reduce_(0, index, rows, "amax", include_self=False).unsqueeze(0)

    def spread(self, per_sample: torch.Tensor) -> torch.Tensor:
        """Each sample's value at each of its points. Shapes: (1, S, C) → (1, M, C)."""
        return per_sample[0].index_select(0, self.seg).unsqueeze(0)


class _SegmentMax(torch.autograd.Function):
    """:meth:`Segments.max` of the rows (M, C) between ``bounds`` (S + 1,) → (S, C)."""

    @staticmethod
    def forward(ctx: Any, rows: torch.Tensor, bounds: np.ndarray) -> torch.Tensor:
        out = torch.from_numpy(_train_kernels.segment_max(rows.detach().contiguous().numpy(), bounds))
        ctx.save_for_backward(rows, out)
        ctx.bounds = bounds
        return out

    @staticmethod
    def backward(ctx: Any, grad: torch.Tensor) -> tuple[torch.Tensor, None]:
        rows, out = ctx.saved_tensors
        d_x = _train_kernels.segment_max_backward(rows.detach().contiguous().numpy(), ctx.bounds,
                                                  out.detach().numpy(), grad.detach().contiguous().numpy())
        return torch.from_numpy(d_x), None


def distinct_rows(batch: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The distinct points of each sample of ``batch`` (B, N, C), as positions in the flattened
    (B·N) slots: ``first`` (M,) the first slot of each distinct point, increasing (samples in
    order, a sample's points in the order they first appear), and ``inverse`` (B·N,) the
    distinct point of every slot. Points are the same when all their channels are bitwise equal
    (hashed, :func:`._distinct.distinct_slots`)."""
    return distinct_slots(batch)


def grid_search(xyz: np.ndarray, bounds: np.ndarray, k: int) -> np.ndarray:
    """A :data:`Search`: the grid kNN (:func:`._grid_knn.grid_rows`, the rows of
    ``model.neighbours`` up to points at equal distances) over torch's threads."""
    from ._grid_knn import grid_rows

    return grid_rows(xyz, bounds, k, workers=torch.get_num_threads())


def search_for(points: torch.Tensor) -> Search | None:
    """The search :func:`forward_distinct` is best given for ``points``: the grid kNN on the CPU
    (a training step of 16 × 512 points: ~5 ms against ~24 ms for ``torch.topk``; a `/tmp`
    profile), the model's own search (None) elsewhere."""
    return grid_search if points.device.type == "cpu" else None


def distinct_neighbours(model: torch.nn.Module, xyz: torch.Tensor, weight: np.ndarray, bounds: np.ndarray,
                        search: Search | None = None) -> torch.Tensor:
    """The kNN rows the padded samples would give, found among each sample's distinct points.

    In a padded sample a point with w copies fills w consecutive ranks of every neighbour list
    (its copies lie at the same distance), so each row of ``model.neighbours`` on the distinct
    points, each neighbour repeated by its count and cut at k, is the padded row mapped to
    distinct points (up to the order of points at exactly equal distances). The search then
    runs over the distinct points only, not over every slot. ``search``: another search for the
    rows on the distinct points (default: ``model.neighbours`` on each sample).

    Shapes: xyz (1, M, 3) the distinct points of the samples end to end; weight (M,) copies of
    each; bounds (S + 1,) where each sample starts in the row → (M, k) indices into the row.
    """
    k = int(model.k)
    if search is not None:
        near = torch.from_numpy(search(xyz[0].detach().cpu().numpy(), bounds, k)).to(xyz.device)
    else:
        near = torch.cat([model.neighbours(xyz[:, lo:hi])[0] + lo  # (q, k) nearest distinct points, padded if q < k
                          for lo, hi in zip(bounds[:-1].tolist(), bounds[1:].tolist(), strict=True) if hi > lo])
    if near.device.type == "cpu":
        return torch.from_numpy(expand_copies(near.numpy(), np.asarray(weight)))
    w = torch.from_numpy(np.ascontiguousarray(weight, dtype=np.int64)).to(xyz.device)
    ends = w[near].cumsum(-1)  # ranks each neighbour fills in the padded row end here
    ranks = torch.arange(k, device=xyz.device).expand(len(near), k).contiguous()
    pos = torch.searchsorted(ends, ranks, right=True)
    return near.gather(1, pos.clamp_max_(k - 1))


def forward_distinct(model: torch.nn.Module, points: torch.Tensor,
                     network: Callable[[torch.Tensor, torch.Tensor, Segments], torch.Tensor] | None = None,
                     search: Search | None = None) -> torch.Tensor:
    """``model(points)`` evaluated once per distinct point of each sample.

    For a model with ``neighbours(xyz)`` and ``forward_with_neighbours(points, idx, segments)``
    (RobotNet); any other model runs ``model(points)`` as usual. The kNN rows are those of
    ``model.neighbours`` on the padded samples, searched among the distinct points only
    (:func:`distinct_neighbours`; a copy's row is its original's). Every batch takes this path,
    also one without copies (it costs what the padded forward costs there), so a sample's labels
    never depend on the samples it shares a batch with: where points lie at exactly equal
    distances (quantised coordinates), the two searches may order them differently.
    ``network(points, idx, segments)``: what runs the network on the row (default
    ``model.forward_with_neighbours``; a compiled form of it, :mod:`lidarinspect.deploy.aot_backend`).
    ``search``: the kNN search of :func:`distinct_neighbours` (default ``model.neighbours``).

    Shapes: points (B, N, C) → (B, N, K) log-probabilities.
    """
    if not getattr(model, "supports_segments", False) or points.dim() != 3:
        return model(points)
    b, n, c = points.shape
    host = points.detach().cpu().numpy()
    first, inverse = distinct_rows(host)
    sample = first // n
    weight = np.bincount(inverse, minlength=len(first))
    copies = len(first) < b * n  # (else ``first`` is every slot in order: nothing to gather or spread)
    flat = points.reshape(1, b * n, c)
    if copies:
        flat = flat[0, torch.from_numpy(first).to(points.device)].unsqueeze(0)
    row_idx = distinct_neighbours(model, flat[..., :3].contiguous(), weight, np.searchsorted(sample, np.arange(b + 1)),
                                  search)
    segments = Segments.from_arrays(sample, weight, b, device=points.device)
    out = (network or model.forward_with_neighbours)(flat, row_idx.unsqueeze(0), segments)
    if not copies:
        return out.reshape(b, n, -1)
    return out[0].index_select(0, torch.from_numpy(inverse).to(points.device)).reshape(b, n, -1)
