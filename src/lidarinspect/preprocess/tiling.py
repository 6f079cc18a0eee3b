"""Cutting surveys into model-sized pieces: frame windows along the track, blocks in x-y, and
the chunks that cover every point of a piece. Pure functions of numbers, shared by the training
datasets (:mod:`lidarinspect.data`) and survey segmentation (:mod:`lidarinspect.segment`), so
both cut a survey the same way.

Shapes:
    frames: (n,) int sorted frame numbers of the points (one per point, repeats allowed).
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["adaptive_windows", "window_starts", "block_edges", "cover_chunk", "frame_spacing", "auto_frame_stride",
           "MAX_FRAME_STRIDE"]

#: the largest frame stride ``auto_frame_stride`` picks
MAX_FRAME_STRIDE = 4


def frame_spacing(frames: np.ndarray, travel: np.ndarray) -> float | None:
    """Median travel (m) between consecutive frames, from each frame's mean ``travel`` (eq. 7's z);
    None with fewer than two frames. Shapes: frames (n,) int, travel (n,) float."""
    ids, inv = np.unique(np.asarray(frames).astype(np.int64), return_inverse=True)
    if len(ids) < 2:
        return None
    z = np.bincount(inv, weights=np.asarray(travel, np.float64)) / np.bincount(inv)
    return float(np.median(np.diff(z) / np.diff(ids)))


def auto_frame_stride(spacing: float | None, trained: float | None) -> int:
    """The frame stride that suits a survey whose frames are ``spacing`` m apart, for a model
    trained on frames ``trained`` m apart: the largest m (at most :data:`MAX_FRAME_STRIDE`) whose
    sub-surveys have frames at most 0.9 × ``trained`` apart, else 1 (the rule
    ``benchmarks/density_bench.py`` measured for robotnet-catenary: 4 cm learnt; 1 from 2 cm up,
    2 at 1.6 cm, 3 at 1.0–1.2 cm). 1 when either spacing is unknown."""
    if not spacing or not trained or spacing <= 0 or trained <= 0:
        return 1
    return int(min(MAX_FRAME_STRIDE, max(1, math.floor(0.9 * trained / spacing + 1e-6))))


def adaptive_windows(frames: np.ndarray, width: int, budget: int) -> list[tuple[int, int]]:
    """Non-overlapping ``[f0, f1)`` frame ranges covering every frame in ``frames`` (the sorted
    frame of every point). Frames are first cut into aligned blocks ``[k·width, (k+1)·width)``;
    each block is then cut greedily: a window ends before the frame that would take it past
    ``budget`` points (a single frame holding more is a window of its own).

    Every window lies inside one aligned block, so the windows of a survey do not depend on where
    a tile or a file starts, as long as it starts at a multiple of ``width``."""
    ids, counts = np.unique(frames, return_counts=True)
    out: list[tuple[int, int]] = []
    start, held, block = int(ids[0]), 0, int(ids[0]) // width
    for f, c in zip(ids.tolist(), counts.tolist(), strict=True):
        if held and (held + c > budget or f // width != block):
            out.append((start, min(f, (block + 1) * width)))
            start, held = f, 0
        block = f // width
        held += c
    out.append((start, (block + 1) * width))
    return out


def window_starts(first: int, last: int, width: int, stride: int) -> np.ndarray:
    """Integer starts ``first, first + stride, ...`` plus ``last - width + 1`` so that
    ``[s, s + width)`` windows cover ``first..last``."""
    if last - first + 1 <= width:
        return np.array([first], dtype=np.int64)
    starts = np.arange(first, last - width + 2, stride, dtype=np.int64)
    if starts[-1] + width <= last:
        starts = np.append(starts, last - width + 1)
    return starts


def block_edges(lo: float, hi: float, size: float, stride: float) -> tuple[np.ndarray, np.ndarray]:
    """(starts, ends) of the blocks along one axis covering ``[lo, hi]``.

    With ``stride <= size`` consecutive blocks touch or overlap exactly (no gap from
    rounding); the last block ends at ``hi``.
    """
    if hi - lo <= size:
        return np.array([lo]), np.array([max(hi, lo + size)])
    n = math.ceil((hi - lo - size) / stride - 1e-9)
    starts = lo + np.arange(n + 1) * stride
    starts[-1] = hi - size
    ends = starts + size
    if stride <= size:
        ends[:-1] = np.maximum(ends[:-1], starts[1:])
    ends[-1] = hi
    return starts, ends


def cover_chunk(n: int, points: int, part: int, rng: np.random.Generator) -> np.ndarray:
    """Chunk ``part`` of a permutation of ``range(n)`` drawn from ``rng``, cut into chunks of
    ``points`` (the last topped up with the permutation's first points, cyclically if n < points): the
    ``ceil(n / points)`` chunks of one permutation hold every index at least once."""
    perm = rng.permutation(n)
    chunk = perm[part * points:(part + 1) * points]
    if len(chunk) < points:
        chunk = np.concatenate([chunk, np.resize(perm, points - len(chunk))])  # cyclic top-up
    return chunk.astype(np.int64)
