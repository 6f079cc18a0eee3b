"""Cutting one tile of points into model samples that together hold every point.

Samples are drawn exactly as the training datasets draw evaluation samples (cover mode): a
window or block of n points gives ``ceil(n / points)`` chunks of one permutation, seeded by
``(seed, window start)`` — a property of the data, so a point's samples do not depend on how the
survey was split into tiles or chunks.

Shapes:
    xyz: (n, 3) float64 local coordinates of the tile; frame: (n,) int64.
    yields (idx (points,) int64 into the tile, center (3,) float64 local).
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np

from ..preprocess.tiling import (
    MAX_FRAME_STRIDE,
    SHIFT_RUN_WINDOWS,
    auto_frame_stride,
    block_edges,
    cover_chunk,
    frame_spacing,
    run_spans,
    shift_offsets,
    shifted_adaptive_windows,
    window_starts,
)
from ._plan import SamplingPlan

__all__ = ["window_samples", "block_samples", "block_grid", "window_tile_key"]


def _chunks(cand: np.ndarray, points: int, key: list[int]) -> Iterator[np.ndarray]:
    parts = max(1, -(-len(cand) // points))
    for part in range(parts):
        yield cand[cover_chunk(len(cand), points, part, np.random.default_rng(key))]


def window_tile_key(frame: np.ndarray, plan: SamplingPlan, tile_windows: int) -> np.ndarray:
    """The tile number of every point: aligned runs of ``tile_windows`` window widths (of each
    interleaved sub-survey: ``frame_stride`` times as many frames; 'auto': the largest stride's).
    With ``plan.shifts`` > 1, tiles are rounded up to whole runs of ``SHIFT_RUN_WINDOWS`` widths
    (of the sub-survey; 'auto': of the survey's frames): shifted passes keep only their blocks
    inside such a run, so none spans two tiles. A plan with a context stage (``plan.context``) is rounded
    the same way: the stage reads whole runs of ``SHIFT_RUN_WINDOWS`` widths of the survey's frames
    (:mod:`lidarinspect.models.context`)."""
    if plan.shifts > 1 or plan.context:
        unit = SHIFT_RUN_WINDOWS if plan.frame_stride != "auto" else SHIFT_RUN_WINDOWS // MAX_FRAME_STRIDE
        tile_windows = -(-tile_windows // unit) * unit
    return np.floor_divide(frame, plan.frames_per_window * _unit_strides(plan) * tile_windows)


def _unit_strides(plan: SamplingPlan) -> int:
    return MAX_FRAME_STRIDE if plan.frame_stride == "auto" else int(plan.frame_stride)


def _key(seed: int, m: int, r: int) -> list[int]:
    return [seed] if m == 1 else [seed, m, r]


def window_samples(xyz: np.ndarray, frame: np.ndarray, plan: SamplingPlan, seed: int) -> Iterator[tuple[np.ndarray, np.ndarray]]:
    """Samples of the frame windows of one tile (aligned windows: see ``preprocess.tiling``).
    With ``plan.frame_stride`` m > 1, the windows of each sub-survey f mod m = r, on frames f // m;
    with 'auto', m is decided for each aligned run of ``MAX_FRAME_STRIDE`` window widths from the
    frame spacing of its own points (so a tile, which holds whole runs, always decides alike); with
    shifts, the runs of one ``SHIFT_RUN_WINDOWS``-width run that got the same m are windowed together.
    Shifted passes (``plan.shifts``) keep only their windows inside such a span (see
    :func:`~lidarinspect.preprocess.tiling.shifted_adaptive_windows`)."""
    width = plan.frames_per_window
    if plan.frame_stride != "auto":  # runs of SHIFT_RUN_WINDOWS widths of each sub-survey (inside a tile)
        yield from _dealt(xyz, frame, np.arange(len(frame)), plan, int(plan.frame_stride), seed,
                          unit=width * SHIFT_RUN_WINDOWS)
        return
    for rows, m, span in _stride_spans(xyz, frame, plan):
        yield from _dealt(xyz, frame[rows], rows, plan, m, seed, span=span)


def _stride_spans(xyz: np.ndarray, frame: np.ndarray, plan: SamplingPlan) -> list[tuple[np.ndarray, int, tuple[int, int]]]:
    """'auto' frame stride: (rows, m, span) for each run of ``MAX_FRAME_STRIDE`` widths, stride m
    from its own frame spacing; with ``plan.shifts`` > 1 (tiles then hold whole runs of
    ``SHIFT_RUN_WINDOWS`` widths) the runs of one such run that got the same m, one after the other
    among those holding points, as one stretch. Without shifts, tiles are cut at any run, so each
    run is its own stretch (for m = 3 a stretch's windows straddle its runs' ends)."""
    run = plan.frames_per_window * MAX_FRAME_STRIDE
    per_group = SHIFT_RUN_WINDOWS // MAX_FRAME_STRIDE if plan.shifts > 1 else 1
    unit = frame // run
    order = np.argsort(unit, kind="stable")
    out: list[tuple[np.ndarray, int, tuple[int, int]]] = []
    last = None  # (group, m) of the stretch in out[-1]
    for rows in np.split(order, np.flatnonzero(np.diff(unit[order])) + 1):
        if len(rows) == 0:
            continue
        m = auto_frame_stride(frame_spacing(frame[rows], xyz[rows, 2]), plan.trained_spacing)
        k = int(unit[rows[0]])
        if last == (k // per_group, m):
            prev_rows, _, (lo, _) = out[-1]
            out[-1] = (np.concatenate([prev_rows, rows]), m, (lo, (k + 1) * run))
        else:
            out.append((rows, m, (k * run, (k + 1) * run)))
        last = (k // per_group, m)
    return out


def _dealt(xyz: np.ndarray, frame: np.ndarray, rows: np.ndarray, plan: SamplingPlan, m: int, seed: int,
           unit: int | None = None, span: tuple[int, int] | None = None) -> Iterator[tuple[np.ndarray, np.ndarray]]:
    """The windows of the points ``rows`` (frames ``frame``) dealt into ``m`` sub-surveys; ``span``:
    the one run (original frames) the rows lie in, or ``unit``: the rows' runs are the multiples of
    it in each sub-survey's frames."""
    for r in range(m):
        own = frame % m == r if m > 1 else slice(None)
        sub = None
        if span is not None:  # the run's frames g * m + r in [lo, hi), as sub-survey frames g
            sub = (-((r - span[0]) // m), (span[1] - 1 - r) // m + 1)
        yield from _frame_windows(xyz, frame[own] // m, rows[own], plan, _key(seed, m, r), unit, sub)


def _frame_windows(xyz: np.ndarray, frame: np.ndarray, rows: np.ndarray, plan: SamplingPlan, key: list[int],
                   unit: int | None = None, span: tuple[int, int] | None = None) -> Iterator[tuple[np.ndarray, np.ndarray]]:
    """Samples (indices ``rows[...]`` into ``xyz``) of the windows of the points ``rows`` with frames
    ``frame``: one pass per offset of ``plan.shifts`` (pass 0: the plain windows; the others only
    inside ``span``, or inside each run of ``unit`` frames)."""
    if len(frame) == 0:
        return
    perm = np.argsort(frame, kind="stable")
    order, fs = rows[perm], frame[perm]
    width = plan.frames_per_window
    for offset in shift_offsets(width, plan.shifts):
        if offset == 0:  # the plain windows never cross a run
            yield from _pass_windows(xyz, order, fs, plan, key, 0, None)
            continue
        parts = run_spans(fs, unit) if span is None and unit is not None else [(slice(None), span)]
        for part, run in parts:
            yield from _pass_windows(xyz, order[part], fs[part], plan, key, offset, run)


def _pass_windows(xyz: np.ndarray, order: np.ndarray, fs: np.ndarray, plan: SamplingPlan, key: list[int],
                  offset: int, span: tuple[int, int] | None) -> Iterator[tuple[np.ndarray, np.ndarray]]:
    """The samples of one pass's windows over the sorted frames ``fs`` (points ``order``); ``span``:
    keep only the blocks inside it (a shifted pass over one run)."""
    width = plan.frames_per_window
    if plan.adaptive:
        ranges = shifted_adaptive_windows(fs, width, plan.points, offset, span)
    else:  # align fixed windows on multiples of the width (less the offset) too
        first = int(fs[0]) - (int(fs[0]) + offset) % width
        starts = window_starts(first, int(fs[-1]), width, int(plan.stride or width))
        ranges = [(int(s), int(s) + width) for s in starts]
        if span is not None:
            ranges = [(a, b) for a, b in ranges if a >= span[0] and b <= span[1]]
    for f0, f1 in ranges:
        lo, hi = np.searchsorted(fs, [f0, f1], "left")
        if hi <= lo:
            continue
        cand = order[lo:hi]
        center = xyz[cand].mean(axis=0)
        if plan.recenter == "travel":
            center[:2] = 0.0
        for idx in _chunks(cand, plan.points, [*key, f0, offset] if offset else [*key, f0]):
            yield idx, center


def block_grid(lo: np.ndarray, hi: np.ndarray, plan: SamplingPlan) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(x0, x1, y0, y1): the edges of the scene's blocks (inclusive at both ends)."""
    size, stride = plan.block_size, float(plan.stride or plan.block_size)
    x0, x1 = block_edges(float(lo[0]), float(hi[0]), size, stride)
    y0, y1 = block_edges(float(lo[1]), float(hi[1]), size, stride)
    return x0, x1, y0, y1


def block_samples(xyz: np.ndarray, lo: np.ndarray, hi: np.ndarray, plan: SamplingPlan, seed: int,
                  blocks: tuple[int, int, int, int] | None = None) -> Iterator[tuple[np.ndarray, np.ndarray]]:
    """Samples of the x-y blocks of one tile; ``lo``/``hi``: the whole scene's local bounds (the
    block grid and the floor height come from the scene, not the tile). ``blocks``: (i0, i1, j0,
    j1), only the blocks i0 ≤ i < i1 along x and j0 ≤ j < j1 along y (an x-y tile's own blocks);
    the tile must then hold every point of those blocks, in input order."""
    if len(xyz) == 0:
        return
    x0, x1, y0, y1 = block_grid(lo, hi, plan)
    i0, i1, j0, j1 = blocks if blocks is not None else (0, len(x0), 0, len(y0))
    order = np.argsort(xyz[:, 0], kind="stable")
    xs = xyz[order, 0]
    for i in range(i0, min(i1, len(x0))):
        xa, xb = x0[i], x1[i]
        a, b = np.searchsorted(xs, [xa, xb], "left")[0], np.searchsorted(xs, xb, "right")
        if b <= a:
            continue
        strip = order[a:b]
        ys = xyz[strip, 1]
        for j in range(j0, min(j1, len(y0))):
            ya, yb = y0[j], y1[j]
            cand = strip[(ys >= ya) & (ys <= yb)]
            if len(cand) == 0:
                continue
            center = np.array([(xa + xb) / 2, (ya + yb) / 2, lo[2]])
            for idx in _chunks(np.sort(cand), plan.points, [seed, i, j]):
                yield idx, center
