"""Numba kernel of the context stage's box sums: for every occupied voxel, the sums of its 27
neighbours' values and counts (binary search in the sorted voxel keys). Compiled on first use
(cached on disk), as :mod:`lidarinspect.models._fused`'s kernels.

Shapes: ``uniq`` (u,) sorted int64 keys; ``home`` (u, 3) int64 voxel cells; ``sums`` (u, C) float64;
``count`` (u,) float64; writes ``acc`` (u, C) and ``acn`` (u,).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..core.errors import MissingDependency

__all__ = ["neighbour_sums"]

_JIT: dict[str, Any] = {}


def neighbour_sums(uniq: np.ndarray, home: np.ndarray, span: np.ndarray, sums: np.ndarray,
                   count: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(acc (u, C), acn (u,)): each voxel's 3 × 3 × 3 neighbourhood sums of ``sums`` and ``count``."""
    if "sums" not in _JIT:
        try:
            import numba
        except ImportError:
            raise MissingDependency("numba", "fast", "the context stage's box sums") from None
        _JIT["sums"] = numba.njit(cache=True, boundscheck=False, nogil=True)(_sums)
    acc = np.zeros_like(sums)
    acn = np.zeros(len(uniq))
    _JIT["sums"](uniq, home, int(span[1]), int(span[2]), sums, count, acc, acn)
    return acc, acn


def _sums(uniq: np.ndarray, home: np.ndarray, span1: int, span2: int, sums: np.ndarray, count: np.ndarray,
          acc: np.ndarray, acn: np.ndarray) -> None:  # pragma: no cover - compiled
    u, width = sums.shape
    for i in range(u):
        for a in range(-1, 2):
            for b in range(-1, 2):
                first = ((home[i, 0] + 1 + a) * span1 + home[i, 1] + 1 + b) * span2 + home[i, 2]  # c = -1
                lo, hi = 0, u
                while lo < hi:  # the first key >= first; keys first .. first + 2 follow it in order
                    mid = (lo + hi) // 2
                    if uniq[mid] < first:
                        lo = mid + 1
                    else:
                        hi = mid
                while lo < u and uniq[lo] <= first + 2:
                    for ch in range(width):
                        acc[i, ch] += sums[lo, ch]
                    acn[i] += count[lo]
                    lo += 1
