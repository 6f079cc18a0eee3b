"""`models --pretrained`'s figures (`models_cmd.listed_figures`): a context stage's only while it fits
the checkpoint's weights, else the checkpoint's `metrics.test_default`, else the network alone's."""

from __future__ import annotations

import shutil

import torch

from lidarinspect.cli.models_cmd import listed_figures
from lidarinspect.models.checkpoint import load_checkpoint, read_weights_digest, save_checkpoint
from lidarinspect.models.context import context_path, read_context_contract
from lidarinspect.models.pretrained import pretrained_info


def test_a_stage_fitted_to_other_weights_is_not_listed(tmp_path):
    shipped = pretrained_info("robotnet-catenary").path
    ckpt = tmp_path / "cat.safetensors"
    shutil.copy(shipped, ckpt)
    shutil.copy(context_path(shipped), context_path(ckpt))
    stage = read_context_contract(context_path(ckpt))
    assert read_weights_digest(ckpt) == stage["base_sha256"]
    figures, default = listed_figures(ckpt)
    assert default and figures == stage["test"]
    # retrained (other weights), its old stage still beside it: the network's own figures are listed
    loaded = load_checkpoint(ckpt)
    model = loaded.build_model()
    with torch.no_grad():
        next(model.parameters()).add_(0.01)
    save_checkpoint(ckpt, model, loaded.contract)
    assert read_weights_digest(ckpt) != stage["base_sha256"]
    figures, default = listed_figures(ckpt)
    assert not default and figures == loaded.metrics["test"]
    # with evaluate's defaults recorded, those are listed
    save_checkpoint(ckpt, model, {**loaded.contract, "metrics": {**loaded.metrics, "test_default": {"miou": 0.5}}})
    assert listed_figures(ckpt) == ({"miou": 0.5}, True)


def test_without_a_stage_the_recorded_defaults_or_the_network_alone(tmp_path):
    shipped = pretrained_info("robotnet-building").path
    ckpt = tmp_path / "bld.safetensors"
    shutil.copy(shipped, ckpt)
    loaded = load_checkpoint(ckpt)
    figures, default = listed_figures(ckpt)
    assert default and figures == loaded.metrics["test_default"]
    metrics = {k: v for k, v in loaded.metrics.items() if k != "test_default"}
    save_checkpoint(ckpt, loaded.build_model(), {**loaded.contract, "metrics": metrics})
    assert listed_figures(ckpt) == (loaded.metrics["test"], False)
