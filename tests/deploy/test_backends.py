"""Inference backends: eager and compiled PyTorch give the same log-probabilities."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from lidarinspect.core.errors import MissingTool, ParameterError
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
    assert compiled.name == "compile"


def test_compiled_backend_without_a_compiler_says_what_to_install(monkeypatch):
    monkeypatch.setattr(backends_module, "_cxx_compiler", lambda: None)
    with pytest.raises(MissingTool, match="C\\+\\+ compiler.*--backend torch"):
        make_backend("compile", _model())
