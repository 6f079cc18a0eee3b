"""What a worker process runs for the multi-process engines (Dask, local processes): a cached
:class:`Segmenter` built from the settings of the caller's, and the labels of one tile.

The settings are the caller's but for one torch thread per worker (the workers share the cores).
Labels are therefore exactly the local engine's (tested for both engines).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..core.errors import LidarInspectError
from ..core.pointcloud import PointCloud
from ._xy_tiles import BlockTile, predict_blocks
from .engine import Segmenter

__all__ = ["TileError", "settings_of", "worker_segmenter", "predict_tile", "predict_block_tile", "warm"]

_CACHE: dict[tuple, Segmenter] = {}


class TileError(LidarInspectError):
    """A tile failed in a worker even after its retries."""

    exit_code = 3


def settings_of(seg: Segmenter) -> dict[str, Any]:
    """The keyword arguments that rebuild ``seg`` in a worker, with one torch thread."""
    return {"model": seg.model_spec, "scene": seg.scene, "backend": seg.backend_name, "batch_size": seg.batch_size,
            "seed": seg.seed, "threads": 1, "frame_spacing": seg.frame_spacing, "tta": seg.tta, "refine": seg.refine,
            "shifts": seg.shifts, "block_stride": seg.block_stride, "frame_stride": seg.frame_stride, "knn": seg.knn,
            "kernels": seg.kernels, "context": seg.context}


def worker_segmenter(settings: dict[str, Any], scene: str) -> Segmenter:
    """This worker's :class:`Segmenter` for ``settings`` and ``scene`` (built once)."""
    key = (*sorted(settings.items()), scene)
    seg = _CACHE.get(key)
    if seg is None:
        seg = _CACHE[key] = Segmenter(**{**settings, "scene": settings["scene"] or scene})
    return seg


def warm(settings: dict[str, Any], scene: str) -> None:
    """Load the model for ``scene`` in this worker before its first tile arrives."""
    seg = worker_segmenter(settings, scene)
    seg.load(seg.scene or scene)


def predict_tile(settings: dict[str, Any], scene: str, xyz: np.ndarray, offset: np.ndarray,
                 fields: dict[str, np.ndarray]) -> tuple[np.ndarray, int, dict[str, float]]:
    """The labels of one tile along the track (labels, samples, seconds by stage)."""
    pred = worker_segmenter(settings, scene).predict(PointCloud(xyz, offset, fields=fields), scene=scene)
    return pred.labels, pred.samples, pred.seconds


def predict_block_tile(settings: dict[str, Any], scene: str, tile: BlockTile) -> tuple:
    """Labels and shared evidence of one x-y tile of a building."""
    return predict_blocks(worker_segmenter(settings, scene), scene, tile)
