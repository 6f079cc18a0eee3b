"""Exact kNN rows from a uniform grid of cells (Numba): the host search ``knn="grid"``.

Each sample's points are put into cubic cells (counting sort, each cell's points in index order),
sized so that a cell would hold ~k/4 points were the sample's bounding box filled evenly, at most
64 cells along the longest side. A query visits the cells around its own in shells of growing
Chebyshev radius, appending every point no farther than the k-th best known and cutting the
list down to the k best (squared distance, index) after each shell, and stops once the k-th best
is nearer than any point outside the cells visited can be. The rows are those of
:func:`.host_knn.kdtree_rows`: exact float64 distances from the float32 coordinates, nearest
first, equal distances lower index first (also at the k-th place, where a KD-tree returns
either), padded with the farthest found when a sample has fewer than k points. No tree to
walk: on this project's 2-core CPU, one thread, ~2× faster than SciPy's KD-tree on 1 000 uniform
points and ~3× on batches of 8 catenary windows of 512 points (``benchmarks/knn_bench.py``:
2.75 / 1.39 ms and 6.71 / 2.31 ms), and ~2× on 8 building blocks of 1 024 (an earlier form). With ``workers`` > 1 the samples, or a
sample's queries, run as a Numba parallel loop (:mod:`._threads`): 1 × 1 000 uniform points
1.66 → 1.06 ms on 2 threads (a `/tmp` script). Cutting the list by a bisected threshold, in
place of a sorted insertion of every candidate, took 1.77 → 1.27 ms on one thread there.

Shapes: xyz (M, 3) float32, the samples' points end to end; bounds (S + 1,) → (M, k) int64.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..core.errors import MissingDependency
from ._threads import jit_pair, parallel_parts, run

__all__ = ["grid_rows"]

_JIT: dict[str, Any] = {}
#: points per cell, as a share of k, were the bounding box filled evenly (1/4: measured 2.65 /
#: 4.0 / 16.9 ms on 1 000 uniform points / 8 catenary windows / 8 building blocks, against
#: 2.60 / 4.0 / 19.2 at 1/2 and 2.99 / 3.7 / 15.6 at 1/16)
CELL_SHARE = 4.0
#: queries per thread below which a sample's queries are not shared out (each part builds the
#: sample's grid again, ~2 % of its queries' time at 1 000 points)
MIN_QUERIES = 256


def _keep_best(dist: np.ndarray, index: np.ndarray, count: int, kk: int) -> float:  # pragma: no cover - compiled
    """Cut the ``count`` candidates (distance, index) down to the kk best, in order (equal
    distances: lower index first), and return the k-th best distance. A threshold is found by
    bisection on the distances (counting is a vectorised pass), the candidates up to it are kept
    (all ties at it too), and only those few are sorted: a sorted insertion of every candidate
    cost ~75 % of the search."""
    low, high = np.inf, -np.inf
    for p in range(count):
        low = min(low, dist[p])
        high = max(high, dist[p])
    for _ in range(16):  # the least ``high`` found with at least kk candidates up to it
        mid = 0.5 * (low + high)
        below = 0
        for p in range(count):
            below += dist[p] <= mid
        if below >= kk:
            high = mid
            if below == kk:
                break
        else:
            low = mid
    kept = 0
    for p in range(count):
        if dist[p] <= high:
            dist[kept] = dist[p]
            index[kept] = index[p]
            kept += 1
    for m in range(1, kept):  # insertion sort of the few kept
        d, j = dist[m], index[m]
        r = m
        while r > 0 and (d < dist[r - 1] or (d == dist[r - 1] and j < index[r - 1])):
            dist[r] = dist[r - 1]
            index[r] = index[r - 1]
            r -= 1
        dist[r] = d
        index[r] = j
    return dist[kk - 1]


def _grid(xyz: np.ndarray, lo: int, hi: int, k: int, out: np.ndarray, q0: int, q1: int) -> None:  # pragma: no cover - compiled
    """The rows of the queries q0 … q1 of sample lo … hi, counted in cell order (so a part of
    the queries is a part of the cells)."""
    n = hi - lo
    pts = np.empty((n, 3), dtype=np.float64)
    for i in range(n):
        for d in range(3):
            pts[i, d] = np.float64(xyz[lo + i, d])
    low = np.empty(3, dtype=np.float64)
    span = np.empty(3, dtype=np.float64)
    volume = 1.0
    for d in range(3):
        low[d] = pts[:, d].min()
        span[d] = pts[:, d].max() - low[d]
        volume *= max(span[d], 1e-9)
    h = (volume * k / (CELL_SHARE * n)) ** (1.0 / 3.0)
    h = max(h, span.max() / 64.0, 1e-12)
    dims = np.empty(3, dtype=np.int64)
    for d in range(3):
        dims[d] = int(span[d] / h) + 1
    # counting sort into cells, each cell's points in index order
    home = np.empty((n, 3), dtype=np.int64)
    cell = np.empty(n, dtype=np.int64)
    for i in range(n):
        for d in range(3):
            home[i, d] = min(int((pts[i, d] - low[d]) / h), dims[d] - 1)
        cell[i] = (home[i, 0] * dims[1] + home[i, 1]) * dims[2] + home[i, 2]
    start = np.zeros(dims[0] * dims[1] * dims[2] + 1, dtype=np.int64)
    for i in range(n):
        start[cell[i] + 1] += 1
    for c in range(len(start) - 1):
        start[c + 1] += start[c]
    fill = start[:-1].copy()
    ids = np.empty(n, dtype=np.int64)
    for i in range(n):
        ids[fill[cell[i]]] = i
        fill[cell[i]] += 1
    sorted_pts = pts[ids]  # the points cell by cell: a cell's points are read one after another
    kk = min(k, n)
    margin = 1e-9 * h
    # a query's candidates: every point no farther than the k-th best known, appended; cut down to
    # the k best after each shell (:func:`_keep_best`)
    best_d = np.empty(n + kk, dtype=np.float64)
    best_i = np.empty(n + kk, dtype=np.int64)
    for position in range(q0, q1):  # the queries cell by cell: a query's cells were just read for the one before
        q = ids[position]
        count = 0
        worst = np.inf
        qx, qy, qz = pts[q, 0], pts[q, 1], pts[q, 2]
        radius = 0
        while True:
            # the shell of cells at Chebyshev distance ``radius`` from the query's own
            # (a cell farther than the k-th best found is skipped: it holds no nearer point; the
            # margin: a point put into a cell by a rounded division may lie just outside it)
            for da in range(-radius, radius + 1):
                a = home[q, 0] + da
                if a < 0 or a >= dims[0]:
                    continue
                g = max(low[0] + a * h - qx, qx - low[0] - (a + 1) * h, 0.0) - margin
                ga = g * g if g > 0.0 else 0.0
                if ga > worst:
                    continue
                for db in range(-radius, radius + 1):
                    b = home[q, 1] + db
                    if b < 0 or b >= dims[1]:
                        continue
                    g = max(low[1] + b * h - qy, qy - low[1] - (b + 1) * h, 0.0) - margin
                    gb = ga + (g * g if g > 0.0 else 0.0)
                    if gb > worst:
                        continue
                    inner = abs(da) < radius and abs(db) < radius  # only the two end cells along z
                    step = 2 * radius if inner else 1
                    dc = -radius
                    while dc <= radius:
                        c = home[q, 2] + dc
                        dc += max(step, 1)
                        if c < 0 or c >= dims[2]:
                            continue
                        g = max(low[2] + c * h - qz, qz - low[2] - (c + 1) * h, 0.0) - margin
                        if g > 0.0 and gb + g * g > worst:
                            continue
                        cid = (a * dims[1] + b) * dims[2] + c
                        for p in range(start[cid], start[cid + 1]):
                            dx = sorted_pts[p, 0] - qx
                            dy = sorted_pts[p, 1] - qy
                            dz = sorted_pts[p, 2] - qz
                            dist = dx * dx + dy * dy + dz * dz
                            if dist > worst:  # (an equal one may have a lower index: kept)
                                continue
                            best_d[count] = dist
                            best_i[count] = ids[p]
                            count += 1
            if count >= kk:
                worst = _keep(best_d, best_i, count, kk)
                count = kk
            # the nearest any point outside the cells visited can be (none: the grid is covered)
            bound = np.inf
            for d in range(3):
                if home[q, d] - radius > 0:
                    bound = min(bound, pts[q, d] - (low[d] + (home[q, d] - radius) * h))
                if home[q, d] + radius < dims[d] - 1:
                    bound = min(bound, low[d] + (home[q, d] + radius + 1) * h - pts[q, d])
            bound -= 1e-9 * h  # a point assigned to a cell by a rounded division may lie just outside it
            if bound == np.inf or worst < bound * bound:  # strictly: an equal one could be a lower index
                break
            radius += 1
        row = out[lo + q]
        for m in range(kk):
            row[m] = best_i[m] + lo
        for m in range(kk, k):
            row[m] = best_i[kk - 1] + lo


def _units(xyz: np.ndarray, units: np.ndarray, k: int, out: np.ndarray, parts: int) -> None:  # pragma: no cover - compiled
    """The work units (rows: sample start, end, first and last query) in ``parts`` parts, each
    part every parts-th unit (on a thread of its own in the parallel form)."""
    for part in prange(parts):
        for u in range(part, len(units), parts):
            _sample(xyz, units[u, 0], units[u, 1], k, out, units[u, 2], units[u, 3])


#: ``numba.prange`` and the compiled :func:`_grid` once the kernels compile (the Python forms before)
prange = range
_sample = _grid
_keep = _keep_best


def _kernel() -> tuple[Any, Any]:
    if not _JIT:
        try:
            import numba
        except ImportError:
            raise MissingDependency("numba", "fast", "knn='grid' (the host kNN grid)") from None
        global prange, _sample, _keep
        prange = numba.prange
        jit = numba.njit(cache=True, boundscheck=False, nogil=True)
        _keep = jit(_keep_best)
        _sample = jit(_grid)
        _JIT["units"] = jit_pair(_units)
    return _JIT["units"]


def grid_rows(xyz: np.ndarray, bounds: np.ndarray, k: int, workers: int = 1) -> np.ndarray:
    """Each point's ``k`` nearest points of its own sample (see the module docstring);
    ``workers``: threads sharing out the samples, and a sample's queries when there are fewer
    samples than threads (Numba's parallel loops, :mod:`._threads`; at most torch's thread count)."""
    xyz = np.ascontiguousarray(xyz, dtype=np.float32)
    if xyz.ndim != 2 or xyz.shape[1] != 3:
        raise ValueError(f"xyz must be (M, 3), got shape {xyz.shape}")
    if not np.isfinite(xyz).all():
        raise ValueError("xyz has NaN or infinite coordinates: no neighbours can be found for them")
    out = np.empty((len(xyz), k), dtype=np.int64)
    kernels = _kernel()
    bounds = np.asarray(bounds, dtype=np.int64)
    spans = [(lo, hi) for lo, hi in zip(bounds[:-1].tolist(), bounds[1:].tolist(), strict=True) if hi > lo]
    parts = 1 if workers < 2 else parallel_parts(len(xyz), MIN_QUERIES)
    parts = min(parts, workers)
    if parts > len(spans):  # fewer samples than threads: a sample's queries are shared out too
        units = [(lo, hi, q0, q1) for lo, hi in spans
                 for q0, q1 in _cuts(hi - lo, max(1, min(parts, (hi - lo) // MIN_QUERIES)))]
    else:
        units = [(lo, hi, 0, hi - lo) for lo, hi in spans]
    if units:
        run(kernels, min(parts, len(units)), xyz, np.array(units, dtype=np.int64).reshape(-1, 4), int(k), out)
    return out


def _cuts(n: int, parts: int) -> list[tuple[int, int]]:
    edges = np.linspace(0, n, parts + 1).astype(np.int64).tolist()
    return [(a, b) for a, b in zip(edges[:-1], edges[1:], strict=True) if b > a]
