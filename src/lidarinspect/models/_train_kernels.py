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
* the depthwise weight's gradient as per-chunk sums over fixed chunks of rows (``WEIGHT_ROWS``
  each, whatever the thread count), added chunk after chunk;
* the depthwise and dense windows' forwards (the PyTorch loops' operations in their order), and a
  per-sample maximum over the points of samples laid end to end with its backward
  (:class:`..segments.Segments`'s pooling: the gradient shared among tied points, as PyTorch's
  ``scatter_reduce`` shares it).

Float32 or float64 (double for ``gradcheck``), CPU, the parallel forms over torch's thread count
(:mod:`._threads`). The products are PyTorch's; sums of more than two terms may round
differently (float32 ~1e-7 of a sum: the tests compare with the PyTorch loops).

Shapes: R rows, k ranks, ``idx`` (k, R) int64 row indices (rank-major, as :mod:`._rank_grad`).
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from contextvars import ContextVar
from typing import Any

import numpy as np

from ..core.errors import MissingDependency
from ._threads import jit_pair, parallel_parts, run

__all__ = ["available", "plain_eager", "takes", "torch_loops", "targets", "aggregate", "aggregate_backward", "depthwise",
           "depthwise_backward", "dense", "dense_backward", "segment_max", "segment_max_backward"]

_JIT: dict[str, Any] = {}
#: rows per thread below which a kernel runs in one part
PARALLEL_ROWS = 256
#: rows per chunk of the depthwise weight's gradient (fixed: the sums do not depend on the threads)
WEIGHT_ROWS = 512
#: ``numba.prange`` once the kernels compile (plain ``range`` for the Python forms)
prange = range

_TORCH_LOOPS = ContextVar("rank_grad_torch_loops", default=False)


@contextmanager
def torch_loops() -> Iterator[None]:
    """Run the training passes as PyTorch loops and ops, not these kernels (comparisons, tests)."""
    token = _TORCH_LOOPS.set(True)
    try:
        yield
    finally:
        _TORCH_LOOPS.reset(token)


def plain_eager() -> bool:
    """Neither traced (the legacy ONNX exporter), exported nor compiled: eager-only kernels (these,
    ``embedding_bag``) may run; the traced forms keep plain PyTorch ops every backend maps well."""
    import torch

    return not (torch.jit.is_tracing() or torch.compiler.is_compiling() or torch.compiler.is_exporting())


def takes(*tensors: Any) -> bool:
    """Whether the kernels run on these torch tensors: CPU, one float dtype of 32 or 64 bits,
    outside :func:`torch_loops`, with Numba importable."""
    import torch

    dtype = tensors[0].dtype
    return (not _TORCH_LOOPS.get() and dtype in (torch.float32, torch.float64)
            and all(t.device.type == "cpu" and t.dtype == dtype for t in tensors) and available())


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
        _JIT["depthwise"] = jit_pair(_depthwise, **contract)
        _JIT["dense"] = jit_pair(_dense)
        serial = numba.njit(cache=True, boundscheck=False, nogil=True)
        _JIT["segment_max"] = serial(_segment_max)
        _JIT["segment_max_backward"] = serial(_segment_max_backward)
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


def _depthwise_weight(x: np.ndarray, idx: np.ndarray, grad: np.ndarray, partial: np.ndarray, zero: Any,
                      chunk: int, parts: int) -> None:  # pragma: no cover - compiled
    """partial[p, j, c] = Σ_r grad[r, c] · x[idx[j, r], c] over chunk p's rows (``chunk`` each);
    the chunks are shared between the threads, each summed on its own."""
    k, channels = partial.shape[1], partial.shape[2]
    r_count = grad.shape[0]
    for p in prange(partial.shape[0]):
        acc = partial[p]
        for j in range(k):
            for c in range(channels):
                acc[j, c] = zero
        for r in range(p * chunk, min(r_count, (p + 1) * chunk)):
            g = grad[r]
            for j in range(k):
                xm, a = x[idx[j, r]], acc[j]
                for c in range(channels):
                    a[c] += g[c] * xm[c]


def _depthwise(x: np.ndarray, idx: np.ndarray, taps: np.ndarray, out: np.ndarray, zero: Any,
               lo: int, hi: int, parts: int) -> None:  # pragma: no cover - compiled
    """out[r] = x[idx[0, r]] · taps[0] + Σ_{j ≥ 1} x[idx[j, r]] · taps[j] (taps (K, C)), in that order."""
    k, channels = taps.shape
    for part in prange(parts):
        first = lo + (hi - lo) * part // parts
        last = lo + (hi - lo) * (part + 1) // parts
        for r in range(first, last):
            o, x0, t0 = out[r], x[idx[0, r]], taps[0]
            for c in range(channels):
                o[c] = x0[c] * t0[c]
            for j in range(1, k):
                xm, t = x[idx[j, r]], taps[j]
                for c in range(channels):
                    o[c] += xm[c] * t[c]


def _dense(taps: np.ndarray, idx: np.ndarray, out: np.ndarray, zero: Any,
           lo: int, hi: int, parts: int) -> None:  # pragma: no cover - compiled
    """out[r] = taps[idx[0, r], 0] + taps[idx[1, r], 1] + … (taps (R, K, C)), in that order."""
    k, channels = idx.shape[0], out.shape[1]
    for part in prange(parts):
        first = lo + (hi - lo) * part // parts
        last = lo + (hi - lo) * (part + 1) // parts
        for r in range(first, last):
            o, t0 = out[r], taps[idx[0, r], 0]
            for c in range(channels):
                o[c] = t0[c]
            for j in range(1, k):
                t = taps[idx[j, r], j]
                for c in range(channels):
                    o[c] += t[c]


def _segment_max(x: np.ndarray, bounds: np.ndarray, out: np.ndarray) -> None:  # pragma: no cover - compiled
    """out[s] = the channel-wise maximum of rows bounds[s] … bounds[s + 1] − 1 (−inf if none; NaN wins)."""
    samples, channels = out.shape
    for s in range(samples):
        o = out[s]
        for c in range(channels):
            o[c] = -np.inf
        for r in range(bounds[s], bounds[s + 1]):
            xr = x[r]
            for c in range(channels):
                v = xr[c]
                if v > o[c] or v != v:
                    o[c] = v


def _segment_max_backward(x: np.ndarray, bounds: np.ndarray, out: np.ndarray, grad: np.ndarray,
                          d_x: np.ndarray, zero: Any) -> None:  # pragma: no cover - compiled
    """d_x[r, c] = grad[s, c] / (rows of s equal to the maximum in c) where x[r, c] is it, else 0."""
    samples, channels = out.shape
    ties = np.empty(channels, dtype=x.dtype)
    for s in range(samples):
        o, g = out[s], grad[s]
        ties[:] = zero
        for r in range(bounds[s], bounds[s + 1]):
            xr = x[r]
            for c in range(channels):
                if xr[c] == o[c]:
                    ties[c] += 1
        for c in range(channels):
            ties[c] = g[c] / ties[c] if ties[c] > zero else zero
        for r in range(bounds[s], bounds[s + 1]):
            xr, d = x[r], d_x[r]
            for c in range(channels):
                d[c] = ties[c] if xr[c] == o[c] else zero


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
    d_x = np.empty_like(x)
    _split("depthwise_targets", len(x), grad, np.ascontiguousarray(weight.T), start, code, d_x, _zero(x))
    chunks = max(1, -(-len(grad) // WEIGHT_ROWS))
    partial = np.empty((chunks, idx.shape[0], x.shape[1]), dtype=x.dtype)
    run(_kernels()["depthwise_weight"], parallel_parts(chunks, 1), x, idx, grad, partial, _zero(x), WEIGHT_ROWS)
    d_w = partial[0].copy()
    for p in range(1, chunks):  # chunk after chunk: the same order on any thread count
        d_w += partial[p]
    return d_x, np.ascontiguousarray(d_w.T)


def depthwise(x: np.ndarray, weight: np.ndarray, idx: np.ndarray) -> np.ndarray:
    """``Σ_j x[idx_j] · weight[:, j]``; x (R_x, C), weight (C, K), idx (K, R) → (R, C)."""
    out = np.empty((idx.shape[1], x.shape[1]), dtype=x.dtype)
    _split("depthwise", len(out), x, idx, np.ascontiguousarray(weight.T), out, _zero(x))
    return out


def dense(taps: np.ndarray, idx: np.ndarray) -> np.ndarray:
    """``Σ_j taps[idx_j, j]``; taps (R_t, K, C), idx (K, R) → (R, C)."""
    out = np.empty((idx.shape[1], taps.shape[2]), dtype=taps.dtype)
    _split("dense", len(out), taps, idx, out, _zero(taps))
    return out


def segment_max(x: np.ndarray, bounds: np.ndarray) -> np.ndarray:
    """Per-sample channel maxima of rows laid end to end: x (M, C), bounds (S + 1,) → (S, C)."""
    out = np.empty((len(bounds) - 1, x.shape[1]), dtype=x.dtype)
    _kernels()["segment_max"](x, bounds, out)
    return out


def segment_max_backward(x: np.ndarray, bounds: np.ndarray, out: np.ndarray, grad: np.ndarray) -> np.ndarray:
    """d_x (M, C) of :func:`segment_max` for ``grad`` (S, C): each maximum's gradient shared by its ties."""
    d_x = np.empty_like(x)
    _kernels()["segment_max_backward"](x, bounds, out, np.ascontiguousarray(grad), d_x, _zero(x))
    return d_x


def dense_backward(idx: np.ndarray, grad: np.ndarray, rows: int) -> np.ndarray:
    """d_taps (rows, K, C) of ``Σ_j taps[idx_j, j]`` for idx (K, R), grad (R, C)."""
    start, code = targets(idx, rows)
    d_taps = np.empty((rows, idx.shape[0], grad.shape[1]), dtype=grad.dtype)
    _split("dense_targets", rows, grad, start, code, d_taps, _zero(grad))
    return d_taps
