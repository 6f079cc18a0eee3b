"""scripts/label_share.py: the per-class share of each point's echo energy that its label's element gave."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

SCRIPT = Path(__file__).parents[2] / "scripts" / "label_share.py"


def _run(*args: str) -> list[str]:
    return subprocess.run([sys.executable, str(SCRIPT), "--seeds", "7", "--km", "0.12", *args],
                          capture_output=True, text=True, check=True).stdout.splitlines()


def _table(rule: str) -> dict[str, tuple[int, float]]:
    out = _run("--label-rule", rule)
    assert f"label rule {rule}" in out[0]
    rows = {}
    for line in out[2:]:
        name, points, below_half = line[:18].strip(), line[18:27], line[27:36]
        rows[name] = (int(points.replace(",", "")), float(below_half.rstrip("% ")))
    return rows


@pytest.mark.parametrize("rule", ["nearest", "dominant"])
def test_label_share_script_runs_the_simulator_and_prints_every_seen_class(rule: str) -> None:
    rows = _table(rule)
    assert {"contact wire", "catenary wire", "pole", "dropper"} <= set(rows)
    assert all(points > 0 and 0.0 <= share <= 100.0 for points, share in rows.values())
    if rule == "dominant":  # each point names the element that gave it most energy
        assert all(share < 2.0 for _, share in rows.values())
    else:  # the nearest surface names the point: grazed droppers take little of their echo's energy
        assert rows["dropper"][1] > 5.0


def test_label_share_script_splits_a_models_errors_by_the_share() -> None:
    out = _run("--model", "robotnet-catenary")
    at = out.index("robotnet-catenary (no refinement): errors on points with < 50 % of their energy from their element")
    rows = {line[:18].strip(): line[18:].split() for line in out[at + 2:]}
    assert {"contact wire", "catenary wire", "pole"} <= set(rows)
    for iou, fn, fn_low, fp, fp_low, iou_rest in rows.values():
        assert 0 <= int(fn_low) <= int(fn) and 0 <= int(fp_low) <= int(fp)
        assert 0.0 <= float(iou) <= 100.0 and 0.0 <= float(iou_rest) <= 100.0
    assert float(rows["contact wire"][0]) > 95.0  # the shipped model gets the contact wire right
