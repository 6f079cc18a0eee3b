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
