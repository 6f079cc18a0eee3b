"""ONNX export: a valid graph that reloads, carries the checkpoint's contract and matches eager."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from typer.testing import CliRunner

from lidarinspect.cli.main import app
from lidarinspect.core.errors import ParameterError
from lidarinspect.deploy.export import export_onnx, read_onnx_contract
from lidarinspect.models.pretrained import load_pretrained


def test_exported_pretrained_model_is_valid_reloads_and_matches_eager(tmp_path):
    import onnx
    import onnxruntime as ort

    dest = export_onnx("robotnet-catenary", tmp_path / "rn.onnx")
    onnx.checker.check_model(onnx.load(str(dest)))
    ckpt = load_pretrained("robotnet-catenary")
    contract = read_onnx_contract(dest)
    assert contract == ckpt.contract and contract["model"]["name"] == "robotnet"
    x = np.random.default_rng(0).random((2, 300, 3)).astype(np.float32)
    session = ort.InferenceSession(str(dest), providers=["CPUExecutionProvider"])
    (got,) = session.run(None, {"points": x})
    with torch.no_grad():
        want = ckpt.build_model().eval()(torch.from_numpy(x)).numpy()
    assert got.shape == (2, 300, 8) and np.abs(got - want).max() <= 1e-4
    assert np.array_equal(got.argmax(-1), want.argmax(-1))


def test_export_command_and_bad_requests(tmp_path):
    result = CliRunner().invoke(app, ["export", "--model", "robotnet-building", "--format", "onnx",
                                      "-o", str(tmp_path / "b.onnx")])
    assert result.exit_code == 0, result.output
    assert read_onnx_contract(tmp_path / "b.onnx")["schema"]["name"] == "s3dis"
    with pytest.raises(ParameterError, match=r"\.onnx"):
        export_onnx("robotnet-catenary", tmp_path / "x.pt")
    bad = CliRunner().invoke(app, ["export", "--model", "robotnet-catenary", "--format", "tflite",
                                   "-o", str(tmp_path / "x.tflite")])
    assert isinstance(bad.exception, ParameterError) and "available: onnx" in str(bad.exception)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["b.onnx"]
