"""Evaluating a batch once per distinct point (``models.segments``) equals the padded forward."""

from __future__ import annotations

import contextlib

import numpy as np
import pytest
import torch

from lidarinspect.models import _train_kernels, create_model
from lidarinspect.models._distinct import expand_copies
from lidarinspect.models.segments import (
    Segments,
    distinct_neighbours,
    distinct_rows,
    forward_distinct,
)
from lidarinspect.preprocess.tiling import cover_chunk


@pytest.fixture(scope="module")
def net():
    torch.manual_seed(0)
    return create_model("robotnet", num_classes=8, in_channels=3).eval()


def topped_up_batch(sizes: list[int], points: int = 128, seed: int = 0) -> torch.Tensor:
    """Samples as cover sampling makes them: ``n`` distinct points topped up to ``points`` with copies."""
    rng = np.random.default_rng(seed)
    out = []
    for n in sizes:
        cloud = rng.random((n, 3)).astype(np.float32) * [0.5, 3.0, 2.0]
        out.append(cloud[cover_chunk(n, points, 0, rng)])
    return torch.from_numpy(np.stack(out).astype(np.float32))


def test_distinct_rows_reconstruct_every_slot():
    batch = topped_up_batch([40, 128, 7]).numpy()
    first, inverse = distinct_rows(batch)
    flat = batch.reshape(-1, 3)
    assert len(first) == 40 + 128 + 7
    np.testing.assert_array_equal(flat[first][inverse], flat)
    # samples stay apart and in order: a distinct point never serves another sample's slots
    assert np.all(np.diff(first // 128) >= 0)
    np.testing.assert_array_equal(first[inverse] // 128, np.arange(len(flat)) // 128)
    assert np.all(np.diff(first) > 0)  # in the order the points first appear


def test_distinct_rows_compare_every_channel_bitwise():
    batch = np.zeros((2, 5, 4), np.float32)
    batch[0, 1, 3] = 1.0  # differs from slot 0 in the last channel only
    batch[0, 2, 0] = -0.0  # bitwise another point than 0.0
    batch[0, 3] = batch[0, 4] = np.nan  # a NaN point equals its copy
    first, inverse = distinct_rows(batch)
    np.testing.assert_array_equal(first, [0, 1, 2, 3, 5])  # sample 1: one point, five copies
    np.testing.assert_array_equal(inverse, [0, 1, 2, 3, 3, 4, 4, 4, 4, 4])


def test_expanded_copies_fill_consecutive_ranks():
    near = np.array([[0, 1, 2, 3], [1, 0, 3, 2]])
    weight = np.array([1, 3, 1, 1])
    np.testing.assert_array_equal(expand_copies(near, weight), [[0, 1, 1, 1], [1, 1, 1, 0]])
    np.testing.assert_array_equal(expand_copies(near, np.ones(4, np.int64)), near)  # no copies: as they are
    with pytest.raises(ValueError, match="at least one copy"):
        expand_copies(near, np.array([1, 0, 1, 1]))


def test_segment_pooling_counts_copies():
    x = torch.tensor([[[1.0, -1.0], [3.0, 5.0], [10.0, 0.0]]])
    seg = Segments.from_arrays(np.array([0, 0, 1]), np.array([3, 1, 2]), 2)
    torch.testing.assert_close(seg.mean(x), torch.tensor([[[1.5, 0.5], [10.0, 0.0]]]))
    torch.testing.assert_close(seg.max(x), torch.tensor([[[3.0, 5.0], [10.0, 0.0]]]))
    torch.testing.assert_close(seg.spread(seg.max(x)), torch.tensor([[[3.0, 5.0], [3.0, 5.0], [10.0, 0.0]]]))


@pytest.mark.parametrize("sizes", [[40, 128, 7, 90], [3], [128, 128], [20, 20]])
def test_forward_distinct_equals_the_padded_forward(net, sizes):
    batch = topped_up_batch(sizes)
    with torch.inference_mode():
        padded = net(batch)
        distinct = forward_distinct(net, batch)
    assert distinct.shape == padded.shape
    torch.testing.assert_close(distinct, padded, atol=1e-4, rtol=1e-5)
    assert torch.equal(distinct.argmax(-1), padded.argmax(-1))


def test_models_without_segments_run_as_usual():
    torch.manual_seed(0)
    pointnet = create_model("pointnet", num_classes=4, in_channels=3).eval()
    batch = topped_up_batch([30, 60])
    with torch.inference_mode():
        assert torch.equal(forward_distinct(pointnet, batch), pointnet(batch))


def test_a_sample_gets_the_same_output_whatever_shares_its_batch(net):
    """Batches with and without copies take the same path: a sample's output does not depend on
    its companions (with ties in distance, the padded and the distinct search may differ)."""
    plain = torch.rand(2, 64, 3, generator=torch.Generator().manual_seed(1))
    quantised = torch.round(topped_up_batch([40, 64, 25], points=64, seed=2) * 100) / 100  # ties
    batch = torch.cat([plain, quantised])
    with torch.inference_mode():
        together = forward_distinct(net, batch)
        for i in range(len(batch)):
            alone = forward_distinct(net, batch[i:i + 1])
            torch.testing.assert_close(alone[0], together[i], atol=1e-5, rtol=1e-5)
            assert torch.equal(alone[0].argmax(-1), together[i].argmax(-1))


def test_neighbours_of_a_query_subset_are_the_full_rows(net):
    xyz = topped_up_batch([90, 128])
    full = net.neighbours(xyz)
    some = torch.tensor([0, 5, 17, 89])
    torch.testing.assert_close(net.neighbours(xyz, xyz[:, some]), full[:, some], rtol=0, atol=0)
    tiny = topped_up_batch([5], points=9)  # fewer points than k: rows padded alike
    torch.testing.assert_close(net.neighbours(tiny, tiny[:, :2]), net.neighbours(tiny)[:, :2], rtol=0, atol=0)


@pytest.mark.parametrize("sizes,points", [([90, 128, 7], 128), ([3], 9), ([5, 12], 12)])
def test_distinct_neighbours_are_the_padded_rows(net, sizes, points):
    """The kNN rows searched among the distinct points, each repeated by its copies, are the
    padded samples' rows mapped to distinct points (also with fewer points, or slots, than k)."""
    batch = topped_up_batch(sizes, points=points, seed=3)
    b, n, _ = batch.shape
    first, inverse = distinct_rows(batch.numpy())
    padded = net.neighbours(batch).reshape(b * n, -1)  # (slots, k) slot ids within each sample
    slot = torch.arange(b * n).reshape(b, n, 1) // n * n  # sample offset of every slot
    expected = torch.from_numpy(inverse)[(padded + slot.reshape(-1, 1))[torch.from_numpy(first)]]
    flat = batch.reshape(b * n, 3)[torch.from_numpy(first)].unsqueeze(0)
    bounds = np.searchsorted(first // n, np.arange(b + 1))
    got = distinct_neighbours(net, flat, np.bincount(inverse), bounds)
    assert got.shape == (len(first), net.k)
    assert torch.equal(got, expected)


def test_max_gradient_goes_to_the_tied_points_only():
    """All-zero rows (ReLU outputs) tie at the maximum: the gradient is shared among them and
    nothing else (it once leaked into scatter_reduce's uninitialised start values, which made
    training gradients change from run to run)."""
    seg = Segments.from_arrays(np.array([0, 0, 0, 1, 1]), np.ones(5), 2)
    for _ in range(20):
        torch.empty(2, 3).fill_(0.0)  # recycled memory full of zeros, as a training step leaves it
        x = torch.zeros(1, 5, 3, requires_grad=True)
        seg.max(x).sum().backward()
        assert float(x.grad.sum()) == pytest.approx(2 * 3)  # each sample's max passes its whole gradient
        assert torch.allclose(x.grad[0, :3], torch.full((3, 3), 1 / 3))
        assert torch.allclose(x.grad[0, 3:], torch.full((2, 3), 1 / 2))


def _pooled(seg: Segments, x: torch.Tensor, grad: torch.Tensor, kernels: bool):
    leaf = x.detach().clone().requires_grad_()
    with contextlib.nullcontext() if kernels else _train_kernels.torch_loops():
        out = seg.max(leaf)
        out.backward(grad)
    return out.detach(), leaf.grad


def test_the_training_max_kernel_equals_scatter_reduce_with_ties_an_empty_sample_and_nan():
    """Training on CPU pools with ``_train_kernels.segment_max``; its output and gradient are
    scatter_reduce's bit for bit: ties share the gradient, a sample without points gives -inf and
    passes nothing; NaN wins the maximum (the loss is then NaN, whatever the gradient)."""
    sample = np.repeat([0, 1, 3], [40, 25, 30])  # sample 2 holds no point
    seg = Segments.from_arrays(sample, np.ones(len(sample)), 4)
    g = torch.Generator().manual_seed(3)
    x = torch.relu(torch.randn(1, len(sample), 6, generator=g))  # many ties at 0
    x[0, 5, 2] = x[0, 9, 2] = 7.0  # a tie at a positive maximum
    grad = torch.randn(1, 4, 6, generator=g)
    got, d_got = _pooled(seg, x, grad, kernels=True)
    want, d_want = _pooled(seg, x, grad, kernels=False)
    assert torch.equal(got, want) and bool((got[0, 2] == float("-inf")).all())
    assert torch.equal(d_got, d_want)
    assert float(d_got[0, 5, 2]) == float(d_got[0, 9, 2]) == pytest.approx(float(grad[0, 0, 2]) / 2)
    assert float(d_got[0, :40].sum()) == pytest.approx(float(grad[0, 0].sum()), rel=1e-6)  # all of it, split
    x[0, 50, 4] = float("nan")
    got, _ = _pooled(seg, x, grad, kernels=True)
    want, _ = _pooled(seg, x, grad, kernels=False)
    assert bool(got[0, 1, 4].isnan()) and torch.equal(torch.nan_to_num(got), torch.nan_to_num(want))


def test_the_training_max_kernel_gradient_is_exact():
    sample = np.repeat([0, 1], [7, 5])
    seg = Segments.from_arrays(sample, np.ones(12), 2)
    x = torch.randn(1, 12, 3, dtype=torch.float64, generator=torch.Generator().manual_seed(1), requires_grad=True)
    assert torch.autograd.gradcheck(seg.max, (x,))
