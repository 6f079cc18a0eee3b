"""The tiling helpers shared by datasets and segmentation."""

import numpy as np
import pytest

from lidarinspect.preprocess.tiling import block_edges, cover_chunk


@pytest.mark.parametrize(("n", "points"), [(10, 4), (12, 4), (3, 8), (1000, 512)])
def test_cover_chunks_hold_every_index(n, points):
    parts = max(1, -(-n // points))
    seen = np.zeros(n, bool)
    for part in range(parts):
        chunk = cover_chunk(n, points, part, np.random.default_rng([7, 1]))
        assert chunk.shape == (points,) and chunk.min() >= 0 and chunk.max() < n
        seen[chunk] = True
    assert seen.all()
    # the same generator state gives the same permutation, so the parts fit together
    a = cover_chunk(n, points, 0, np.random.default_rng([7, 1]))
    assert np.array_equal(a, cover_chunk(n, points, 0, np.random.default_rng([7, 1])))


def test_block_edges_cover_the_range_without_gaps():
    starts, ends = block_edges(0.0, 5.3, 2.0, 2.0)
    assert starts[0] == 0.0 and ends[-1] == 5.3
    assert np.all(ends[:-1] >= starts[1:])


def test_adaptive_windows_do_not_depend_on_where_a_tile_starts():
    from lidarinspect.preprocess.tiling import adaptive_windows

    rng = np.random.default_rng(5)
    counts = rng.integers(0, 40, 500)
    frames = np.repeat(np.arange(500), counts)
    full = adaptive_windows(frames, 20, 100)
    for a, b in full:
        assert a // 20 == (b - 1) // 20  # inside one aligned block
    for tile_start in (0, 60, 240):
        part = adaptive_windows(frames[(frames >= tile_start) & (frames < tile_start + 200)], 20, 100)
        assert part == [w for w in full if tile_start <= w[0] < tile_start + 200]


def test_shifted_windows_are_offset_passes_of_whole_blocks_inside_runs():
    from lidarinspect.preprocess.tiling import (
        adaptive_windows,
        run_spans,
        shift_offsets,
        shifted_adaptive_windows,
    )

    assert shift_offsets(60, 1) == [0] and shift_offsets(60, 2) == [0, 30] and shift_offsets(60, 4) == [0, 15, 30, 45]
    assert shift_offsets(10, 3) == [0, 3, 7]
    for bad in (0, 9, 2.0, True):
        with pytest.raises(ValueError, match="shifts"):
            shift_offsets(60, bad)
    with pytest.raises(ValueError, match="shifts"):
        shift_offsets(4, 5)  # more passes than frames in a window
    rng = np.random.default_rng(5)
    frames = np.repeat(np.arange(400), rng.integers(0, 12, 400))
    runs = run_spans(frames, 80)
    assert [span for _, span in runs] == [(0, 80), (80, 160), (160, 240), (240, 320), (320, 400)]
    assert all(frames[part].min() >= lo and frames[part].max() < hi for part, (lo, hi) in runs)
    assert shifted_adaptive_windows(frames, 20, 100, 0) == adaptive_windows(frames, 20, 100)  # pass 0 is plain
    free = shifted_adaptive_windows(frames, 20, 100, 10)
    assert free[0][0] == 0 and all(0 < b - a <= 20 for a, b in free)  # blocks [20k - 10, 20k + 10)
    plain_ends = {b for _, b in adaptive_windows(frames, 20, 100)}
    covered = np.zeros(400, int)
    for part, span in runs:
        wins = shifted_adaptive_windows(frames[part], 20, 100, 10, span)
        for a, b in wins:
            block = (a + 10) // 20 * 20 - 10
            assert span[0] <= block and block + 20 <= span[1] and block <= a < b <= block + 20
            covered[a:b] += 1
        assert [w for w in free if span[0] + 10 <= w[0] < span[1] - 10] == wins  # the whole blocks, as cut freely
    present = np.unique(frames)
    assert covered.max() == 1 and (covered[present] == 1).mean() > 0.7  # the run ends get no window of this pass
    assert (covered[present[(present % 80 >= 10) & (present % 80 < 70)]] == 1).all()
    assert any(a < e < b for part, span in runs for a, b in shifted_adaptive_windows(frames[part], 20, 100, 10, span)
               for e in plain_ends)  # they straddle the plain windows' edges
