"""Exact kNN rows by a sweep along one axis (Numba): the host search ``knn="sweep"``.

Each sample's points are sorted along the axis of their largest extent. A query walks outwards
from its own place in that order, always to the nearer side, keeping its k best (squared
distance, index) pairs in order, and stops on a side once the gap along the axis alone exceeds
its k-th best distance: no point beyond can be nearer. The rows are those of
:func:`.host_knn.kdtree_rows`: exact float64 distances from the float32 coordinates, nearest first,
equal distances lower index first, padded with the farthest found when a sample has fewer than
k points. A catenary window's points lie on wires along the track and a block's in a thin slab,
so a query meets a few hundred points at most; with no quadtree or heap to walk it runs ~5–10×
faster than SciPy's KD-tree at 1 000 points (``benchmarks/knn_bench.py``).

Shapes: xyz (M, 3) float32, the samples' points end to end; bounds (S + 1,) → (M, k) int64.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..core.errors import MissingDependency

__all__ = ["sweep_rows"]

_JIT: dict[str, Any] = {}


def _sweep(xyz: np.ndarray, lo: int, hi: int, k: int, out: np.ndarray) -> None:  # pragma: no cover - compiled
    n = hi - lo
    span = np.empty(3, dtype=np.float64)
    for d in range(3):
        col = xyz[lo:hi, d]
        span[d] = np.float64(col.max()) - np.float64(col.min())
    axis = int(np.argmax(span))
    order = np.argsort(xyz[lo:hi, axis], kind="mergesort")
    # the points in sweep order, as float64: the walk reads them one after another
    key = np.empty(n, dtype=np.float64)
    sx, sy, sz = np.empty(n, dtype=np.float64), np.empty(n, dtype=np.float64), np.empty(n, dtype=np.float64)
    for p in range(n):
        o = lo + order[p]
        sx[p], sy[p], sz[p] = np.float64(xyz[o, 0]), np.float64(xyz[o, 1]), np.float64(xyz[o, 2])
        key[p] = np.float64(xyz[o, axis])
    kk = min(k, n)
    best_d = np.empty(kk, dtype=np.float64)
    best_i = np.empty(kk, dtype=np.int64)
    inf = np.inf
    for p in range(n):
        best_d[:] = inf
        best_i[:] = n
        qx, qy, qz, qa = sx[p], sy[p], sz[p], key[p]
        left, right = p, p + 1  # next candidates on each side (left first: the query itself)
        worst = inf
        while True:
            gap_l = qa - key[left] if left >= 0 else inf
            gap_r = key[right] - qa if right < n else inf
            if gap_l <= gap_r:
                gap, c = gap_l, left
                left -= 1
            else:
                gap, c = gap_r, right
                right += 1
            if gap * gap > worst or gap == inf:
                break  # the nearer side is already too far along the axis: so is the other
            dx, dy, dz = sx[c] - qx, sy[c] - qy, sz[c] - qz
            dist = dx * dx + dy * dy + dz * dz
            if dist > worst:
                continue
            j = order[c]
            if dist == worst and j > best_i[kk - 1]:
                continue
            m = kk - 1
            while m > 0 and (dist < best_d[m - 1] or (dist == best_d[m - 1] and j < best_i[m - 1])):
                best_d[m] = best_d[m - 1]
                best_i[m] = best_i[m - 1]
                m -= 1
            best_d[m] = dist
            best_i[m] = j
            worst = best_d[kk - 1]
        row = out[lo + order[p]]
        for m in range(kk):
            row[m] = best_i[m] + lo
        for m in range(kk, k):
            row[m] = best_i[kk - 1] + lo


def _kernel() -> Any:
    if not _JIT:
        try:
            import numba
        except ImportError:
            raise MissingDependency("numba", "fast", "knn='sweep' (the host kNN sweep)") from None
        _JIT["sweep"] = numba.njit(cache=True, boundscheck=False, nogil=True)(_sweep)
    return _JIT["sweep"]


def sweep_rows(xyz: np.ndarray, bounds: np.ndarray, k: int, workers: int = 1) -> np.ndarray:
    """Each point's ``k`` nearest points of its own sample (see the module docstring);
    ``workers``: threads sharing out the samples (the kernel releases the GIL)."""
    xyz = np.ascontiguousarray(xyz, dtype=np.float32)
    if xyz.ndim != 2 or xyz.shape[1] != 3:
        raise ValueError(f"xyz must be (M, 3), got shape {xyz.shape}")
    out = np.empty((len(xyz), k), dtype=np.int64)
    sweep = _kernel()
    spans = [(lo, hi) for lo, hi in zip(np.asarray(bounds[:-1]).tolist(), np.asarray(bounds[1:]).tolist(), strict=True)
             if hi > lo]

    def run(part: list[tuple[int, int]]) -> None:
        for lo, hi in part:
            sweep(xyz, int(lo), int(hi), int(k), out)

    if workers < 2 or len(spans) < 2:
        run(spans)
        return out
    from concurrent.futures import ThreadPoolExecutor

    with ThreadPoolExecutor(max_workers=workers) as pool:
        list(pool.map(run, [spans[i::workers] for i in range(workers)]))
    return out
