"""Inference backends: eager and compiled PyTorch give the same log-probabilities."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from lidarinspect.core.errors import MissingDependency, MissingTool, ParameterError
from lidarinspect.deploy import BACKENDS, CompiledBackend, TorchBackend, make_backend
from lidarinspect.deploy import backends as backends_module
from lidarinspect.models import create_model


def _model() -> torch.nn.Module:
    torch.manual_seed(0)
    return create_model("robotnet", num_classes=8, in_channels=3).eval()


def _batch(b: int, n: int = 64, seed: int = 0) -> np.ndarray:
    return (np.random.default_rng(seed).random((b, n, 3)) * 3).astype(np.float32)


def test_torch_backend_returns_log_probabilities():
    be = make_backend("torch", _model())
    out = be(_batch(2))
    assert isinstance(be, TorchBackend) and out.shape == (2, 64, 8) and out.dtype == np.float32
    assert np.allclose(np.exp(out).sum(-1), 1.0, atol=1e-4)
    with pytest.raises(ParameterError, match=r"\(B, N, C\)"):
        be(np.zeros((64, 3), np.float32))


def test_torch_backend_evaluates_repeated_points_once_with_the_same_result():
    model = _model()
    rng = np.random.default_rng(3)
    distinct = rng.random((2, 40, 3)).astype(np.float32) * 3
    batch = np.concatenate([distinct, distinct[:, :24]], axis=1)  # cover top-up: 24 copies each
    calls = []
    model.register_forward_pre_hook(lambda mod, args: calls.append(args[0].shape))
    fast, slow = TorchBackend(model), TorchBackend(model, distinct=False)
    a = fast(batch)
    assert calls == []  # forward() was not called: the 80 distinct points ran, not 128 slots
    b = slow(batch)
    assert calls == [(2, 64, 3)]
    assert np.allclose(a, b, atol=1e-4) and np.array_equal(a.argmax(-1), b.argmax(-1))


def test_torch_backend_kdtree_knn_matches_the_models_own_search():
    model = _model()
    x = _batch(3, seed=4)
    eager, kd = TorchBackend(model), TorchBackend(model, knn="kdtree")
    assert eager.knn == "torch" and kd.knn == "kdtree"
    a, b = eager(x), kd(x)
    assert np.abs(a - b).max() <= 1e-4 and np.array_equal(a.argmax(-1), b.argmax(-1))
    with pytest.raises(ParameterError, match="knn must be one of torch, kdtree, grid"):
        TorchBackend(model, knn="faiss")


def test_unknown_backend_lists_the_known_ones():
    with pytest.raises(ParameterError, match="available: " + ", ".join(BACKENDS)):
        make_backend("tensorrt", _model())


def test_compiled_backend_matches_eager_and_pads_short_batches():
    model = _model()
    eager, compiled = TorchBackend(model), CompiledBackend(model)
    compiled.warmup((3, 64, 3))
    full, short = _batch(3, seed=1), _batch(2, seed=2)
    assert np.allclose(compiled(full), eager(full), atol=1e-4)
    out = compiled(short)  # padded to the warm-up batch of 3 internally, 2 rows back
    assert out.shape == (2, 64, 8)
    assert np.allclose(out, eager(short), atol=1e-4)
    assert compiled.name == "torch-compile" and make_backend("compile", model).name == "torch-compile"


def test_compiled_backend_without_a_compiler_says_what_to_install(monkeypatch):
    monkeypatch.setattr(backends_module, "_cxx_compiler", lambda: None)
    with pytest.raises(MissingTool, match="C\\+\\+ compiler.*--backend torch"):
        make_backend("torch-compile", _model())


def test_onnxruntime_backend_matches_eager_and_caches_by_weights(tmp_path, monkeypatch):
    monkeypatch.setenv("LIDARINSPECT_CACHE", str(tmp_path))
    model = _model()
    eager, ort_be = TorchBackend(model), make_backend("onnxruntime", model)
    x = _batch(2, n=100, seed=3)
    assert np.abs(ort_be(x) - eager(x)).max() <= 1e-4
    y = _batch(3, n=37, seed=4)  # another batch and point count: dynamic axes
    assert np.abs(ort_be(y) - eager(y)).max() <= 1e-4
    assert ort_be.path is not None and ort_be.path.parent == tmp_path / "onnx"
    again = make_backend("onnxruntime", model)
    again(x)
    assert again.path == ort_be.path  # the same weights reuse the cached graph
    with torch.no_grad():
        model.classifier.bias.add_(1.0)  # a changed model gets a new graph
    changed = make_backend("onnxruntime", model)
    changed(x)
    assert changed.path != ort_be.path and len(list((tmp_path / "onnx").glob("*.onnx"))) == 2


def test_onnxruntime_backend_without_the_package_gives_an_install_hint(monkeypatch):
    import builtins

    real_import = builtins.__import__

    def fake_import(name, *args, **kwargs):
        if name == "onnxruntime":
            raise ImportError("no onnxruntime")
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", fake_import)
    with pytest.raises(MissingDependency, match=r"pip install 'lidarinspect\[deploy\]'"):
        make_backend("onnxruntime", _model())


def test_auto_backend_picks_a_parity_keeping_backend_and_caches_the_choice(tmp_path, monkeypatch):
    from lidarinspect.deploy.auto import AutoBackend

    monkeypatch.setenv("LIDARINSPECT_CACHE", str(tmp_path))
    model = _model()
    auto = make_backend("auto", model)
    auto.warmup((2, 64, 3))
    report = auto.report
    assert report["chosen"] in ("torch", "torch+grid+fused", "onnxruntime", "openvino")
    assert set(report["ms"]) == {"torch", "torch+grid+fused", "onnxruntime", "openvino"}
    assert report["parity"][report["chosen"]]["labels_identical"] and auto.name == f"auto:{report['chosen']}"
    x = _batch(2)
    assert np.abs(auto(x) - TorchBackend(model)(x)).max() <= 1e-4
    monkeypatch.setattr(AutoBackend, "_race", lambda self, shape: pytest.fail("the cached choice was not reused"))
    again = make_backend("auto", model)
    again.warmup((2, 64, 3))
    assert again.report == report


def test_auto_backend_never_picks_a_backend_that_breaks_parity(tmp_path, monkeypatch):
    monkeypatch.setenv("LIDARINSPECT_CACHE", str(tmp_path))
    real = backends_module.make_backend

    class FastButWrong:
        name = "onnxruntime"

        def __init__(self, model, **options):
            pass

        def warmup(self, shape):
            pass

        def __call__(self, batch):
            return np.zeros((*batch.shape[:2], 8), np.float32)  # instant, and wrong

    monkeypatch.setattr(backends_module, "make_backend",
                        lambda name, model, **kw: FastButWrong(model) if name == "onnxruntime" else real(name, model, **kw))
    auto = real("auto", _model(), candidates=("torch", "onnxruntime"))
    auto.warmup((2, 64, 3))
    assert auto.report["chosen"] == "torch"
    assert auto.report["ms"]["onnxruntime"] < auto.report["ms"]["torch"]
    assert auto.report["parity"]["onnxruntime"]["p999_abs_logp"] > 1e-4


@pytest.mark.parametrize("name", ["openvino", "openvino-bf16"])
def test_openvino_backend_f32_matches_eager_bf16_only_when_asked(name, tmp_path, monkeypatch):
    monkeypatch.setenv("LIDARINSPECT_CACHE", str(tmp_path))
    model = _model()
    be = make_backend(name, model)
    x = _batch(2, n=80, seed=7)
    out, ref = be(x), TorchBackend(model)(x)
    assert out.shape == ref.shape == (2, 80, 8) and be.name == name
    if name == "openvino":
        assert np.quantile(np.abs(out - ref), 0.999) <= 1e-4
        assert np.array_equal(out.argmax(-1), ref.argmax(-1))
    else:
        assert np.isfinite(out).all()  # reduced precision: runs, parity not promised


def test_variant_names_pick_the_knn_and_kernels_and_auto_races_the_fused_form(tmp_path, monkeypatch):
    model = _model()
    be = make_backend("torch+grid+fused", model)
    assert isinstance(be, TorchBackend) and (be.knn, be.kernels) == ("grid", "fused")
    assert (make_backend("torch+numba+kdtree", model).knn, make_backend("torch+numba", model).kernels) == ("kdtree", "numba")
    with pytest.raises(ParameterError, match="unknown variant 'faiss'; known: torch, kdtree, grid, numba, fused"):
        make_backend("torch+faiss", model)
    with pytest.raises(ParameterError, match="knn given twice"):
        make_backend("torch+grid", model, knn="kdtree")
    with pytest.raises(ParameterError, match="only torch, torch-aot take"):
        make_backend("onnxruntime+grid", model)
    monkeypatch.setenv("LIDARINSPECT_CACHE", str(tmp_path))
    auto = make_backend("auto", model, candidates=("torch", "torch+grid+fused"))
    auto.warmup((2, 64, 3))
    assert set(auto.report["ms"]) == {"torch", "torch+grid+fused"}
    assert auto.report["parity"]["torch+grid+fused"]["p999_abs_logp"] <= 1e-4
    assert auto.report["parity"]["torch+grid+fused"]["labels_identical"]
    again = make_backend("auto", model, candidates=("torch", "torch+grid+fused"))
    again.warmup((2, 64, 3))  # from the cache: the chosen name builds again
    assert again.report == auto.report and np.array_equal(again(_batch(2)), auto(_batch(2)))
