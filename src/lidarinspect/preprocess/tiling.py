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
           "shift_offsets", "shifted_adaptive_windows", "run_spans", "MAX_FRAME_STRIDE", "MAX_SHIFTS",
           "SHIFT_RUN_WINDOWS"]

#: the largest frame stride ``auto_frame_stride`` picks
MAX_FRAME_STRIDE = 4
#: ``auto`` keeps each sub-survey's frames at most this × the model's training spacing apart (the
#: 5 % absorbs the spread of a measured median spacing: a 0.5 m/s survey's 2 cm frames, dealt in two,
#: are the 4 cm a 1 m/s model learnt)
AUTO_SPACING_SLACK = 1.05

#: the most window passes ``shift_offsets`` gives (``segment --shifts``)
MAX_SHIFTS = 8

#: shifted passes keep only their blocks inside aligned runs of this many window widths (a multiple
#: of ``MAX_FRAME_STRIDE``; tiles hold whole runs), so a tile never needs its neighbours' points:
#: one block in 16 of each shifted pass is left out (stop 36 cut at 4 widths: one in 4)
SHIFT_RUN_WINDOWS = 16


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
    sub-surveys have frames at most :data:`AUTO_SPACING_SLACK` × ``trained`` apart, else 1 (the rule
    ``benchmarks/density_bench.py`` measured for robotnet-catenary, 4 cm learnt, on two surveys in
    stop 40: 1 at 2.8 cm and up, 2 at 1.6–2.0 cm, 3 at 1.2 cm, 4 at 1.0 cm). 1 when either spacing
    is unknown."""
    if not spacing or not trained or spacing <= 0 or trained <= 0:
        return 1
    return int(min(MAX_FRAME_STRIDE, max(1, math.floor(AUTO_SPACING_SLACK * trained / spacing + 1e-6))))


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


def shift_offsets(width: int, shifts: int) -> list[int]:
    """The frame offsets of ``shifts`` window passes, spread evenly over one window width:
    ``round(i * width / shifts)`` for i < shifts (pass 0 is the plain windows). A point gets one
    sample per pass, each cut at other frames, so it is labelled from other neighbourhoods."""
    if isinstance(shifts, bool) or not isinstance(shifts, int) or not 1 <= shifts <= min(MAX_SHIFTS, width):
        raise ValueError(f"shifts must be a whole number in 1..{min(MAX_SHIFTS, width)}, got {shifts!r}")
    return sorted({int(round(i * width / shifts)) for i in range(shifts)})


def shifted_adaptive_windows(frames: np.ndarray, width: int, budget: int, offset: int,
                             span: tuple[int, int] | None = None) -> list[tuple[int, int]]:
    """:func:`adaptive_windows` with its aligned blocks moved ``offset`` frames earlier:
    ``[k·width - offset, (k+1)·width - offset)``. ``offset`` 0 gives the plain windows. With
    ``span`` ``(lo, hi)`` (``frames`` all inside it: one run of a tile), only the windows of blocks
    wholly inside the span are kept: a block that reaches past it would be cut to a part window,
    which the model labels worse than no window, so its frames get no sample from this pass."""
    if offset == 0:
        return adaptive_windows(frames, width, budget)
    ranges = [(a - offset, b - offset) for a, b in adaptive_windows(np.asarray(frames) + offset, width, budget)]
    if span is None:
        return ranges
    lo, hi = span
    inside = []
    for a, b in ranges:
        block = (a + offset) // width * width - offset
        if block >= lo and block + width <= hi:
            inside.append((a, b))
    return inside


def run_spans(frames: np.ndarray, unit: int) -> list[tuple[slice, tuple[int, int]]]:
    """The runs ``[j·unit, (j+1)·unit)`` of sorted ``frames``: (slice into ``frames``, span) each."""
    frames = np.asarray(frames)
    if frames.size == 0:
        return []
    cuts = np.flatnonzero(np.diff(frames // unit)) + 1
    bounds = [0, *cuts.tolist(), len(frames)]
    out = []
    for a, b in zip(bounds[:-1], bounds[1:], strict=True):
        j = int(frames[a]) // unit
        out.append((slice(a, b), (j * unit, (j + 1) * unit)))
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
