"""Pure-PyTorch point operations (kNN, gather, farthest point sampling, ball query,
3-NN interpolation), written with plain tensor ops so that CPU, ONNX and TVM all work.

Shapes use B batches, N points, C channels; index tensors are int64.
"""

from __future__ import annotations

import torch

__all__ = ["square_distance", "knn", "gather", "farthest_point_sample", "ball_query", "three_nn_interpolate"]


def square_distance(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """Pairwise squared distances. Shapes: a (B, N, 3), b (B, M, 3) → (B, N, M).

    Both sets are first moved by the centroid of ``b`` (distances do not change): the expanded
    form |a|² − 2a·b + |b|² loses ~|a|²·2⁻²⁴ to cancellation in float32, so small coordinates keep
    near-equal neighbour distances apart (fewer kNN rank flips between backends).
    """
    centre = b.mean(1, keepdim=True)
    a, b = a - centre, b - centre
    d = -2.0 * torch.matmul(a, b.transpose(1, 2))
    d = d + (a * a).sum(-1, keepdim=True) + (b * b).sum(-1).unsqueeze(1)
    return d.clamp_min(0.0)


def knn(query: torch.Tensor, points: torch.Tensor, k: int) -> torch.Tensor:
    """Indices of the ``k`` nearest ``points`` of each query (the query itself included when present).

    Shapes: query (B, N, 3), points (B, M, 3) → (B, N, k).
    """
    d = square_distance(query, points)
    return torch.topk(d, k, dim=-1, largest=False, sorted=True).indices


def gather(values: torch.Tensor, idx: torch.Tensor) -> torch.Tensor:
    """Rows of ``values`` picked by ``idx``. Shapes: values (B, M, C), idx (B, *S) → (B, *S, C).

    One ``index_select`` on the flattened (B·M, C) rows (batch offsets added to the index):
    ~5× faster on CPU than ``torch.gather`` with an expanded index, and a plain Gather in ONNX.
    """
    b, m, c = values.shape
    if b == 1 and not torch.jit.is_tracing():  # one row (a single sample, or models.segments): no offsets
        return values[0].index_select(0, idx.reshape(-1)).reshape(*idx.shape, c)
    offsets = (torch.arange(b, device=idx.device, dtype=idx.dtype) * m).reshape(b, *([1] * (idx.dim() - 1)))
    rows = values.reshape(b * m, c).index_select(0, (idx + offsets).reshape(-1))
    return rows.reshape(*idx.shape, c)


def farthest_point_sample(xyz: torch.Tensor, m: int) -> torch.Tensor:
    """Indices of ``m`` farthest-point samples, starting from point 0 (deterministic).

    Shapes: xyz (B, N, 3) → (B, m). The loop runs over the m samples, not the points.
    """
    b, n, _ = xyz.shape
    idx = torch.zeros(b, m, dtype=torch.long, device=xyz.device)
    dist = torch.full((b, n), float("inf"), device=xyz.device, dtype=xyz.dtype)
    farthest = torch.zeros(b, dtype=torch.long, device=xyz.device)
    batch = torch.arange(b, device=xyz.device)
    for i in range(m):
        idx[:, i] = farthest
        centre = xyz[batch, farthest].unsqueeze(1)
        dist = torch.minimum(dist, ((xyz - centre) ** 2).sum(-1))
        farthest = torch.argmax(dist, dim=-1)
    return idx


def ball_query(radius: float, k: int, points: torch.Tensor, centres: torch.Tensor) -> torch.Tensor:
    """Up to ``k`` neighbours within ``radius`` of each centre (the nearest ones), padded with the nearest.

    Shapes: points (B, N, 3), centres (B, M, 3) → (B, M, k). Every centre has at least
    its nearest point, so no index is ever invalid.
    """
    d = square_distance(centres, points)
    k = min(k, points.shape[1])
    near = torch.topk(d, k, dim=-1, largest=False, sorted=True)
    inside = near.values <= radius * radius
    first = near.indices[..., :1].expand_as(near.indices)
    return torch.where(inside, near.indices, first)


def three_nn_interpolate(xyz_to: torch.Tensor, xyz_from: torch.Tensor, feats_from: torch.Tensor) -> torch.Tensor:
    """Inverse-distance weighted interpolation from the 3 nearest source points.

    Shapes: xyz_to (B, N, 3), xyz_from (B, M, 3), feats_from (B, M, C) → (B, N, C).
    """
    k = min(3, xyz_from.shape[1])
    d = square_distance(xyz_to, xyz_from)
    near = torch.topk(d, k, dim=-1, largest=False, sorted=True)
    w = 1.0 / (near.values + 1e-8)
    w = w / w.sum(-1, keepdim=True)
    return (gather(feats_from, near.indices) * w.unsqueeze(-1)).sum(2)
