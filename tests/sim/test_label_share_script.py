"""scripts/label_share.py: the per-class share of each point's echo energy that its label's element gave."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

SCRIPT = Path(__file__).parents[2] / "scripts" / "label_share.py"


def _table(rule: str) -> dict[str, tuple[int, float]]:
    out = subprocess.run([sys.executable, str(SCRIPT), "--seeds", "7", "--km", "0.12", "--label-rule", rule],
                         capture_output=True, text=True, check=True).stdout
    assert f"label rule {rule}" in out.splitlines()[0]
    rows = {}
    for line in out.splitlines()[2:]:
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
