"""`lidarinspect train-context`: fits a stage beside a checkpoint that `segment` and `evaluate` then run;
refuses scenes the checkpoint trained on, block models and a pretrained name without --out."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest
from typer.testing import CliRunner

from lidarinspect import io
from lidarinspect.cli.main import app
from lidarinspect.core.errors import LidarInspectError
from lidarinspect.models.context import context_path, load_context
from lidarinspect.models.pretrained import load_pretrained, pretrained_info
from lidarinspect.segment import Segmenter

runner = CliRunner()


@pytest.fixture(scope="module")
def scenes(tmp_path_factory):
    folder = tmp_path_factory.mktemp("ctx_data")
    for seed, split in (("515151", "train"), ("525252", "val")):
        r = runner.invoke(app, ["simulate", "catenary", "--km", "0.08", "--seed", seed, "--split", split, "-o", str(folder)])
        assert r.exit_code == 0, r.output
    return folder


def test_fit_then_segment_and_evaluate_use_it(tmp_path, scenes):
    ckpt = tmp_path / "mine.safetensors"
    shutil.copy(pretrained_info("robotnet-catenary").path, ckpt)
    r = runner.invoke(app, ["train-context", str(ckpt), str(scenes), "--epochs", "1", "--hidden", "16", "--threads", "1"])
    assert r.exit_code == 0, r.output
    stage = load_context(context_path(ckpt), load_pretrained("robotnet-catenary"))
    assert stage.contract["trained_on"]["scenes"] == ["catenary-s515151"] and stage.contract["hidden"] == 16
    cloud = io.read(scenes / "catenary-s525252.las")
    with_ctx = Segmenter(model=str(ckpt), scene="catenary", refine=False)
    assert with_ctx.context_stage("catenary") is not None
    a = with_ctx.predict(cloud)
    b = Segmenter(model=str(ckpt), scene="catenary", refine=False, context=False).predict(cloud)
    assert np.array_equal(a.logp, b.logp)  # the same network evidence ...
    assert np.array_equal(a.labels, stage.relabel(cloud.xyz, cloud.fields["frame"], _prob(b)).astype(np.uint8))
    out = tmp_path / "ev"
    r = runner.invoke(app, ["evaluate", str(ckpt), str(scenes), "--split", "val", "-o", str(out), "--no-refine"])
    assert r.exit_code == 0, r.output
    report = json.loads((out / "report.json").read_text())
    assert report["context"] is True and "context stage" in r.output
    truth = np.asarray(cloud.fields["label"])
    r = runner.invoke(app, ["evaluate", str(ckpt), str(scenes), "--split", "val", "-o", str(tmp_path / "ev0"),
                            "--no-refine", "--no-context"])
    assert r.exit_code == 0, r.output
    plain = json.loads((tmp_path / "ev0" / "report.json").read_text())
    assert plain["context"] is False
    # evaluate's windows are segment's up to the frame stride; a one-epoch stage moves OA far more than that
    ctx_oa, plain_oa = np.mean(a.labels == truth), np.mean(b.labels == truth)
    assert abs(report["overall_accuracy"] - ctx_oa) < 0.01 and abs(plain["overall_accuracy"] - plain_oa) < 0.01
    assert abs(ctx_oa - plain_oa) > 0.02


def _prob(pred):
    from lidarinspect.models.context import softmax_evidence

    return softmax_evidence(pred.logp, pred.votes)


def _refused(args, match):
    r = runner.invoke(app, args)
    assert isinstance(r.exception, LidarInspectError) and r.exit_code != 0, r.output
    assert match in str(r.exception), str(r.exception)


def test_refusals(tmp_path, scenes):
    _refused(["train-context", "robotnet-catenary", str(scenes)], "--out")
    _refused(["train-context", "robotnet-building", str(scenes), "-o", str(tmp_path / "x.safetensors")], "building model")
    trained = tmp_path / "trained"
    r = runner.invoke(app, ["simulate", "catenary", "--km", "0.03", "--seed", "1000", "-o", str(trained)])
    assert r.exit_code == 0, r.output
    _refused(["train-context", "robotnet-catenary", str(trained), "-o", str(tmp_path / "y.safetensors")],
             "(catenary-s1000) trained the checkpoint")
    assert not (tmp_path / "y.safetensors").exists()
    ckpt = tmp_path / "plain.safetensors"
    shutil.copy(pretrained_info("robotnet-catenary").path, ckpt)
    _refused(["evaluate", str(ckpt), str(scenes), "--split", "val", "--context", "-o", str(tmp_path / "e")],
             "no context stage")
    _refused(["segment", "--stream", "x.frames.npz", "--context", "-o", str(tmp_path / "s.las")],
             "--context applies to files")


def test_score_keeps_the_held_out_figures_evaluate_prints(tmp_path, scenes):
    held = tmp_path / "held"
    r = runner.invoke(app, ["simulate", "catenary", "--km", "0.05", "--seed", "535353", "--split", "test", "-o", str(held)])
    assert r.exit_code == 0, r.output
    ckpt = tmp_path / "mine.safetensors"
    shutil.copy(pretrained_info("robotnet-catenary").path, ckpt)
    _refused(["train-context", str(ckpt), str(scenes), "--score", str(scenes)], "no test split")
    _refused(["train-context", str(ckpt), str(held), "--split", "test", "--score", str(held)],
             "(catenary-s535353, …) are ones the stage is fitted on")
    assert not context_path(ckpt).exists()  # both refused before fitting
    r = runner.invoke(app, ["train-context", str(ckpt), str(scenes), "--epochs", "1", "--hidden", "16",
                            "--threads", "1", "--score", str(held)])
    assert r.exit_code == 0, r.output
    scored = load_context(context_path(ckpt), load_pretrained("robotnet-catenary")).contract["test"]
    assert scored["scenes"] == ["catenary-s535353"] and scored["refine"] is True  # what it scored, and how
    r = runner.invoke(app, ["evaluate", str(ckpt), str(held), "-o", str(tmp_path / "ev")])
    assert r.exit_code == 0, r.output
    report = json.loads((tmp_path / "ev" / "report.json").read_text())
    assert report["context"] is True and report["refine"] is True
    assert scored["miou"] == pytest.approx(report["miou"]) and scored["points"] == report["points_scored"]
    assert set(scored["iou"]) == {c["name"] for c in report["per_class"]} and f"{100 * report['miou']:.2f} %" in r.output
