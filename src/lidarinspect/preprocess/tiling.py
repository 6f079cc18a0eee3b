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

__all__ = ["adaptive_windows", "window_starts", "block_edges", "cover_chunk"]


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
