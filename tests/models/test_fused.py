"""The fused Numba loops of RobotNet's eager inference against the PyTorch loops they replace."""

import sys

import numpy as np
import pytest
import torch

from lidarinspect.core.errors import MissingDependency, ParameterError
from lidarinspect.deploy import TorchBackend
from lidarinspect.models import _distinct, _fused, create_model
from lidarinspect.models.networks._robotnet_parts import Block, window_conv
from lidarinspect.segment import Segmenter


@pytest.fixture
def idx():
    g = torch.Generator().manual_seed(0)
    return torch.randint(0, 300, (2, 300, 16), generator=g)


@pytest.mark.parametrize("depth", [64, 128])  # multiplier 1 and 2 (the head's second DP module)
def test_depthwise_window_matches_the_rank_loop(idx, depth):
    torch.manual_seed(1)
    conv = torch.nn.Conv1d(64, depth, 3, groups=64)
    x = torch.randn(2, 300, 64)
    with torch.inference_mode():
        ref = window_conv(conv, x, idx)
        with _fused.fused_kernels():
            out = window_conv(conv, x, idx)
    assert out.shape == ref.shape == (2, 300, depth)
    assert float((out - ref).abs().max()) <= 1e-6


@pytest.mark.parametrize("in_channels", [3, 64])
def test_block_aggregate_matches_the_rank_loop(idx, in_channels):
    torch.manual_seed(2)
    block = Block(in_channels, 64)
    feats, xyz = torch.randn(2, 300, in_channels), torch.randn(2, 300, 3)
    with torch.inference_mode():
        ref = block.aggregate(feats, xyz, idx)
        with _fused.fused_kernels():
            out = block.aggregate(feats, xyz, idx)
    assert out.shape == ref.shape == (2, 300, 64 + in_channels)
    assert float((out - ref).abs().max()) <= 1e-5


def test_the_fused_loops_stay_out_of_training(idx):
    """With autograd recording, the PyTorch loops run (and gradients flow) even inside the block."""
    torch.manual_seed(3)
    block = Block(3, 64)
    xyz = torch.randn(2, 300, 3, requires_grad=True)
    with _fused.fused_kernels():
        assert not _fused.active(xyz)
        block.aggregate(xyz, xyz, idx).sum().backward()
    assert xyz.grad is not None and torch.isfinite(xyz.grad).all()


def test_backend_with_fused_kernels_gives_eagers_labels():
    torch.manual_seed(4)
    model = create_model("robotnet", num_classes=8)
    batch = np.random.default_rng(5).normal(size=(3, 400, 3)).astype(np.float32)
    batch[0, 300:] = batch[0, :100]  # copies, as cover sampling tops a short window up
    eager, fused = TorchBackend(model)(batch), TorchBackend(model, kernels="numba")(batch)
    assert float(np.abs(fused - eager).max()) <= 1e-5
    assert np.array_equal(fused.argmax(-1), eager.argmax(-1))


def test_segment_runs_the_fused_network_unless_told_otherwise():
    default = Segmenter(scene="catenary").load("catenary")[1]
    assert default.kernels == "fused" and default.knn == "grid"
    assert Segmenter(scene="catenary", kernels="numba").load("catenary")[1].kernels == "numba"
    assert Segmenter(scene="catenary", kernels="torch").load("catenary")[1].kernels == "torch"
    assert TorchBackend(create_model("robotnet", num_classes=8)).kernels == "torch"  # eager as it is: the reference


def test_bad_kernels_are_refused_and_a_missing_numba_gives_the_install_hint(monkeypatch):
    model = create_model("robotnet", num_classes=8)
    with pytest.raises(ParameterError, match="kernels must be one of torch, numba, fused"):
        TorchBackend(model, kernels="cuda")
    with pytest.raises(ParameterError, match="kernels must be one of"):
        Segmenter(kernels="fast")
    monkeypatch.setattr(_fused, "_JIT", {})
    monkeypatch.setitem(sys.modules, "numba", None)  # import numba → ImportError
    with pytest.raises(MissingDependency, match=r"pip install 'lidarinspect\[fast\]'"):
        TorchBackend(model, kernels="numba")
    monkeypatch.setattr(_distinct, "_JIT", {})  # not compiled yet in this process (whatever ran before)
    with pytest.raises(MissingDependency, match=r"distinct points .*pip install 'lidarinspect\[fast\]'"):
        TorchBackend(model, kernels="torch")(np.zeros((1, 20, 3), np.float32))  # a batch's distinct points need it too
