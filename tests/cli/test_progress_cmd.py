"""`lidarinspect progress` on a simulated building folder, and `lidarinspect reference`."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from _buildings import FAST, ROOMS, SEED
from lidarinspect import io
from lidarinspect.progress import NO_TRAJECTORY_WARNING, load_reference
from lidarinspect.sim.building_survey import simulate_building_survey, write_building_survey


def run(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "lidarinspect.cli.main", *args], capture_output=True, text=True, cwd=cwd)


def test_progress_writes_the_report_and_finds_the_missing_elements(tmp_path):
    sv = simulate_building_survey(SEED, 0.7, ROOMS, **FAST)
    paths = write_building_survey(sv, tmp_path, "scan")
    out = tmp_path / "report"
    r = run("progress", "--scan", str(paths["scan"]), "--design", str(paths["design_mesh"]), "-o", str(out),
            "--scan-labels", "file", "--spacing", "0.03", "--ros-bag", str(tmp_path / "progress.bag"))
    assert r.returncode == 0, r.stderr
    assert "registration: fitness" in r.stdout and "completion" in r.stdout
    assert "no trajectory" not in r.stdout  # scan.poses.npz beside the scan: the visibility analysis ran
    result = json.loads((out / "progress.json").read_text())
    assert result["warnings"] == []
    assert result["registration"]["translation_m"] < 0.02 and result["registration"]["rotation_deg"] < 0.2
    truth = {e["id"]: e for e in json.loads(paths["truth"].read_text())["elements"]}
    missing = {e["id"] for e in result["elements"] if e["status"] == "missing"}
    assert missing == {i for i, t in truth.items() if not t["built"]}
    assert result["message"]["reference_file"].endswith("design.glb") and len(result["message"]["class_names"]) == 13
    html = (out / "report.html").read_text()
    assert html.count("data:image/png;base64,") == 3 and "Missing and partial elements" in html
    md = (out / "report.md").read_text()
    assert "| wall |" in md and "completion.png" in md
    for name in ("completion.png", "deviation.png", "status_map.png", "deviation.ply"):
        assert (out / name).stat().st_size > 1000
    # the result for ROS (seed 001): the JSON on /progress/report, the heat map on /progress/cloud
    from rosbags.highlevel import AnyReader

    with AnyReader([tmp_path / "progress.bag"]) as reader:
        msgs = {c.topic: reader.deserialize(raw, c.msgtype) for c, _, raw in reader.messages()}
    assert json.loads(msgs["/progress/report"].data) == result
    heat = io.read(tmp_path / "progress.bag", topic="/progress/cloud")
    ply = io.read(out / "deviation.ply")
    assert len(heat) == len(ply) and np.allclose(heat.fields["deviation"], ply.fields["deviation"], equal_nan=True)
    heat = io.read(out / "deviation.ply")
    assert len(heat) == len(sv.scan) and {"deviation", "design_element", "extra_object"} <= set(heat.fields)
    assert float(heat.fields["deviation"].mean()) == pytest.approx(result["deviation"]["mean"], abs=0.01)
    assert not list(out.glob("*.part"))
    # without the robot's path every design surface counts as observable: the command says so
    r = run("progress", "--scan", str(paths["scan"]), "--design", str(paths["design_mesh"]), "-o", str(tmp_path / "blind"),
            "--scan-labels", "file", "--no-register", "--trajectory", "none", "--spacing", "0.05")
    assert r.returncode == 0, r.stderr
    assert f"note: {NO_TRAJECTORY_WARNING}" in " ".join(r.stdout.split())
    blind = json.loads((tmp_path / "blind" / "progress.json").read_text())
    assert not blind["inputs"]["trajectory"] and blind["warnings"] == [NO_TRAJECTORY_WARNING]
    # the report carries the same words (one constant: the JSON, the report, the CLI and the ROS node agree)
    assert f"- **warning**: {NO_TRAJECTORY_WARNING}" in (tmp_path / "blind" / "report.md").read_text()


def test_reference_command_and_bad_designs(tmp_path):
    sv = simulate_building_survey(SEED, 0.25, 1, **FAST)
    paths = write_building_survey(sv, tmp_path, "scan")
    r = run("reference", str(paths["design_mesh"]), "-o", str(tmp_path / "ref.npy"), "--spacing", "0.05")
    assert r.returncode == 0, r.stderr
    ref = load_reference(tmp_path / "ref.npy")
    assert len(ref.elements) == len(sv.building.elements)
    assert set(np.unique(ref.cloud.label)) <= set(range(13))
    bad = tmp_path / "bad.ifc"
    bad.write_text("ISO-10303-21;\nthis is not IFC\n")
    r = run("progress", "--scan", str(paths["scan"]), "--design", str(bad), "-o", str(tmp_path / "rep"))
    assert r.returncode == 3 and "bad.ifc" in r.stderr and "Traceback" not in r.stderr
    assert not (tmp_path / "rep").exists()
    r = run("progress", "--scan", str(paths["scan"]), "--design", str(paths["design_mesh"]), "-o", str(tmp_path / "rep"),
            "--match", "colour")
    assert r.returncode == 2 and "match" in r.stderr
