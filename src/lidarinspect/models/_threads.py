"""Threads for the Numba kernels (the grid kNN, the fused RobotNet): Numba's parallel loops.

A kernel is compiled twice, serial and with ``parallel=True`` (its ``prange`` over parts of the
rows). The parallel form runs only on a thread-safe Numba threading layer (OpenMP or TBB: a
parallel region then costs a few µs, where handing work to a Python thread pool cost ~70 µs on
this project's 2-core CPU and made splitting a 1 000-point forward slower, not faster), with as
many threads as torch's intra-op count. Where no such layer loads, and in a child forked from a
process that ran one (GNU OpenMP is not fork-safe: Numba ends such a child), the serial form runs.
Building a pair sets ``numba.config.THREADING_LAYER`` to ``"omp"`` where Numba's OpenMP layer
loads, else to ``"threadsafe"`` (TBB), unless it was set (``NUMBA_THREADING_LAYER``): Numba's
default order would fall back to its workqueue layer, which aborts when two threads launch
parallel kernels at once, and both its default and ``"threadsafe"`` take TBB first whenever
``libtbb`` is loaded — as it is once OpenVINO has been imported. On TBB the fused RobotNet ran
slower here: `runtime_bench.py` calls that also timed OpenVINO (so Numba started on TBB) printed
2.49–2.61× eager for ``torch+grid+fused`` at 1 × 1 000 points, calls without it 3.36–4.18×, and
alternating processes on either layer (a `/tmp` script, three pairs) 2.63–3.13× on TBB against
3.15–4.19× on OpenMP.
"""

from __future__ import annotations

import os
import types
from collections.abc import Callable
from typing import Any

__all__ = ["jit_pair", "parallel_parts", "run"]

_STATE: dict[str, Any] = {}


def jit_pair(fn: Callable, **options: Any) -> tuple[Callable, Callable]:
    """``fn`` compiled serial and parallel (Numba must be importable; the caller says so if not)."""
    import numba

    if numba.config.THREADING_LAYER == "default":  # never the workqueue layer: it is not thread-safe
        numba.config.THREADING_LAYER = "omp" if _omp_loads() else "threadsafe"
    base = {"cache": True, "boundscheck": False, "nogil": True, **options}
    # a copy under another name: Numba's on-disk cache keys a function by its name and line, not
    # by ``parallel``, so the two forms would otherwise load each other's machine code
    twin = types.FunctionType(fn.__code__, fn.__globals__, fn.__name__ + "_parallel", fn.__defaults__, fn.__closure__)
    twin.__qualname__ = fn.__qualname__ + "_parallel"
    return numba.njit(**base)(fn), numba.njit(parallel=True, **base)(twin)


def _omp_loads() -> bool:
    """Whether Numba's OpenMP layer loads here (its module imports; no threads are started)."""
    try:
        from numba.np.ufunc import omppool  # noqa: F401
    except ImportError:
        return False
    return True


def parallel_parts(work: int, unit: int) -> int:
    """How many parts to split ``work`` into: torch's thread count, at most one part per
    ``unit``; 1 where the parallel form cannot run here."""
    import torch

    parts = min(torch.get_num_threads(), work // max(unit, 1))
    if parts < 2 or _STATE.get("pid", os.getpid()) != os.getpid() or _STATE.get("broken"):
        return 1
    return parts


def run(pair: tuple[Callable, Callable], parts: int, *args: Any) -> Any:
    """``pair``'s serial form with ``args`` and 1 part, or its parallel form with ``parts``
    (:func:`parallel_parts`), on as many Numba threads."""
    serial, parallel = pair
    if parts < 2:
        return serial(*args, 1)
    import numba

    threads = min(parts, numba.config.NUMBA_NUM_THREADS)
    if numba.get_num_threads() != threads:
        numba.set_num_threads(threads)
    first = "pid" not in _STATE
    _STATE.setdefault("pid", os.getpid())
    try:
        out = parallel(*args, parts)
    except ValueError as exc:  # Numba: "No threading layer could be loaded" (no OpenMP, no TBB)
        if "threading layer" not in str(exc):
            raise
        _STATE["broken"] = True
        return serial(*args, 1)
    if first and numba.threading_layer() == "workqueue":  # launched before us with Numba's defaults
        _STATE["broken"] = True
    return out
