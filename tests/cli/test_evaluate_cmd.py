"""`evaluate_cmd.record_default`: a checkpoint keeps the figures of the labels `evaluate` gives by
default (for a block model: overlapping blocks), and `models --pretrained` lists them."""

from __future__ import annotations

import json

import pytest
import torch
from typer.testing import CliRunner

from _clouds import s3dis_tree
from lidarinspect.cli.evaluate_cmd import record_default
from lidarinspect.cli.main import app
from lidarinspect.core.errors import ParameterError, ReadError
from lidarinspect.models.checkpoint import load_checkpoint
from lidarinspect.train import TrainConfig, fit


def _tree(root):
    """A fake S3DIS tree: Area_1 to train on, Area_2 to validate on, Area_5 the test area."""
    return s3dis_tree(root, areas=(1, 2, 5), side=3.0, per_class=400)


def _fit(data, out, **kw):
    return fit(TrainConfig(data=str(data), model="robotnet", points=64, batch_size=4, epochs=1, block_size=1.0,
                           block_stride=1.0, out=str(out), progress=False, **kw)).best


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """A robotnet trained one epoch on the tree's Area_1, validated on Area_2."""
    root = tmp_path_factory.mktemp("rec")
    data = _tree(root)
    return _fit(data, root / "run", val_area=2), data


def test_record_default_keeps_the_overlapping_blocks_figures_evaluate_prints(trained, tmp_path):
    best, data = trained
    before = load_checkpoint(best)
    figures = record_default(best, data)
    after = load_checkpoint(best)
    # the weights and the rest of the contract are kept; only metrics.test_default is added
    assert after.state_dict.keys() == before.state_dict.keys()
    assert all(torch.equal(after.state_dict[k], before.state_dict[k]) for k in before.state_dict)
    assert {k: v for k, v in after.metrics.items() if k != "test_default"} == before.metrics
    assert after.contract["schema"] == before.contract["schema"]
    assert after.metrics["test_default"] == json.loads(json.dumps(figures))
    assert figures["block_stride"] == pytest.approx(1 / 3) and figures["split"] == "test"
    assert figures["scenes"] == ["Area_5/office_1"]
    # the figures are those `lidarinspect evaluate` prints by default
    out = tmp_path / "eval"
    res = CliRunner().invoke(app, ["evaluate", str(best), str(data), "--device", "cpu", "-o", str(out)])
    assert res.exit_code == 0, res.output
    rep = json.loads((out / "report.json").read_text())
    assert rep["block_stride"] == pytest.approx(figures["block_stride"])
    assert figures["miou"] == pytest.approx(rep["miou"]) and figures["points"] == rep["points_scored"]
    assert figures["iou"] == {c["name"]: c["iou"] for c in rep["per_class"]}
    # the checkpoint's own stride scores other labels: the figures are not the network-alone ones
    model = tmp_path / "model"
    res = CliRunner().invoke(app, ["evaluate", str(best), str(data), "--device", "cpu", "--block-stride", "model",
                                   "-o", str(model)])
    assert res.exit_code == 0, res.output
    assert json.loads((model / "report.json").read_text())["predictions"] < rep["predictions"]


def test_record_default_refuses_scenes_the_checkpoint_was_validated_on(tmp_path):
    data = _tree(tmp_path)
    best = _fit(data, tmp_path / "run", val_split="test")  # validated on the test area: not held out
    before = best.read_bytes()
    with pytest.raises(ParameterError, match="Area_5/office_1"):
        record_default(best, data)
    assert best.read_bytes() == before


def test_record_default_refuses_what_is_not_a_checkpoint(tmp_path):
    bad = tmp_path / "x.safetensors"
    bad.write_bytes(b"not a checkpoint")
    with pytest.raises(ReadError, match="x.safetensors"):
        record_default(bad, tmp_path)
    assert bad.read_bytes() == b"not a checkpoint"
