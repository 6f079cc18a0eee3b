"""The hand-written backward passes of RobotNet's per-rank loops (models.networks._rank_grad):
exact gradients (double-precision gradcheck), both as Numba kernels (models._train_kernels, what
runs on CPU) and as the PyTorch loops, the two forms agreeing, and the training forward equal
to the plain loops."""

from __future__ import annotations

import contextlib

import pytest
import torch

from lidarinspect.models import create_model
from lidarinspect.models.networks import _rank_grad, _robotnet_parts
from lidarinspect.models.segments import forward_distinct


def _index(k: int, rows: int, seed: int = 0) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed)
    idx = torch.randint(0, rows, (k, rows), generator=g)
    idx[0] = torch.arange(rows)  # rank 0 is the point itself, as the kNN gives it
    return idx


def _double(*shape: int, seed: int) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed)
    return torch.randn(*shape, generator=g, dtype=torch.float64).requires_grad_()


FORMS = {"numba": contextlib.nullcontext, "torch": _rank_grad.torch_loops}


@pytest.mark.parametrize("form", FORMS)
def test_rank_aggregate_gradient_is_exact(form):
    # values on both sides of 0, so the ReLU masks of both halves are exercised
    neighbour, centre = _double(40, 10, seed=1), _double(40, 10, seed=2)
    with FORMS[form]():
        assert torch.autograd.gradcheck(_rank_grad._RankAggregate.apply, (neighbour, centre, _index(6, 40)))


@pytest.mark.parametrize("form", FORMS)
def test_depthwise_window_gradient_is_exact(form):
    x, w = _double(40, 6, seed=3), _double(6, 3, seed=4)
    with FORMS[form]():
        assert torch.autograd.gradcheck(_rank_grad._DepthwiseWindow.apply, (x, w, _index(3, 40)))


@pytest.mark.parametrize("form", FORMS)
def test_dense_window_gradient_is_exact(form):
    taps = _double(40, 5, 4, seed=5)
    with FORMS[form]():
        assert torch.autograd.gradcheck(_rank_grad._DenseWindow.apply, (taps, _index(5, 40)))


def _passes(fn, inputs, idx, threads: int, form: str):
    """fn's output and its inputs' gradients for a fixed upstream gradient, float32."""
    leaves = [t.detach().float().clone().requires_grad_() for t in inputs]
    before = torch.get_num_threads()
    torch.set_num_threads(threads)
    try:
        with FORMS[form]():
            out = fn(*leaves, idx)
            out.backward(torch.linspace(-1.0, 1.0, out.numel()).reshape(out.shape))
    finally:
        torch.set_num_threads(before)
    return [out.detach()] + [t.grad for t in leaves]


@pytest.mark.parametrize("name", ["aggregate", "depthwise", "dense"])
def test_numba_passes_match_the_torch_loops_and_do_not_depend_on_the_thread_count(name):
    rows = 1200  # over 2 x PARALLEL_ROWS: the kernels split the rows between threads
    idx = _index(16 if name == "aggregate" else 3, rows, seed=9)
    idx[-1, :300] = 17  # many ranks pointing at one row: its gradient sums hundreds of terms
    fn, inputs = {
        "aggregate": (_rank_grad._RankAggregate.apply, (_double(rows, 64, seed=1), _double(rows, 64, seed=2))),
        "depthwise": (_rank_grad._DepthwiseWindow.apply, (_double(rows, 48, seed=3), _double(48, 3, seed=4))),
        "dense": (_rank_grad._DenseWindow.apply, (_double(rows, 3, 40, seed=5),)),
    }[name]
    reference = _passes(fn, inputs, idx, 2, "torch")
    one, two = (_passes(fn, inputs, idx, threads, "numba") for threads in (1, 2))
    for a, b in zip(one, two, strict=True):
        assert torch.equal(a, b)  # each row's (and each channel's) sum in one order on any thread count
    for got, want in zip(two, reference, strict=True):
        assert got.shape == want.shape
        scale = float(want.abs().max())
        # float32 sums in another order: ~1e-6 of the largest entry; a lost rank or a wrong mask is far more
        assert float((got - want).abs().max()) <= 1e-5 * scale


def test_flat_index_offsets_each_sample_and_is_rank_major():
    idx = torch.tensor([[[0, 1], [1, 0]], [[1, 1], [0, 1]]])  # (B=2, N=2, k=2)
    assert _rank_grad.flat_index(idx, 2).tolist() == [[0, 1, 3, 2], [1, 0, 3, 3]]


def _loss_and_grads(model, points, written_out: bool, distinct: bool):
    with contextlib.nullcontext() if written_out else _robotnet_parts.autograd_loops():
        model.zero_grad(set_to_none=True)
        out = forward_distinct(model, points) if distinct else model(points)
        (out * torch.linspace(-1.0, 1.0, out.shape[-1])).sum().backward()
    return out.detach(), {n: p.grad.clone() for n, p in model.named_parameters()}


@pytest.mark.parametrize("distinct", [False, True], ids=["batched", "distinct-row"])
def test_training_forward_and_gradients_match_the_plain_loops(distinct):
    torch.manual_seed(0)
    model = create_model("robotnet", num_classes=8, in_channels=3).train()
    with torch.no_grad():  # biases as a trained model has them, not a fresh model's zeros
        for name, p in model.named_parameters():
            if name.endswith("bias"):
                p.uniform_(-0.1, 0.1)
    points = torch.rand(3, 150, 3, generator=torch.Generator().manual_seed(7)) * 2
    points[1, 100:] = points[1, :50]  # copies, as a padded window has (the distinct row dedupes them)
    out_new, grads_new = _loss_and_grads(model, points, True, distinct)
    out_old, grads_old = _loss_and_grads(model, points, False, distinct)
    # the same loops, the same float operations (the aggregation's forward as a Numba kernel with
    # fused multiply-adds, as PyTorch's vectorised addcmul: equal bit for bit on this project's
    # CPU; 1e-5 allowed for CPUs where PyTorch's kernel does not fuse them)
    assert float((out_new - out_old).abs().max()) <= 1e-5 * float(out_old.abs().max())
    assert grads_new.keys() == grads_old.keys()
    for name, g in grads_old.items():
        scale = float(g.abs().max()) or 1.0
        # float32 sums in another order (the index adds, the loss over 450 points): ~1e-5 of the
        # largest entry; a wrong ReLU mask or a lost rank is off by a sizeable fraction of it
        assert float((grads_new[name] - g).abs().max()) <= 2e-4 * scale, name


def test_inference_keeps_the_plain_loops(monkeypatch):
    calls = []
    real = _rank_grad._RankAggregate.apply
    monkeypatch.setattr(_rank_grad._RankAggregate, "apply", lambda *a: calls.append(1) or real(*a))
    model = create_model("robotnet", num_classes=8, in_channels=3)
    points = torch.rand(1, 64, 3)
    with torch.no_grad():
        model(points)
    assert not calls
    model(points).sum().backward()
    assert len(calls) == 3  # one per block while autograd records
    with _robotnet_parts.autograd_loops():
        model(points).sum().backward()
    assert len(calls) == 3


@pytest.mark.parametrize("name", ["depthwise", "dense"])
def test_the_windows_training_forwards_are_the_torch_loops_operations(name):
    """The depthwise and dense windows' training forwards run as Numba kernels doing the PyTorch
    loops' products and sums in their order (a dense window's sums bit for bit; the depthwise
    multiply-adds fused as PyTorch's vectorised addcmul fuses them, bit for bit on this
    project's CPU: 1e-6 allowed for CPUs where it does not), on any thread count."""
    rows = 1500
    g = torch.Generator().manual_seed(11)
    if name == "depthwise":
        fn, inputs, idx = (_rank_grad._DepthwiseWindow.apply,
                           (torch.randn(rows, 40, generator=g), torch.randn(40, 3, generator=g)), _index(3, rows, 4))
    else:
        fn, inputs, idx = _rank_grad._DenseWindow.apply, (torch.randn(rows, 5, 24, generator=g),), _index(5, rows, 5)
    with _rank_grad.torch_loops():
        want = fn(*inputs, idx)
    before = torch.get_num_threads()
    try:
        got = []
        for threads in (1, 2):
            torch.set_num_threads(threads)
            got.append(fn(*inputs, idx))
    finally:
        torch.set_num_threads(before)
    assert torch.equal(got[0], got[1])
    if name == "dense":
        assert torch.equal(got[0], want)
    else:
        assert float((got[0] - want).abs().max()) <= 1e-6 * float(want.abs().max())
