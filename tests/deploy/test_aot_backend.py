"""The torch-aot backend: RobotNet's network compiled once by AOTInductor, cached, run on distinct points."""

from __future__ import annotations

import os

import numpy as np
import pytest
import torch

from lidarinspect.core.errors import MissingTool, ParameterError
from lidarinspect.deploy import TorchBackend, aot_backend, make_backend
from lidarinspect.models import create_model
from lidarinspect.preprocess.tiling import cover_chunk

CHANNELS = 4


@pytest.fixture(scope="module")
def compiled(tmp_path_factory):
    """(model, backend) with the package compiled into a fresh cache (once for the module)."""
    old = os.environ.get("LIDARINSPECT_CACHE")
    os.environ["LIDARINSPECT_CACHE"] = str(tmp_path_factory.mktemp("cache"))
    torch.manual_seed(0)
    model = create_model("robotnet", num_classes=5, in_channels=CHANNELS).eval()
    backend = make_backend("torch-aot", model)
    backend.warmup((2, 64, CHANNELS))
    yield model, backend
    if old is None:
        os.environ.pop("LIDARINSPECT_CACHE")
    else:
        os.environ["LIDARINSPECT_CACHE"] = old


def topped_up(sizes: list[int], points: int, seed: int = 0) -> np.ndarray:
    """Samples as cover sampling makes them: ``n`` distinct points topped up with copies."""
    rng = np.random.default_rng(seed)
    out = []
    for n in sizes:
        cloud = (rng.random((n, CHANNELS)) * [0.5, 3.0, 2.0, 1.0]).astype(np.float32)
        out.append(cloud[cover_chunk(n, points, 0, rng)])
    return np.stack(out)


def test_the_first_use_compiles_into_the_cache(compiled):
    model, backend = compiled
    assert backend.compiled_now and backend.path.is_file() and backend.path.suffix == ".pt2"
    assert backend.path == aot_backend.aot_package_path(model, CHANNELS)
    assert str(backend.path).startswith(os.environ["LIDARINSPECT_CACHE"])
    assert [p.name for p in backend.path.parent.iterdir()] == [backend.path.name]  # no temporary left


@pytest.mark.parametrize("sizes,points", [([40, 64, 7, 30], 64), ([3], 64), ([64, 64], 64), ([100, 300], 512)])
def test_labels_match_eager_pytorch(compiled, sizes, points):
    model, backend = compiled
    batch = topped_up(sizes, points, seed=len(sizes))
    ref = TorchBackend(model)(batch)
    out = backend(batch)
    assert out.shape == ref.shape == (len(sizes), points, 5)
    np.testing.assert_allclose(out, ref, atol=1e-4, rtol=1e-4)
    assert np.array_equal(out.argmax(-1), ref.argmax(-1))


def test_a_later_backend_loads_the_package_without_compiling(compiled, monkeypatch):
    model, backend = compiled

    def no_compile(*args, **kwargs):
        raise AssertionError("compiled although the cache holds the package")

    monkeypatch.setattr(aot_backend, "compile_package", no_compile)
    again = make_backend("torch-aot", model)
    batch = topped_up([20, 50], 64, seed=9)
    assert np.array_equal(again(batch), backend(batch))
    assert not again.compiled_now


def test_a_damaged_package_is_compiled_again(compiled, monkeypatch):
    model, backend = compiled
    good = backend.path.read_bytes()
    calls = []

    def recompile(model_, channels, dest):  # stands in for the ~1 min compilation: the good package
        calls.append(dest)
        dest.write_bytes(good)

    monkeypatch.setattr(aot_backend, "compile_package", recompile)
    backend.path.write_bytes(b"not a package")
    again = make_backend("torch-aot", model)
    batch = topped_up([10, 64], 64, seed=4)
    out = again(batch)
    assert calls == [backend.path] and again.compiled_now
    assert np.array_equal(out.argmax(-1), TorchBackend(model)(batch).argmax(-1))


def test_bad_inputs_and_models_are_refused(compiled, monkeypatch):
    model, backend = compiled
    with pytest.raises(ParameterError, match="input channels"):
        backend(np.zeros((1, 64, CHANNELS + 1), np.float32))
    with pytest.raises(ParameterError, match=r"\(B, N, C\)"):
        backend(np.zeros((64, CHANNELS), np.float32))
    with pytest.raises(ParameterError, match="PointNet.*torch-compile"):
        make_backend("torch-aot", create_model("pointnet", num_classes=3, in_channels=3))
    monkeypatch.setattr(aot_backend, "_cxx_compiler", lambda: None)
    with pytest.raises(MissingTool, match="C\\+\\+ compiler"):
        make_backend("torch-aot", model)


def test_auto_races_it_once_its_package_is_cached(compiled):
    from lidarinspect.deploy.auto import AutoBackend

    model, _ = compiled
    auto = AutoBackend(model, candidates=("torch",), repeats=2)
    auto.warmup((2, 64, CHANNELS))
    assert set(auto.report["ms"]) == {"torch", "torch-aot"}
    assert auto.report["parity"]["torch-aot"]["labels_identical"]
    other = create_model("robotnet", num_classes=5, in_channels=CHANNELS)  # other weights: nothing cached
    assert "torch-aot" not in AutoBackend(other, candidates=("torch",))._race_candidates((2, 64, CHANNELS))
