"""Parameter / MAC counting (``models.complexity``) and the ``models`` CLI command."""

from __future__ import annotations

import pytest
import torch
import typer
from torch import nn
from typer.testing import CliRunner

from lidarinspect.cli.models_cmd import models
from lidarinspect.core.errors import ParameterError
from lidarinspect.models import create_model, list_models
from lidarinspect.models.complexity import (
    complexity_table,
    count_macs,
    count_parameters,
    human_count,
)


class PerPoint(nn.Module):
    """(B, N, C) → a grouped kernel-3 conv over N, then a linear layer: MACs known by hand."""

    def __init__(self, c: int = 4) -> None:
        super().__init__()
        self.conv = nn.Conv1d(c, 8, 3, padding=1, groups=2)
        self.fc = nn.Linear(8, 5)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        h = torch.relu(self.conv(x.transpose(1, 2))).transpose(1, 2)
        return self.fc(h * 2.0)  # the element-wise product is not counted


def test_count_parameters():
    m = PerPoint()
    assert count_parameters(m) == (8 * 2 * 3 + 8) + (8 * 5 + 5)
    m.fc.requires_grad_(False)
    assert count_parameters(m, trainable_only=True) == 8 * 2 * 3 + 8


def test_count_macs_by_hand_and_mode_restored():
    m = PerPoint().train()
    macs = count_macs(m, points=10, in_channels=4, batch=3)
    assert macs == 3 * 10 * (8 * 2 * 3) + 3 * 10 * 8 * 5  # grouped conv: C_in/groups per output
    assert m.training  # restored


def test_count_macs_counts_knn_matmul_and_scales_with_points():
    net = create_model("robotnet")
    m300, m600 = count_macs(net, points=300), count_macs(net, points=600)
    # RobotNet: MACs = a·N (per point / per neighbour pair) + 3·N² (kNN matmul) + const (C_attention)
    const = 3 * 2 * (64 * 4 + 4 * 64)
    assert (m300 - 3 * 300**2 - const) * 2 == m600 - 3 * 600**2 - const
    assert count_macs("robotnet", points=300) == m300
    assert count_macs(net, points=300, batch=2) == 2 * m300  # every term is per cloud


def test_bad_sizes_raise_parameter_error():
    with pytest.raises(ParameterError, match="points"):
        count_macs(PerPoint(), points=0, in_channels=4)
    with pytest.raises(ParameterError, match="batch"):
        count_macs(PerPoint(), batch=-1, in_channels=4)
    with pytest.raises(ParameterError, match="unknown model"):
        count_macs("no_such_net")


def test_complexity_table_rows():
    rows = complexity_table(["robotnet"], points=64)
    (row,) = rows
    assert row.name == "robotnet" and row.points == 64 and "RobotNet" in row.description
    assert row.parameters == count_parameters(create_model("robotnet"))
    assert row.macs == count_macs("robotnet", points=64)
    assert [r.name for r in complexity_table(points=16)] == list_models()


@pytest.mark.parametrize("baseline", ["pointnet", "pointnet2_ssg", "pointnet2_msg", "lin_knn"])
def test_robotnet_has_at_least_9_30_percent_fewer_parameters(baseline):
    """Seed 000 §5.2 (Fig. 8b); the MAC claim is reported by benchmarks/complexity.py instead."""
    assert baseline in list_models()
    ours = count_parameters(create_model("robotnet"))
    assert ours <= (1 - 0.093) * count_parameters(create_model(baseline))


def test_human_count():
    assert human_count(161_586) == "161.6 k"
    assert human_count(53_124_072) == "53.12 M"
    assert human_count(1.5e9) == "1.50 G"
    assert human_count(12) == "12"


def _app() -> typer.Typer:
    app = typer.Typer()
    app.command("models")(models)

    @app.callback()
    def _root() -> None:
        """test app"""

    return app


def test_models_command_lists_every_model():
    result = CliRunner().invoke(_app(), ["models", "--points", "64"], env={"COLUMNS": "250"})
    assert result.exit_code == 0, result.output
    for name in list_models():
        assert name in result.output
    assert "MACs @ 64 pts" in result.output
    assert f"{count_parameters(create_model('robotnet')):,}" in result.output
    assert human_count(count_macs("robotnet", points=64)) in result.output
    assert "Tu et al., Sensors 2022" in result.output


def test_models_command_bad_points():
    result = CliRunner().invoke(_app(), ["models", "--points", "0"])
    assert isinstance(result.exception, ParameterError)
