"""Numba kernels for the training passes of RobotNet's per-rank loops (:mod:`.networks._rank_grad`).

:mod:`.networks._rank_grad` writes out the backward of the three per-rank loops (a block's
neighbour aggregation, a DP module's depthwise window, a dense window) so autograd does not
record them step by step; in PyTorch each rank still costs a gather, a few element-wise passes
and an ``index_add_`` over the whole (rows, channels) table. Here each pass is one loop nest:

* the aggregation's forward, and the gradient of its centre rows, row by row (each row reads its
  k neighbour rows once);
* the gradients that flow to the neighbour rows (``index_add_`` in PyTorch) as a gather: the
  ranks pointing at each row are listed once (:func:`targets`, a counting sort of the index
  in rank-then-row order, PyTorch's order of adding), and each row sums its own, so the rows
  can be split between threads without two writing one row, and the sums do not depend on the
  thread count;
* the depthwise weight's gradient as a sum over the rows per channel, split by channels.

Float32 or float64 (double for ``gradcheck``), CPU, the parallel forms over torch's thread count
(:mod:`._threads`). The products are PyTorch's; sums of more than two terms may round
differently (float32 ~1e-7 of a sum: the tests compare with the PyTorch loops).

Shapes: R rows, k ranks, ``idx`` (k, R) int64 row indices (rank-major, as :mod:`._rank_grad`).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..core.errors import MissingDependency
from ._threads import jit_pair, parallel_parts, run

__all__ = ["available", "targets", "aggregate", "aggregate_backward", "depthwise_backward", "dense_backward"]

_JIT: dict[str, Any] = {}
#: rows per thread below which a kernel runs in one part
PARALLEL_ROWS = 256
#: ``numba.prange`` once the kernels compile (plain ``range`` for the Python forms)
prange = range


def available() -> bool:
    """Whether Numba imports here (it is a core dependency; without it the PyTorch loops run)."""
    try:
        _kernels()
    except MissingDependency:
        return False
    return True


def _kernels() -> dict[str, Any]:
    if not _JIT:
        try:
            import numba
        except ImportError:
            raise MissingDependency("numba", "fast", "RobotNet's fast training passes") from None
        global prange
        prange = numba.prange
        contract = {"fastmath": {"contract"}}  # a·b + c fused, as PyTorch's vectorised addcmul
        _JIT["targets"] = numba.njit(cache=True, boundscheck=False, nogil=True)(_targets)
        _JIT["aggregate"] = jit_pair(_aggregate, **contract)
        _JIT["aggregate_rows"] = jit_pair(_aggregate_rows, **contract)
        _JIT["aggregate_targets"] = jit_pair(_aggregate_targets, **contract)
        _JIT["depthwise_targets"] = jit_pair(_depthwise_targets, **contract)
        _JIT["depthwise_weight"] = jit_pair(_depthwise_weight, **contract)
        _JIT["dense_targets"] = jit_pair(_dense_targets)
    return _JIT


def _targets(idx: np.ndarray, rows: int, start: np.ndarray, code: np.ndarray) -> None:  # pragma: no cover - compiled
    """Counting sort of ``idx`` by target row: row m's entries are ``code[start[m]:start[m + 1]]``,
    each ``j · R + r`` (rank j of row r points at m), in rank-then-row order."""
    k, r_count = idx.shape
    start[:] = 0
    for j in range(k):
        for r in range(r_count):
            start[idx[j, r] + 1] += 1
    for m in range(rows):
        start[m + 1] += start[m]
    fill = start[:rows].copy()
    for j in range(k):
        for r in range(r_count):
            m = idx[j, r]
            code[fill[m]] = j * r_count + r
            fill[m] += 1


def _aggregate(nb: np.ndarray, ce: np.ndarray, idx: np.ndarray, out: np.ndarray, zero: Any,
               lo: int, hi: int, parts: int) -> None:  # pragma: no cover - compiled
    """out[r] = Σ_j ReLU(nb[idx[j, r]] − ce[r])[:W] · ReLU(…)[W:]."""
    k = idx.shape[0]
    w = out.shape[1]
    for part in prange(parts):
        first = lo + (hi - lo) * part // parts
        last = lo + (hi - lo) * (part + 1) // parts
        for r in range(first, last):
            o, cr = out[r], ce[r]
            for c in range(w):
                o[c] = zero
            for j in range(k):
                nm = nb[idx[j, r]]
                for c in range(w):
                    a = nm[c] - cr[c]
                    b = nm[w + c] - cr[w + c]
                    a = zero if a < zero else a
                    b = zero if b < zero else b
                    o[c] += a * b


def _aggregate_rows(nb: np.ndarray, ce: np.ndarray, idx: np.ndarray, grad: np.ndarray, d_ce: np.ndarray,
                    zero: Any, lo: int, hi: int, parts: int) -> None:  # pragma: no cover - compiled
    """The centre rows' gradient: −Σ_j of each rank's (ReLU-masked) product gradients."""
    k = idx.shape[0]
    w = grad.shape[1]
    for part in prange(parts):
        first = lo + (hi - lo) * part // parts
        last = lo + (hi - lo) * (part + 1) // parts
        for r in range(first, last):
            d, cr, g = d_ce[r], ce[r], grad[r]
            for c in range(2 * w):
                d[c] = zero
            for j in range(k):
                nm = nb[idx[j, r]]
                for c in range(w):  # selects, not branches: the loop vectorises
                    a = nm[c] - cr[c]
                    b = nm[w + c] - cr[w + c]
                    ra = a if a > zero else zero
                    rb = b if b > zero else zero
                    d[c] -= (rb if a > zero else zero) * g[c]
                    d[w + c] -= (ra if b > zero else zero) * g[c]


def _aggregate_targets(nb: np.ndarray, ce: np.ndarray, grad: np.ndarray, start: np.ndarray, code: np.ndarray,
                       d_nb: np.ndarray, zero: Any, lo: int, hi: int, parts: int) -> None:  # pragma: no cover - compiled
    """The neighbour rows' gradient: row m sums the product gradients of every rank pointing at it."""
    w = grad.shape[1]
    r_count = grad.shape[0]
    for part in prange(parts):
        first = lo + (hi - lo) * part // parts
        last = lo + (hi - lo) * (part + 1) // parts
        for m in range(first, last):
            d, nm = d_nb[m], nb[m]
            for c in range(2 * w):
                d[c] = zero
            for e in range(start[m], start[m + 1]):
                r = code[e] % r_count
                cr, g = ce[r], grad[r]
                for c in range(w):
                    a = nm[c] - cr[c]
                    b = nm[w + c] - cr[w + c]
                    ra = a if a > zero else zero
                    rb = b if b > zero else zero
                    d[c] += (rb if a > zero else zero) * g[c]
                    d[w + c] += (ra if b > zero else zero) * g[c]


def _depthwise_targets(grad: np.ndarray, taps: np.ndarray, start: np.ndarray, code: np.ndarray,
                       d_x: np.ndarray, zero: Any, lo: int, hi: int, parts: int) -> None:  # pragma: no cover - compiled
    """d_x[m] = Σ over the ranks j of rows r pointing at m of grad[r] · taps[j]; taps (K, C) (the
    weight transposed: each tap contiguous)."""
    channels = grad.shape[1]
    r_count = grad.shape[0]
    for part in prange(parts):
        first = lo + (hi - lo) * part // parts
        last = lo + (hi - lo) * (part + 1) // parts
        for m in range(first, last):
            d = d_x[m]
            for c in range(channels):
                d[c] = zero
            for e in range(start[m], start[m + 1]):
                j = code[e] // r_count
                g, t = grad[code[e] - j * r_count], taps[j]
                for c in range(channels):
                    d[c] += g[c] * t[c]


def _depthwise_weight(x: np.ndarray, idx: np.ndarray, grad: np.ndarray, d_w: np.ndarray, zero: Any,
                      lo: int, hi: int, parts: int) -> None:  # pragma: no cover - compiled
    """d_w[c, j] = Σ_r grad[r, c] · x[idx[j, r], c], the channels lo … hi split between the parts."""
    k = d_w.shape[1]
    r_count = grad.shape[0]
    for part in prange(parts):
        c0 = lo + (hi - lo) * part // parts
        c1 = lo + (hi - lo) * (part + 1) // parts
        acc = np.empty(c1 - c0, dtype=grad.dtype)
        for j in range(k):
            for c in range(c1 - c0):
                acc[c] = zero
            for r in range(r_count):
                xm, g = x[idx[j, r]], grad[r]
                for c in range(c1 - c0):
                    acc[c] += g[c0 + c] * xm[c0 + c]
            for c in range(c1 - c0):
                d_w[c0 + c, j] = acc[c]


def _dense_targets(grad: np.ndarray, start: np.ndarray, code: np.ndarray, d_taps: np.ndarray, zero: Any,
                   lo: int, hi: int, parts: int) -> None:  # pragma: no cover - compiled
    """d_taps[m, j] = Σ grad[r] over the rows r whose rank j points at m; d_taps (R, K, C)."""
    kk, channels = d_taps.shape[1], d_taps.shape[2]
    r_count = grad.shape[0]
    for part in prange(parts):
        first = lo + (hi - lo) * part // parts
        last = lo + (hi - lo) * (part + 1) // parts
        for m in range(first, last):
            d = d_taps[m]
            for j in range(kk):
                for c in range(channels):
                    d[j, c] = zero
            for e in range(start[m], start[m + 1]):
                j = code[e] // r_count
                g, dj = grad[code[e] - j * r_count], d[j]
                for c in range(channels):
                    dj[c] += g[c]


def _zero(a: np.ndarray) -> Any:
    return a.dtype.type(0)


def _split(name: str, rows: int, *args: Any) -> None:
    run(_kernels()[name], parallel_parts(rows, PARALLEL_ROWS), *args, 0, rows)


def targets(idx: np.ndarray, rows: int) -> tuple[np.ndarray, np.ndarray]:
    """(start (rows + 1,), code (k · R,)): the entries ``j · R + r`` of ``idx`` (k, R) by target row."""
    idx = np.ascontiguousarray(idx, dtype=np.int64)
    start = np.empty(rows + 1, dtype=np.int64)
    code = np.empty(idx.size, dtype=np.int64)
    _kernels()["targets"](idx, int(rows), start, code)
    return start, code


def aggregate(nb: np.ndarray, ce: np.ndarray, idx: np.ndarray) -> np.ndarray:
    """Shapes: nb, ce (R, 2W), idx (k, R) → (R, W)."""
    out = np.empty((nb.shape[0], nb.shape[1] // 2), dtype=nb.dtype)
    _split("aggregate", len(out), nb, ce, idx, out, _zero(nb))
    return out


def aggregate_backward(nb: np.ndarray, ce: np.ndarray, idx: np.ndarray, grad: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(d_neighbour, d_centre) of :func:`aggregate` for ``grad`` (R, W)."""
    start, code = targets(idx, len(nb))
    d_nb, d_ce = np.empty_like(nb), np.empty_like(ce)
    _split("aggregate_rows", len(ce), nb, ce, idx, grad, d_ce, _zero(nb))
    _split("aggregate_targets", len(nb), nb, ce, grad, start, code, d_nb, _zero(nb))
    return d_nb, d_ce


def depthwise_backward(x: np.ndarray, weight: np.ndarray, idx: np.ndarray, grad: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(d_x, d_weight) of ``Σ_j x[idx_j] · weight[:, j]``; weight (C, K), idx (K, R), grad (R, C)."""
    start, code = targets(idx, len(x))
    d_x, d_w = np.empty_like(x), np.empty_like(weight)
    _split("depthwise_targets", len(x), grad, np.ascontiguousarray(weight.T), start, code, d_x, _zero(x))
    run(_kernels()["depthwise_weight"], parallel_parts(x.shape[1], 16), x, idx, grad, d_w, _zero(x), 0, x.shape[1])
    return d_x, d_w


def dense_backward(idx: np.ndarray, grad: np.ndarray, rows: int) -> np.ndarray:
    """d_taps (rows, K, C) of ``Σ_j taps[idx_j, j]`` for idx (K, R), grad (R, C)."""
    start, code = targets(idx, rows)
    d_taps = np.empty((rows, idx.shape[0], grad.shape[1]), dtype=grad.dtype)
    _split("dense_targets", rows, grad, start, code, d_taps, _zero(grad))
    return d_taps
