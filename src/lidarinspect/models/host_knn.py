"""The kNN rows of :meth:`RobotNet.neighbours`, found on the host with a KD-tree (SciPy).

``torch.topk`` over each sample's N × N distances is the single largest kernel of RobotNet's
inference on a CPU (~20 % of a ``segment`` batch, ~40 % of a forward at 1 × 1000 points). A
KD-tree per sample finds the same rows in less time, the more so the more points a sample holds
and the fewer threads torch has (``benchmarks/knn_bench.py``).
The distances are exact (float64 from the float32 coordinates, where ``ops.knn`` uses float32 and
the expanded form); points at exactly equal distances, common with the quantised coordinates of
LAS files, come lower index first (``topk`` leaves their order unspecified). Each sample is
searched on its own, so a sample's rows never depend on the samples beside it.

Shapes: xyz (M, 3) float32, the samples' points end to end; bounds (S + 1,) where each sample
starts → (M, k) int64 row indices into ``xyz``, nearest first (the point itself first), padded
with the farthest found when a sample has fewer than k points.
"""

from __future__ import annotations

import numpy as np

__all__ = ["kdtree_rows"]


def kdtree_rows(xyz: np.ndarray, bounds: np.ndarray, k: int, workers: int = 1) -> np.ndarray:
    """Each point's ``k`` nearest points of its own sample (see the module docstring);
    ``workers``: threads of each sample's query (SciPy's: -1 for every core)."""
    from scipy.spatial import cKDTree

    xyz = np.asarray(xyz)
    if xyz.ndim != 2 or xyz.shape[1] != 3:
        raise ValueError(f"xyz must be (M, 3), got shape {xyz.shape}")
    out = np.empty((len(xyz), k), dtype=np.int64)
    for lo, hi in zip(np.asarray(bounds[:-1]).tolist(), np.asarray(bounds[1:]).tolist(), strict=True):
        if hi <= lo:
            continue
        pts = xyz[lo:hi].astype(np.float64)
        kk = min(k, hi - lo)
        dist, idx = cKDTree(pts).query(pts, kk, workers=workers)
        dist, idx = dist.reshape(-1, kk), idx.reshape(-1, kk)
        tied = np.flatnonzero((dist[:, 1:] == dist[:, :-1]).any(axis=1))
        if len(tied):  # equal distances: lower index first
            order = np.lexsort((idx[tied], dist[tied]), axis=1)
            idx[tied] = np.take_along_axis(idx[tied], order, 1)
        out[lo:hi, :kk] = idx + lo
        out[lo:hi, kk:] = idx[:, -1:] + lo
    return out
