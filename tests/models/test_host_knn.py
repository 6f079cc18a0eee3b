"""The KD-tree kNN rows (``models.host_knn``) are RobotNet's own rows, ties in a fixed order."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from lidarinspect.models import create_model
from lidarinspect.models.host_knn import kdtree_rows
from lidarinspect.models.segments import distinct_neighbours, distinct_rows


@pytest.fixture(scope="module")
def net():
    torch.manual_seed(0)
    return create_model("robotnet", num_classes=8, in_channels=3).eval()


def test_rows_equal_the_models_own_search_without_ties(net):
    rng = np.random.default_rng(0)
    sizes = [300, 17, 5, 120]  # 5 < k: padded with the farthest found, as RobotNet.neighbours pads
    xyz = (rng.random((sum(sizes), 3)) * [6.0, 8.0, 40.0]).astype(np.float32)
    bounds = np.concatenate([[0], np.cumsum(sizes)])
    got = kdtree_rows(xyz, bounds, net.k)
    assert got.shape == (len(xyz), net.k) and got.dtype == np.int64
    for lo, hi in zip(bounds[:-1], bounds[1:], strict=True):
        own = net.neighbours(torch.from_numpy(xyz[lo:hi])[None])[0].numpy() + lo
        np.testing.assert_array_equal(got[lo:hi], own)
    assert np.all(got[:, 0] == np.arange(len(xyz)))  # every point its own nearest


def test_equal_distances_come_lower_index_first_whatever_the_neighbouring_samples():
    grid = np.stack(np.meshgrid(*[np.arange(4.0)] * 3, indexing="ij"), -1).reshape(-1, 3).astype(np.float32)
    rows = kdtree_rows(grid, np.array([0, len(grid)]), 16)
    d = ((grid[rows] - grid[:, None]) ** 2).sum(-1)
    assert np.all(np.diff(d, axis=1) >= 0)  # nearest first
    tie = d[:, 1:] == d[:, :-1]
    assert tie.any() and np.all(rows[:, 1:][tie] > rows[:, :-1][tie])  # equal distances: lower index first
    other = np.random.default_rng(1).random((50, 3)).astype(np.float32)
    both = kdtree_rows(np.concatenate([other, grid]), np.array([0, 50, 50 + len(grid)]), 16)
    np.testing.assert_array_equal(both[50:], rows + 50)  # a sample's rows ignore the sample beside it


def test_distinct_neighbours_with_the_kdtree_are_the_models_rows(net):
    rng = np.random.default_rng(2)
    base = rng.random((2, 90, 3)).astype(np.float32) * 3
    batch = np.concatenate([base, base[:, :38]], axis=1)  # topped up with copies
    first, inverse = distinct_rows(batch)
    flat = torch.from_numpy(batch.reshape(-1, 3)[first])[None]
    bounds = np.searchsorted(first // batch.shape[1], np.arange(3))
    weight = np.bincount(inverse)
    expected = distinct_neighbours(net, flat, weight, bounds)
    assert torch.equal(distinct_neighbours(net, flat, weight, bounds, kdtree_rows), expected)


def test_bad_shapes_are_refused():
    with pytest.raises(ValueError, match=r"\(M, 3\)"):
        kdtree_rows(np.zeros((10, 2), np.float32), np.array([0, 10]), 16)
