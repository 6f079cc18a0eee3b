"""The sampling plan read from a checkpoint contract, the block stride chosen at inference, and the
intensity scale a model was trained on."""

import numpy as np
import pytest

from lidarinspect.cli.segment_cmd import parse_block_stride
from lidarinspect.core.errors import FieldScaleMismatch, MissingField, ParameterError
from lidarinspect.models.pretrained import resolve_checkpoint
from lidarinspect.segment import SamplingPlan, Segmenter
from lidarinspect.segment._plan import check_intensity_scale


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


def test_intensity_on_another_scale_than_in_training_is_refused():
    plan = SamplingPlan(kind="windows", points=300, features=("xyz", "intensity"), intensity_p99=120.0)
    rng = np.random.default_rng(0)
    lms = rng.uniform(0, 120 / 0.99, 10_000)  # 99th percentile ~120
    check_intensity_scale(lms, plan, "m", "scan.las")  # as trained
    check_intensity_scale(lms * 7.5, plan, "m", "scan.las")  # another class mix or unit: within x 8
    check_intensity_scale(lms / 7.5, plan, "m", "scan.las")
    with pytest.raises(FieldScaleMismatch, match=r"scan\.las.*another scale") as err:
        check_intensity_scale(lms * 256, plan, "m", "scan.las")  # 16-bit LAS intensities
    assert "120" in str(err.value) and "'m'" in str(err.value) and isinstance(err.value, MissingField)
    with pytest.raises(FieldScaleMismatch, match="no intensity recorded"):
        check_intensity_scale(np.zeros(500), plan, "m", "scan.las")
    with pytest.raises(FieldScaleMismatch):
        check_intensity_scale(lms / 255, plan, "m", "scan.las")  # normalised 0..1
    # nothing to check: the model does not read intensity, or its contract has no record
    check_intensity_scale(lms * 256, SamplingPlan(kind="windows", points=300, features=("xyz",), intensity_p99=120.0),
                          "m", "scan.las")
    check_intensity_scale(lms * 256, SamplingPlan(kind="windows", points=300, features=("xyz", "intensity")),
                          "m", "scan.las")
    contract = {"points_per_sample": 300, "features": ["xyz", "intensity"], "schema": {"name": "catenary"},
                "normalization": {"dataset": "CatenaryWindows", "intensity_p99": 120.0}}
    assert SamplingPlan.from_contract(contract).intensity_p99 == 120.0
