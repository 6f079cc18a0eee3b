"""Apache TVM: target strings, parity with eager, the artefact cache, cross-compilation, and a real
MetaSchedule tune measured through an RPC tracker and server started here on 127.0.0.1."""

from __future__ import annotations

import socket
import subprocess
import sys
import time

import numpy as np
import pytest
import torch

from lidarinspect.core.errors import MissingDependency, MissingTool, ParameterError
from lidarinspect.deploy import TorchBackend, make_backend
from lidarinspect.models import create_model
from lidarinspect.models.ops import gather, knn

pytest.importorskip("tvm", reason="the tvm extra is installed by the test set-up (pip install -e '.[test]')")
# every TVM test runs in a pytest process of its own (make test: `-m tvm` after `-m "not tvm"`): two
# runs lost a pytest-xdist worker to a native crash, once inside TVM and once in a later test of the
# worker that had run TVM; neither reproduced in serial runs, and TVM (its LLVM, thread pool and
# signal handlers) no longer shares a process with the rest of the suite
pytestmark = pytest.mark.tvm

from lidarinspect.deploy import _tvm_env, tvm_compile  # noqa: E402
from lidarinspect.deploy.tvm_tune import RemoteError, Tracker, measure_remote, parse_tracker, tune  # noqa: E402


class TinyKnn(torch.nn.Module):
    """A small point network (kNN, gather, max over the neighbours, two linear layers): few tuning tasks."""

    def __init__(self) -> None:
        super().__init__()
        self.a, self.b = torch.nn.Linear(6, 16), torch.nn.Linear(16, 4)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        xyz = x[..., :3]
        near = gather(xyz, knn(xyz, xyz, 4)) - xyz.unsqueeze(2)
        h = torch.relu(self.a(torch.cat([near, xyz.unsqueeze(2).expand_as(near)], -1))).max(2).values
        return torch.log_softmax(self.b(h - 0.5 * torch.amax(h, 1, keepdim=True)), -1)


def _tiny() -> torch.nn.Module:
    torch.manual_seed(0)
    return TinyKnn().eval()


def _batch(shape, seed=0) -> np.ndarray:
    return (np.random.default_rng(seed).random(shape) * 3).astype(np.float32)


@pytest.fixture(autouse=True)
def _cache(tmp_path, monkeypatch):
    monkeypatch.setenv("LIDARINSPECT_CACHE", str(tmp_path / "cache"))


def test_target_strings_in_the_classic_form_named_and_native():
    t = _tvm_env.parse_target("llvm -mcpu=native -num-cores=2")
    assert t.kind.name == "llvm" and str(t.attrs["mcpu"]) == _tvm_env._host_cpu() and int(t.attrs["num-cores"]) == 2
    assert _tvm_env.target_text(_tvm_env.parse_target("native")) == _tvm_env.target_text(t)
    tx2 = _tvm_env.parse_target("jetson-tx2")
    assert str(tx2.attrs["mtriple"]) == "aarch64-linux-gnu" and not _tvm_env.is_host_target(tx2)
    arm = _tvm_env.parse_target("llvm -mtriple=aarch64-linux-gnu -mcpu=cortex-a72 -mattr=+neon")
    assert [str(a) for a in arm.attrs["mattr"]] == ["+neon"]
    with pytest.raises(ParameterError, match="-key=value"):
        _tvm_env.parse_target("llvm mcpu")
    with pytest.raises(ParameterError, match="unknown TVM target"):
        _tvm_env.parse_target("cuda-ish")
    with pytest.raises(ParameterError, match="name the robot's CPU"):
        _tvm_env.parse_target("llvm -mtriple=aarch64-linux-gnu -mcpu=native")


def test_tvm_backend_matches_eager_robotnet_and_pads_or_slices_batches():
    torch.manual_seed(0)
    model = create_model("robotnet", num_classes=8, in_channels=3).eval()
    be, eager = make_backend("tvm", model), TorchBackend(model)
    be.warmup((2, 64, 3))
    for b in (2, 1, 5):  # the built batch, a short one (padded), a long one (sliced)
        x = _batch((b, 64, 3), seed=b)
        out, ref = be(x), eager(x)
        assert out.shape == (b, 64, 8)
        assert np.abs(out - ref).max() <= 1e-4
        assert np.array_equal(out.argmax(-1), ref.argmax(-1))
    assert be.name == "tvm" and be.library.suffix == ".so"


def test_robotnet_compiles_without_its_knn_and_max_pools_are_reductions():
    torch.manual_seed(0)
    model = create_model("robotnet", num_classes=8, in_channels=3).eval()
    text = tvm_compile.to_relax(model, (1, 40, 3)).script()
    assert "topk" not in text  # neither the kNN (given as an input) nor x.max(dim) (a reduction)
    assert "argmax" in text and "R.max(" in text
    tiny = tvm_compile.to_relax(_tiny(), (1, 40, 3)).script()  # no neighbours() method: its kNN is compiled
    assert "topk" in tiny


@pytest.mark.parametrize("n", [200, 9])
def test_host_neighbours_are_the_models_knn(n):
    from lidarinspect.deploy._tvm_graph import host_neighbours

    torch.manual_seed(0)
    model = create_model("robotnet", num_classes=8, in_channels=3).eval()
    x = _batch((2, n, 3), seed=n)
    ours = host_neighbours(x, model.k)
    ref = model.neighbours(torch.from_numpy(x)).numpy()
    assert ours.shape == ref.shape == (2, n, 16) and ours.dtype == np.int64
    assert (ours[..., 0] == np.arange(n)).all()  # the point itself first
    same_sets = np.mean([set(a) == set(b) for a, b in zip(ours.reshape(-1, 16), ref.reshape(-1, 16), strict=True)])
    assert same_sets == 1.0 and (ours == ref).all(-1).mean() >= 0.99  # order may differ only in near-ties


def test_the_library_cache_is_reused_and_invalidated_when_the_model_changes():
    model = _tiny()
    target = _tvm_env.parse_target("native")
    first = tvm_compile.build_library(model, (1, 32, 3), target)
    stamp = first.stat().st_mtime_ns
    assert tvm_compile.build_library(model, (1, 32, 3), target) == first and first.stat().st_mtime_ns == stamp
    assert tvm_compile.build_library(model, (1, 48, 3), target) != first  # another shape, another library
    with torch.no_grad():
        model.b.bias.add_(1.0)
    changed = tvm_compile.build_library(model, (1, 32, 3), target)
    assert changed != first and changed.parent == first.parent  # a new library; the tuning workspace is kept
    x = _batch((1, 32, 3))
    be = make_backend("tvm", model)
    assert np.abs(be(x) - TorchBackend(model)(x)).max() <= 1e-4  # the changed weights, not the stale ones


def test_a_missing_tvm_gives_an_install_hint(monkeypatch):
    import builtins

    real_import = builtins.__import__

    def fake_import(name, *args, **kwargs):
        if name == "tvm" or name.startswith("tvm."):
            raise ImportError("no tvm")
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", fake_import)
    with pytest.raises(MissingDependency, match=r"pip install 'lidarinspect\[tvm\]'"):
        make_backend("tvm", _tiny())


def test_cross_compiling_for_an_aarch64_robot_writes_an_aarch64_library(tmp_path, monkeypatch):
    target = _tvm_env.parse_target("jetson-tx2")
    out = tvm_compile.build_library(_tiny(), (1, 32, 3), target, out=tmp_path / "robot.so", contract={"model": "tiny"})
    head = out.read_bytes()[:20]
    assert head[:4] == b"\x7fELF" and int.from_bytes(head[18:20], "little") == 183  # EM_AARCH64
    assert (tmp_path / "robot.json").read_text().count('"runs_here": false') == 1
    with pytest.raises(ParameterError, match="runs libraries built for this machine"):
        make_backend("tvm", _tiny(), target="jetson-tx2")
    monkeypatch.setattr("shutil.which", lambda name: None)
    with pytest.raises(MissingTool, match="apt install g\\+\\+-aarch64-linux-gnu"):
        tvm_compile.build_library(_tiny(), (1, 16, 3), target)


def test_measurement_inputs_keep_gather_indices_in_bounds():
    import tvm

    float_arg, index_arg = _tvm_env.local_alloc(tvm.cpu(), [["TENSOR", "float32", [64, 3]], ["TENSOR", "int64", [50]]], 2)[1]
    assert index_arg.numpy().dtype == np.int64 and not index_arg.numpy().any()  # random int64 would crash a take
    assert np.unique(float_arg.numpy()).size > 10  # the floats are still random


def test_tracker_option_parsing():
    assert parse_tracker("127.0.0.1:9190", "tx2") == Tracker("127.0.0.1", 9190, "tx2")
    with pytest.raises(ParameterError, match="HOST:PORT"):
        parse_tracker("localhost", "tx2")
    with pytest.raises(ParameterError, match="--device-key"):
        parse_tracker("localhost:9190", None)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _wait_for(predicate, seconds: float) -> None:
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        if predicate():
            return
        time.sleep(0.3)
    raise AssertionError("timed out")


@pytest.fixture
def rpc_device():
    """A TVM RPC tracker and one server registered with it under key 'robot', both on 127.0.0.1."""
    from tvm import rpc

    port = _free_port()
    procs = [subprocess.Popen([sys.executable, "-m", "tvm.exec.rpc_tracker", "--host", "127.0.0.1", "--port", str(port),
                               "--port-end", str(port + 1)], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)]
    try:
        def registered() -> bool:
            try:
                return bool(rpc.connect_tracker("127.0.0.1", port).summary()["server_info"])
            except (OSError, RuntimeError):
                return False

        _wait_for(lambda: procs[0].poll() is None and _port_open(port), 30)
        server = _free_port()
        procs.append(subprocess.Popen([sys.executable, "-m", "tvm.exec.rpc_server", "--tracker", f"127.0.0.1:{port}",
                                       "--key", "robot", "--host", "127.0.0.1", "--port", str(server),
                                       "--port-end", str(server + 1)],
                                      stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        _wait_for(registered, 60)
        yield Tracker("127.0.0.1", port, "robot")
    finally:
        for p in procs:
            p.terminate()
            p.wait(10)


def _port_open(port: int) -> bool:
    with socket.socket() as s:
        return s.connect_ex(("127.0.0.1", port)) == 0


def test_a_metaschedule_tune_through_a_real_rpc_tracker_and_the_tuned_module_runs(rpc_device):
    model, shape = _tiny(), (1, 64, 3)
    target = _tvm_env.parse_target("native")
    res = tune(model, shape, target, 6, tracker=rpc_device, trials_per_iter=3)
    assert res.trials_total == 6 and res.tasks >= 3
    records = (res.work_dir / "database_tuning_record.json").read_text().splitlines()
    assert len(records) >= 3  # measured on the device, committed to the database
    history = tvm_compile.tuning_history(res.work_dir)
    assert history["runs"][0]["device"] == f"rpc 127.0.0.1:{rpc_device.port} key robot"
    assert tvm_compile.is_tuned(model, shape, target)
    lib = tvm_compile.build_library(model, shape, target)
    assert not lib.name.endswith("-untuned.so")
    x = _batch(shape, seed=9)
    out = make_backend("tvm", model)(x)  # the tuned module runs here …
    assert np.abs(out - TorchBackend(model)(x)).max() <= 1e-4
    assert measure_remote(lib, shape, rpc_device, repeats=3) > 0  # … and on the device
    torch.manual_seed(0)
    robotnet = create_model("robotnet", num_classes=8, in_channels=3).eval()
    two_inputs = tvm_compile.build_library(robotnet, (1, 32, 3), target)  # points and its kNN index
    assert measure_remote(two_inputs, (1, 32, 3), rpc_device, model=robotnet, repeats=3) > 0
    with pytest.raises(RemoteError, match="no device is registered with key 'nano'"):
        tune(model, shape, target, 2, tracker=Tracker("127.0.0.1", rpc_device.port, "nano"))


def test_auto_races_tvm_once_the_model_was_tuned_for_this_shape(monkeypatch):
    model = _tiny()
    auto = make_backend("auto", model, candidates=("torch",))
    auto.warmup((1, 32, 3))
    assert set(auto.report["ms"]) == {"torch"}  # not tuned: an untuned TVM build is not worth racing
    monkeypatch.setattr(tvm_compile, "is_tuned", lambda model, shape, target: True)
    tuned = make_backend("auto", model, candidates=("torch",))
    tuned.warmup((1, 32, 3))  # a new cache key: raced again, tvm included and parity-checked
    assert set(tuned.report["ms"]) == {"torch", "tvm"}
    assert tuned.report["parity"]["tvm"]["labels_identical"]
