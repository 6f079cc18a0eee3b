"""The Dask engine: label the tiles of a survey on a Dask cluster.

>>> with DaskTiles(seg) as engine:                       # a LocalCluster of 2 worker processes
...     summary = segment_file("survey.laz", "out.laz", seg=seg, engine=engine)   # doctest: +SKIP
>>> DaskTiles(seg, scheduler="tcp://10.0.0.5:8786")      # an existing cluster   # doctest: +SKIP

Each tile is one task: the worker builds (and caches) a :class:`Segmenter` from the same
settings, so its labels are exactly the local engine's. A task that fails is retried
``retries`` times; a tile that still fails raises :class:`TileError` naming the tile's frames.
The model must be reachable from the workers: a shipped name, or a checkpoint path they can read.
Workers of your own cluster run fastest without Dask's default ``MALLOC_TRIM_THRESHOLD_``
(set ``distributed.nanny.pre-spawn-environ`` without it; the LocalCluster here does).
"""

from __future__ import annotations

from typing import Any

from ..core.errors import MissingDependency, ParameterError
from ..core.pointcloud import PointCloud
from ._workers import TileError, predict_block_tile, predict_tile, settings_of
from ._xy_tiles import BlockTile
from .engine import Segmenter

__all__ = ["DaskTiles", "TileError"]


class DaskTiles:
    """Submits tiles to a Dask cluster (a new LocalCluster of ``workers`` processes when no
    ``scheduler`` address is given); use as a context manager to shut the cluster down."""

    name = "dask"
    #: frame windows per tile (as the process engine: small enough to share out among the workers)
    tile_windows = 16

    def __init__(self, seg: Segmenter, scheduler: str | None = None, workers: int = 2, retries: int = 2,
                 scene: str = "catenary") -> None:
        try:
            from dask.distributed import Client, LocalCluster
        except ImportError:
            raise MissingDependency("dask[distributed]", "dask", "the Dask engine (--engine dask)") from None
        if workers < 1 or retries < 0:
            raise ParameterError(f"workers must be >= 1 and retries >= 0, got {workers}, {retries}")
        self.settings, self.scene, self.retries, self.workers = settings_of(seg), scene, retries, workers
        self._cluster = None
        if scheduler:
            self.client = Client(scheduler, timeout="30s")
        else:
            import dask

            # one thread per worker process (OpenMP / MKL too), and NOT Dask's default
            # MALLOC_TRIM_THRESHOLD_=65536: it fixes glibc's mmap threshold at 128 KiB, so every
            # tensor of the network is a fresh mmap + page faults — 1.75x slower per batch
            environ = {"OMP_NUM_THREADS": 1, "MKL_NUM_THREADS": 1, "OPENBLAS_NUM_THREADS": 1}
            with dask.config.set({"distributed.nanny.pre-spawn-environ": environ}):
                self._cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                             dashboard_address=None, silence_logs=40)
            self.client = Client(self._cluster)
        self.failed: list[int] = []

    def submit(self, key: int, cloud: PointCloud) -> Any:
        return self.client.submit(predict_tile, self.settings, self.scene, cloud.xyz, cloud.offset,
                                  dict(cloud.fields), retries=self.retries, key=f"lidarinspect-tile-{key}-{id(cloud)}",
                                  pure=False)

    def submit_blocks(self, key: tuple[int, int], scene: str, tile: BlockTile) -> Any:
        future = self.client.submit(predict_block_tile, self.settings, scene, tile, retries=self.retries,
                                    key=f"lidarinspect-xy-tile-{key[0]}-{key[1]}-{id(tile)}", pure=False)
        return key, future

    def result(self, key: Any, handle: Any) -> Any:
        try:
            return handle.result()
        except Exception as exc:  # noqa: BLE001 - any worker-side failure becomes a typed, named error
            self.failed.append(key)
            raise TileError(f"tile {key} failed on the cluster after {self.retries} retries: "
                            f"{type(exc).__name__}: {exc}") from exc

    def result_blocks(self, handle: tuple[tuple[int, int], Any]) -> Any:
        return self.result(handle[0], handle[1])

    def close(self) -> None:
        self.client.close()
        if self._cluster is not None:
            self._cluster.close()

    def __enter__(self) -> DaskTiles:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()
