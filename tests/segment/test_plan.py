"""The sampling plan read from a checkpoint contract, and the block stride chosen at inference."""

import pytest

from lidarinspect.cli.segment_cmd import parse_block_stride
from lidarinspect.core.errors import ParameterError
from lidarinspect.models.pretrained import resolve_checkpoint
from lidarinspect.segment import SamplingPlan, Segmenter


def test_block_stride_overrides_only_block_plans():
    blocks = SamplingPlan.from_contract(resolve_checkpoint("robotnet-building").contract)
    windows = SamplingPlan.from_contract(resolve_checkpoint("robotnet-catenary").contract)
    assert blocks.kind == "blocks" and blocks.stride == blocks.block_size == 1.0  # as trained
    assert blocks.with_block_stride("auto").stride == pytest.approx(1 / 3)
    assert blocks.with_block_stride(0.5).stride == 0.5 and blocks.with_block_stride(None) == blocks
    assert windows.with_block_stride("auto") == windows  # frame windows step in frames: untouched
    for bad in (0.0, 1.5):
        with pytest.raises(ParameterError, match="block stride"):
            blocks.with_block_stride(bad)


def test_the_segmenter_and_the_command_line_take_a_block_stride():
    assert Segmenter(scene="building").load("building")[2].stride == pytest.approx(1 / 3)  # the default
    assert Segmenter(scene="building", block_stride=None).load("building")[2].stride == 1.0
    with pytest.raises(ParameterError):
        Segmenter(block_stride=-1)
    assert parse_block_stride("auto") == "auto" and parse_block_stride("model") is None and parse_block_stride("0.5") == 0.5
    for bad in ("fast", "0", "-2"):
        with pytest.raises(ParameterError, match="--block-stride"):
            parse_block_stride(bad)
