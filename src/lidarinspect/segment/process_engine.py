"""The process engine: label a survey's tiles in worker processes on this machine.

>>> with ProcessTiles(seg, workers=2) as engine:         # two worker processes, one thread each
...     summary = segment_file("survey.laz", "out.laz", seg=seg, engine=engine)   # doctest: +SKIP

Each worker builds (once) a :class:`Segmenter` from the caller's settings with one torch thread, so
its labels are exactly the local engine's (tested). On a 2-core CPU two single-threaded workers
get through more samples than one process using both cores: RobotNet runs as ~1,200 small
kernels per batch, and torch's intra-op threads split each of them (fork, join, and the Python
between the kernels runs on one core). ``benchmarks/segment_bench.py --processes`` measures it.
The workers start (spawn, import, load the model) while this process reads the first chunk.
A tile whose task raises is submitted again ``retries`` times, then raises :class:`TileError`
naming the tile; a worker that dies takes the pool with it, also a :class:`TileError`.
"""

from __future__ import annotations

import multiprocessing
import os
from collections.abc import Iterator
from concurrent.futures import Future, ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from contextlib import contextmanager
from typing import Any

from ..core.errors import ParameterError
from ..core.pointcloud import PointCloud
from ._workers import TileError, predict_block_tile, predict_tile, settings_of, warm
from ._xy_tiles import BlockTile
from .engine import Segmenter

__all__ = ["ProcessTiles", "TileError", "default_workers"]


def default_workers() -> int:
    """One worker per core this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


#: what a worker's OpenMP / BLAS runtimes read when they load: one thread each. torch's
#: set_num_threads(1) does not reach the kernels of an AOTInductor package (torch-aot), whose
#: OpenMP regions otherwise take every core in every worker (the 16 km benchmark survey took
#: 122.49 s with torch-aot in 2 workers that way, 54.15 s with eager PyTorch)
_CHILD_ENV = {"OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1"}


@contextmanager
def _single_threaded_children() -> Iterator[None]:
    """``os.environ`` with :data:`_CHILD_ENV` while worker processes are spawned, then as before."""
    saved = {k: os.environ.get(k) for k in _CHILD_ENV}
    os.environ.update(_CHILD_ENV)
    try:
        yield
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


#: what :meth:`ProcessTiles.submit` returns: the task's future, and the call to repeat on a retry
_Handle = tuple[Future, Any, tuple]


class ProcessTiles:
    """Submits tiles to ``workers`` worker processes (spawned, one torch thread each); use as a
    context manager so the workers are shut down."""

    name = "processes"
    #: frame windows per tile: a quarter of the local engine's, so the workers share the survey's
    #: tiles out evenly (the last one no longer keeps one worker busy while the others wait)
    tile_windows = 16

    def __init__(self, seg: Segmenter, workers: int | None = None, retries: int = 1, scene: str = "catenary") -> None:
        workers = default_workers() if workers is None else workers
        if not isinstance(workers, int) or workers < 1 or retries < 0:
            raise ParameterError(f"workers must be >= 1 and retries >= 0, got {workers!r}, {retries!r}")
        self.settings, self.scene, self.retries, self.workers = settings_of(seg), scene, retries, workers
        self._pool = ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("spawn"))
        self.failed: list[Any] = []
        # one warm-up task per worker: the pool spawns a process per task submitted while none is
        # idle, so the workers start here, with this environment
        with _single_threaded_children():
            for _ in range(workers):
                self._pool.submit(warm, self.settings, scene)

    def _submit(self, fn: Any, *args: Any) -> _Handle:
        return self._pool.submit(fn, *args), fn, args

    def submit(self, key: int, cloud: PointCloud) -> _Handle:
        return self._submit(predict_tile, self.settings, self.scene, cloud.xyz, cloud.offset, dict(cloud.fields))

    def submit_blocks(self, key: tuple[int, int], scene: str, tile: BlockTile) -> tuple[tuple[int, int], _Handle]:
        return key, self._submit(predict_block_tile, self.settings, scene, tile)

    def result(self, key: Any, handle: _Handle) -> Any:
        """The tile's result; a task that raised is sent again up to ``retries`` times."""
        future, fn, args = handle
        for attempt in range(self.retries + 1):
            if attempt:
                future = self._pool.submit(fn, *args)
            try:
                return future.result()
            except BrokenProcessPool as exc:
                self.failed.append(key)
                raise TileError(f"tile {key} failed: a worker process died ({exc}); the pool is closed") from exc
            except Exception as exc:  # noqa: BLE001 - any worker-side failure becomes a typed, named error
                error = exc
        self.failed.append(key)
        raise TileError(f"tile {key} failed in a worker process after {self.retries} retries: "
                        f"{type(error).__name__}: {error}") from error

    def result_blocks(self, handle: tuple[tuple[int, int], _Handle]) -> Any:
        return self.result(handle[0], handle[1])

    def close(self) -> None:
        self._pool.shutdown(wait=True, cancel_futures=True)

    def __enter__(self) -> ProcessTiles:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()
