"""The fused RobotNet forward (models._fused_net) against eager PyTorch."""

import os
import sys

import numpy as np
import pytest
import torch

from lidarinspect.core.errors import MissingDependency, ParameterError
from lidarinspect.deploy import TorchBackend
from lidarinspect.models import _fused_net, _threads, create_model
from lidarinspect.models._fused_net import FusedRobotNet
from lidarinspect.models._threads import parallel_parts
from lidarinspect.models.segments import Segments, forward_distinct


def _batch(b, n, c, seed):
    x = np.random.default_rng(seed).normal(size=(b, n, c)).astype(np.float32)
    x[0, n - 60:] = x[0, :60]  # copies, as cover sampling tops a short window up
    return x


def _agree(a, b):
    d = np.abs(a - b)
    return float(np.quantile(d, 0.999)), float(d.max()), bool(np.array_equal(a.argmax(-1), b.argmax(-1)))


@pytest.mark.parametrize("channels", [3, 7])  # the catenary model's xyz, the building model's 7 features
def test_fused_backend_matches_eager_within_the_parity_tolerance(channels):
    torch.manual_seed(2)
    model = create_model("robotnet", num_classes=8, in_channels=channels)
    x = _batch(3, 300, channels, seed=channels)
    eager, fused = TorchBackend(model)(x), TorchBackend(model, kernels="fused")(x)
    p999, worst, labels = _agree(fused, eager)
    assert p999 <= 1e-4 and labels
    assert worst <= 1e-3  # float32 rounding in another order, not another function
    assert fused.shape == eager.shape and np.isfinite(fused).all()


def test_fused_forward_pools_each_sample_on_its_own():
    torch.manual_seed(3)
    model = create_model("robotnet", num_classes=5).eval()
    x = torch.from_numpy(_batch(2, 200, 3, seed=1))
    with torch.inference_mode():
        both = forward_distinct(model, x, network=FusedRobotNet(model))
        alone = forward_distinct(model, x[1:], network=FusedRobotNet(model))
    assert torch.allclose(both[1:], alone, atol=1e-5)  # the other sample changes nothing


def test_a_changed_weight_is_read_again():
    torch.manual_seed(4)
    model = create_model("robotnet", num_classes=8).eval()
    backend = TorchBackend(model, kernels="fused")
    x = _batch(1, 128, 3, seed=2)
    before = backend(x)
    with torch.no_grad():
        model.classifier.bias += 1.0  # a uniform shift: the log-softmax is unchanged
        model.block1.edge_conv.weight.mul_(1.5)  # this one changes the output
    after, eager = backend(x), TorchBackend(model)(x)
    assert not np.allclose(before, after, atol=1e-3)
    assert np.quantile(np.abs(after - eager), 0.999) <= 1e-4


def test_other_models_run_as_they_are_and_bad_calls_are_refused():
    pointnet = create_model("pointnet", num_classes=8)
    x = _batch(2, 64, 3, seed=3)
    assert np.array_equal(TorchBackend(pointnet, kernels="fused")(x), TorchBackend(pointnet)(x))
    with pytest.raises(ParameterError, match="RobotNet only"):
        FusedRobotNet(pointnet)
    model = create_model("robotnet", num_classes=8)
    seg = Segments.from_arrays(np.zeros(10, np.int64), np.ones(10), 1)
    with pytest.raises(ParameterError, match="one row of samples"):
        FusedRobotNet(model)(torch.zeros(2, 10, 3), torch.zeros(2, 10, 16, dtype=torch.int64), seg)


def test_a_missing_numba_gives_the_install_hint(monkeypatch):
    monkeypatch.setattr(_fused_net, "_JIT", {})
    monkeypatch.setitem(sys.modules, "numba", None)
    with pytest.raises(MissingDependency, match=r"pip install 'lidarinspect\[fast\]'"):
        FusedRobotNet(create_model("robotnet", num_classes=8))


def test_rows_shared_out_over_threads_give_the_same_output(monkeypatch):
    torch.manual_seed(5)
    model = create_model("robotnet", num_classes=8).eval()
    x = torch.from_numpy(_batch(4, 256, 3, seed=6))
    fused = FusedRobotNet(model)
    threads = torch.get_num_threads()
    try:
        torch.set_num_threads(2)
        with torch.inference_mode():
            monkeypatch.setattr(_fused_net, "PARALLEL_ROWS", 10**9)  # every kernel in one part
            alone = forward_distinct(model, x, network=fused)
            monkeypatch.setattr(_fused_net, "PARALLEL_ROWS", 64)  # 2 threads of ~500 rows each
            assert parallel_parts(4 * 256, 64) == 2  # (the parallel forms do run here)
            shared = forward_distinct(model, x, network=fused)
    finally:
        torch.set_num_threads(threads)
    assert torch.equal(alone, shared)  # each row is computed the same, whichever thread runs it


def test_a_forked_child_runs_the_serial_forms(monkeypatch):
    threads = torch.get_num_threads()
    try:
        torch.set_num_threads(2)
        monkeypatch.setitem(_threads._STATE, "pid", os.getpid())
        assert parallel_parts(4096, 256) == 2
        monkeypatch.setitem(_threads._STATE, "pid", -1)  # GNU OpenMP ran in the parent, not here
        assert parallel_parts(4096, 256) == 1
    finally:
        torch.set_num_threads(threads)
    assert parallel_parts(100, 256) == 1  # too few rows to split


def test_runs_of_whole_samples_give_the_same_output(monkeypatch):
    torch.manual_seed(6)
    model = create_model("robotnet", num_classes=8).eval()
    x = torch.from_numpy(_batch(5, 200, 3, seed=8))
    fused = FusedRobotNet(model)
    with torch.inference_mode():
        whole = forward_distinct(model, x, network=fused)
        monkeypatch.setattr(_fused_net, "CHUNK_ROWS", 300)  # runs of 1–2 samples
        runs = forward_distinct(model, x, network=fused)
    assert torch.equal(whole, runs)
    seg = Segments.from_arrays(np.repeat([0, 1, 2, 3], [5, 400, 3, 3]), np.ones(411), 4)
    # a sample larger than a run is a run of its own; the others are packed up to the limit
    assert _fused_net._chunks(seg, 100) == [(0, 5, 0, 1), (5, 405, 1, 2), (405, 411, 2, 4)]
    assert _fused_net._chunks(seg, 10**6) == [(0, 411, 0, 4)]


def test_the_workqueue_layer_is_given_up_for_the_serial_forms(monkeypatch):
    import numba

    pair = _fused_net._kernels()["table"]
    xyz, moved_t = np.ones((600, 3), np.float32), np.full((3, 8), 1 / 3, np.float32)
    fpart = np.full((600, 4), 2.0, np.float32)
    moved, table = np.zeros((600, 8), np.float32), np.zeros((600, 8), np.float32)
    monkeypatch.setattr(_threads, "_STATE", {})
    monkeypatch.setattr(numba, "threading_layer", lambda: "workqueue")  # as if launched with it before us
    threads = torch.get_num_threads()
    try:
        torch.set_num_threads(2)
        _threads.run(pair, 2, xyz, moved_t, fpart, moved, table, 0, 600)
        assert parallel_parts(600, 256) == 1  # (not thread-safe: a second thread's launch would abort)
    finally:
        torch.set_num_threads(threads)
    np.testing.assert_allclose(moved, 1.0, rtol=1e-6)
    np.testing.assert_allclose(table, np.concatenate([np.full((600, 4), 3.0), np.ones((600, 4))], 1), rtol=1e-6)


@pytest.mark.parametrize("parts", [1, 2])
def test_the_depth_3_product_repeats_the_gemm_bit_for_bit(parts):
    import torch.nn.functional as F

    rng = np.random.default_rng(5)
    xyz = (rng.random((700, 3)) * 30 - 10).astype(np.float32)
    w = rng.standard_normal((16, 3)).astype(np.float32)
    fpart = rng.standard_normal((700, 8)).astype(np.float32)
    moved, table = np.empty((700, 16), np.float32), np.empty((700, 16), np.float32)
    threads = torch.get_num_threads()
    try:
        torch.set_num_threads(parts)
        _threads.run(_fused_net._kernels()["table"], parts, xyz, np.ascontiguousarray(w.T), fpart, moved, table, 0, 700)
        ref = F.linear(torch.from_numpy(xyz), torch.from_numpy(w)).numpy()
    finally:
        torch.set_num_threads(threads)
    np.testing.assert_array_equal(moved, ref)  # (a plain a·b + c·d + e·f differs in ~1/3 of them)
    np.testing.assert_array_equal(table[:, :8], moved[:, :8] + fpart)
    np.testing.assert_array_equal(table[:, 8:], moved[:, 8:])


def test_a_dp_module_writes_its_output_repeated_for_the_next_ones_multiplier():
    torch.manual_seed(4)
    model = create_model("robotnet", num_classes=5, in_channels=3).eval()
    fused = FusedRobotNet(model)
    w = fused._weights()
    x = torch.rand(300, 128)
    ix = torch.from_numpy(np.random.default_rng(0).integers(0, 300, (300, 16))).numpy()
    once = fused._dp(w.dp[0], x, ix)
    twice = fused._dp(w.dp[0], x, ix, repeat=2)
    assert torch.equal(twice, once.repeat_interleave(2, dim=1))
    assert torch.equal(fused._dp(w.dp[1], twice, ix), fused._dp(w.dp[1], once, ix))


def test_numbas_openmp_layer_is_chosen_over_tbb_and_a_users_choice_kept(monkeypatch):
    import numba

    def twice(x):  # pragma: no cover - compiled
        return 2 * x

    monkeypatch.setattr(numba.config, "THREADING_LAYER", "default")
    monkeypatch.setattr(_threads, "_omp_loads", lambda: True)
    _threads.jit_pair(twice)
    assert numba.config.THREADING_LAYER == "omp"  # (Numba's own orders take TBB first once libtbb is loaded)
    monkeypatch.setattr(numba.config, "THREADING_LAYER", "default")
    monkeypatch.setattr(_threads, "_omp_loads", lambda: False)
    _threads.jit_pair(twice)
    assert numba.config.THREADING_LAYER == "threadsafe"  # never the workqueue layer
    monkeypatch.setattr(numba.config, "THREADING_LAYER", "tbb")
    _threads.jit_pair(twice)
    assert numba.config.THREADING_LAYER == "tbb"
