"""Buildings of any size: x-y tiles of whole blocks, spilled to disk, labelled one at a time.

The block grid comes from the whole scene (first pass: the bounds). A tile is ``tile_blocks`` ×
``tile_blocks`` blocks of that grid; the second pass appends every point to the file of each tile
whose x-y range holds it (a point on a shared block edge, or inside overlapping blocks, goes to
two or four). Each tile is then read back and cut into exactly the samples its own blocks give
in the whole scene (same grid, same seeded cover chunks), so the labels equal those of labelling
the building in memory. A point held by several tiles sums its log-probabilities over them.

Memory: one tile's points and evidence, plus one byte per point and the evidence of the few
points shared by tiles. Disk: the points once more, in a temporary folder removed at the end.

Shapes: labels (n,) uint8, input order.
"""

from __future__ import annotations

import math
import os
import tempfile
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..core.errors import ParameterError
from ..core.pointcloud import PointCloud
from ..core.schema import IGNORE
from ._samples import block_grid, block_samples
from .engine import Segmenter

__all__ = ["label_xy_tiles", "predict_blocks", "BlockTile"]


@dataclass
class BlockTile:
    """One x-y tile to label: its points, the scene bounds, its blocks and which points it shares."""

    cloud: PointCloud
    lo: np.ndarray
    hi: np.ndarray
    blocks: tuple[int, int, int, int]
    shared: np.ndarray  # (n,) bool: the point also lies in another tile


def predict_blocks(seg: Segmenter, scene: str, tile: BlockTile,
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray, int, dict[str, float]]:
    """(labels, log-probabilities and votes of the shared points, samples, seconds) of one tile."""
    _ckpt, _backend, plan = seg.load(scene)
    cloud = tile.cloud
    pred = seg.predict(cloud, bounds=(tile.lo, tile.hi), scene=scene,
                       samples=block_samples(cloud.xyz, tile.lo, tile.hi, plan, seg.seed, blocks=tile.blocks))
    return pred.labels, pred.logp[tile.shared], pred.votes[tile.shared], pred.samples, pred.seconds


def _bounds(chunks: Iterator[PointCloud]) -> tuple[np.ndarray, np.ndarray, int, dict[str, tuple]]:
    lo, hi, n, dtypes = np.full(3, np.inf), np.full(3, -np.inf), 0, {}
    for chunk in chunks:
        if len(chunk) == 0:
            continue
        lo, hi = np.minimum(lo, chunk.xyz.min(axis=0)), np.maximum(hi, chunk.xyz.max(axis=0))
        n += len(chunk)
        dtypes = dtypes or {k: (np.asarray(v).dtype, np.asarray(v).shape[1:]) for k, v in chunk.fields.items()}
    return lo, hi, n, dtypes


def _ranges(edges0: np.ndarray, edges1: np.ndarray, per_tile: int) -> tuple[np.ndarray, np.ndarray]:
    """(start, end) coordinate of each tile along one axis: the union of its blocks."""
    count = math.ceil(len(edges0) / per_tile)
    first = np.arange(count) * per_tile
    last = np.minimum(first + per_tile, len(edges0)) - 1
    return edges0[first], np.maximum.accumulate(edges1)[last]


def _span(v: np.ndarray, start: np.ndarray, end: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """First and last tile whose (inclusive) range holds each value."""
    first = np.searchsorted(end, v, "left")
    last = np.searchsorted(start, v, "right") - 1
    return np.minimum(first, len(start) - 1), np.maximum(last, 0)


def label_xy_tiles(read: Callable[[], Iterator[PointCloud]], seg: Segmenter, scene: str, tile_blocks: int = 16,
                   on_points: Callable[[int], None] | None = None, workdir: str | os.PathLike | None = None,
                   engine: Any = None) -> tuple[np.ndarray, dict[str, float], int]:
    """Labels of a block-sampled scene read twice through ``read()`` (a fresh chunk iterator each call).

    ``engine``: None (this process) or a Dask engine (its ``submit_blocks`` returns a future).
    Returns (labels (n,) uint8 in input order, seconds by stage, samples).
    """
    ckpt, _backend, plan = seg.load(scene)
    if plan.kind != "blocks":
        raise ParameterError(f"x-y tiles cut blocks; the model '{ckpt.model_name}' wants {plan.kind}")
    if tile_blocks < 1:
        raise ParameterError(f"tile_blocks must be >= 1, got {tile_blocks}")
    lo, hi, n, dtypes = _bounds(read())
    labels = np.full(n, IGNORE, dtype=np.uint8)
    seconds = {"prepare": 0.0, "model": 0.0, "fuse": 0.0}
    if n == 0:
        return labels, seconds, 0
    x0, x1, y0, y1 = block_grid(lo, hi, plan)
    tx0, tx1 = _ranges(x0, x1, tile_blocks)
    ty0, ty1 = _ranges(y0, y1, tile_blocks)
    keep = [f for f in plan.features if f not in ("xyz", "room_xyz") and f in dtypes]
    record = np.dtype([("i", "<i8"), ("xyz", "<f8", (3,)), *[(f, *dtypes[f]) for f in keep]])  # rgb: (3,)
    with tempfile.TemporaryDirectory(prefix="lidarinspect-tiles-", dir=workdir) as tmp:
        tiles, shared_idx, offset = _spill(read(), Path(tmp), record, keep, (tx0, tx1, ty0, ty1))
        shared_logp = np.zeros((len(shared_idx), len(ckpt.schema)), dtype=np.float32)
        shared_votes = np.zeros(len(shared_idx), dtype=np.int32)
        samples = 0
        pending: list[tuple[np.ndarray, np.ndarray, Any]] = []

        def collect(index: np.ndarray, shared: np.ndarray, handle: Any) -> None:
            nonlocal samples
            lab, logp, votes, count, secs = engine.result_blocks(handle) if engine is not None else handle
            labels[index[~shared]] = lab[~shared]
            pos = np.searchsorted(shared_idx, index[shared])
            shared_logp[pos] += logp
            shared_votes[pos] += votes
            samples += count
            for k, v in secs.items():
                seconds[k] += v
            if on_points is not None:
                on_points(int((~shared).sum()))

        for a, b in sorted(tiles):
            path = Path(tmp) / f"{a}_{b}.bin"
            rec = np.fromfile(path, dtype=record)
            path.unlink()
            rec = rec[np.argsort(rec["i"], kind="stable")]
            pos = np.minimum(np.searchsorted(shared_idx, rec["i"]), max(len(shared_idx) - 1, 0))
            shared = shared_idx[pos] == rec["i"] if len(shared_idx) else np.zeros(len(rec), bool)
            tile = BlockTile(PointCloud(rec["xyz"], offset, fields={f: rec[f] for f in keep}), lo, hi,
                             (a * tile_blocks, (a + 1) * tile_blocks, b * tile_blocks, (b + 1) * tile_blocks), shared)
            handle = engine.submit_blocks((a, b), scene, tile) if engine is not None else predict_blocks(seg, scene, tile)
            pending.append((rec["i"], shared, handle))
            while pending and (engine is None or len(pending) > 2 * getattr(engine, "workers", 1)):
                collect(*pending.pop(0))
        while pending:
            collect(*pending.pop(0))
    if len(shared_idx):
        ids = np.array([c.id for c in ckpt.schema.classes], dtype=np.uint8)
        labels[shared_idx] = np.where(shared_votes > 0, ids[np.argmax(shared_logp, axis=1)], IGNORE)
        if on_points is not None:
            on_points(len(shared_idx))
    return labels, seconds, samples


def _spill(chunks: Iterator[PointCloud], folder: Path, record: np.dtype, keep: list[str],
           ranges: tuple[np.ndarray, ...]) -> tuple[set[tuple[int, int]], np.ndarray, Any]:
    """Append every point to the file of each tile whose x-y range holds it; returns the tiles,
    the sorted indices of points held by several tiles, and the chunks' offset."""
    tx0, tx1, ty0, ty1 = ranges
    tiles: set[tuple[int, int]] = set()
    shared: list[np.ndarray] = []
    start, offset = 0, None
    for chunk in chunks:
        m = len(chunk)
        if m == 0:
            continue
        offset = chunk.offset if offset is None else offset
        rec = np.empty(m, dtype=record)
        rec["i"] = np.arange(start, start + m)
        rec["xyz"] = chunk.xyz
        for f in keep:
            rec[f] = np.asarray(chunk.fields[f]).reshape(m, *record[f].shape)
        a_first, a_last = _span(chunk.xyz[:, 0], tx0, tx1)
        b_first, b_last = _span(chunk.xyz[:, 1], ty0, ty1)
        multi = (a_last > a_first) | (b_last > b_first)
        if multi.any():
            shared.append(rec["i"][multi])
        for da in range(int((a_last - a_first).max()) + 1):
            for db in range(int((b_last - b_first).max()) + 1):
                sel = np.flatnonzero((a_first + da <= a_last) & (b_first + db <= b_last))
                key = (a_first[sel] + da) * len(ty0) + (b_first[sel] + db)
                order = np.argsort(key, kind="stable")
                cuts = np.flatnonzero(np.diff(key[order])) + 1
                for grp in np.split(sel[order], cuts):
                    if len(grp) == 0:
                        continue
                    tile = (int(a_first[grp[0]] + da), int(b_first[grp[0]] + db))
                    tiles.add(tile)
                    with open(folder / f"{tile[0]}_{tile[1]}.bin", "ab") as fh:
                        rec[grp].tofile(fh)
        start += m
    return tiles, (np.unique(np.concatenate(shared)) if shared else np.zeros(0, np.int64)), offset
