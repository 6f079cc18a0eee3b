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
