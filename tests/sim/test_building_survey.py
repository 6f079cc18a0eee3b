"""One-call building survey: design cloud, as-built scan, drift, robot path and written files."""

import json

import numpy as np
import pytest
from scipy.spatial import cKDTree

from lidarinspect import io
from lidarinspect.core.errors import ParameterError, WriteError
from lidarinspect.sim.building import build_stage, generate_building
from lidarinspect.sim.building_survey import (
    sample_design,
    simulate_building_survey,
    write_building_survey,
)
from lidarinspect.sim.robot_path import (
    OdometryDrift,
    clearance,
    merge_scans,
    odometry_poses,
    plan_path,
)
from lidarinspect.sim.vlp16 import VLP16, to_world

FAST = {"sensor": VLP16(azimuth_step_deg=0.4), "keyframe_every": 10, "design_spacing": 0.03}


@pytest.fixture(scope="module")
def survey():
    return simulate_building_survey(0, stage=1.0, **FAST)


@pytest.fixture(scope="module")
def drifted():
    return simulate_building_survey(0, stage=1.0, drift=True, **FAST)


def test_survey_clouds_fields_and_classes(survey):
    scan, ref = survey.scan, survey.design
    assert scan.schema.name == "s3dis" and ref.schema.name == "s3dis"
    assert {"label", "element_id", "ring", "intensity", "timestamp", "scan"} <= set(scan.fields)
    assert {"label", "element_id", "normal"} <= set(ref.fields)
    # the design cloud covers every element of the full design, with its class
    d = survey.building
    assert set(np.unique(ref.fields["element_id"]).tolist()) == {e.id for e in d.elements}
    labels = np.array([e.label for e in d.elements])
    assert np.array_equal(ref.fields["label"], labels[ref.fields["element_id"]])
    assert np.array_equal(scan.fields["label"], labels[scan.fields["element_id"]])
    assert set(np.unique(ref.fields["label"]).tolist()) == set(range(13))
    assert survey.meta["points"]["scan"] == len(scan) and survey.meta["scans"] == len(survey.poses["t"])
    assert set(survey.truth) == {e.id for e in d.elements}
    assert all(v["built"] and v["state"] == "complete" for v in survey.truth.values())


def test_exposed_design_surfaces_only(survey):
    d = survey.building
    full = sample_design(d, 0.05, surfaces="all")
    exposed = sample_design(d, 0.05)
    assert len(exposed) < 0.7 * len(full)
    # nothing below the floor, above the ceiling or outside the wall centre lines
    z = exposed.xyz[:, 2]
    assert z.min() >= -1e-9 and z.max() <= d.dims["storey_height"] + 1e-9
    xs, ys = d.dims["x_lines"], d.dims["y_lines"]
    assert exposed.xyz[:, 0].min() >= xs[0] and exposed.xyz[:, 1].max() <= ys[-1]
    # normals are unit and the density is about 1 / spacing²
    assert np.allclose(np.linalg.norm(exposed.fields["normal"], axis=1), 1, atol=1e-5)
    floor = full.fields["label"] == 1
    area = sum(e.area for e in d.elements if e.kind == "floor")
    assert floor.sum() == pytest.approx(area / 0.05**2, rel=0.02)


def test_true_poses_align_with_the_design_drift_does_not(survey, drifted):
    tree = cKDTree(survey.design.xyz)
    d_true, _ = tree.query(survey.scan.xyz)
    d_drift, _ = tree.query(drifted.scan.xyz)
    assert np.median(d_true) < 0.025 and np.percentile(d_true, 95) < 0.05
    assert np.median(d_drift) > 2 * np.median(d_true) and np.percentile(d_drift, 95) > 0.15
    err = np.abs(drifted.poses["odometry"] - drifted.poses["true"])
    assert np.allclose(drifted.poses["odometry"][0], drifted.poses["true"][0])
    assert err[:, :2].max() > 0.1 and np.array_equal(survey.poses["odometry"], survey.poses["true"])
    assert drifted.meta["drift"] == OdometryDrift().to_dict()
    # the drifted map is exactly the raw scans placed at the stored odometry poses
    sensor = FAST["sensor"]
    raw = sensor.scan(drifted.as_built, drifted.poses["true"], times=drifted.poses["t"], seed=0)
    again = to_world(raw, drifted.poses["odometry"], drifted.poses["sensor_to_base"])
    assert np.allclose(again.xyz, drifted.scan.xyz)


def test_odometry_drift_grows_and_merge_keeps_both_pose_sets():
    path = plan_path(generate_building(2, 3))
    errs = []
    for seed in range(8):
        odo = odometry_poses(path.poses, OdometryDrift(), seed)
        errs.append(np.hypot(*(odo[:, :2] - path.poses[:, :2]).T))
    errs = np.array(errs)
    third = len(path.t) // 3
    assert errs[:, :third].mean() < errs[:, -third:].mean()
    scans = VLP16(azimuth_step_deg=0.4).scan(build_stage(generate_building(2, 3), 1.0)[0].mesh, path.poses[::40])
    m = merge_scans(scans, path.poses[::40], drift=True, seed=3)
    assert m.metadata["pose_source"] == "odometry" and len(m.metadata["poses_true"]) == len(scans)
    assert m.metadata["poses_odometry"] != m.metadata["poses_true"]
    with pytest.raises(ParameterError):
        merge_scans(scans, path.poses[::40], drift="lots")


@pytest.mark.parametrize("seed,rooms", [(0, 3), (1, 3), (2, 1), (3, 4), (4, 6), (5, 5)])
def test_robot_path_never_passes_through_walls_or_furniture(seed, rooms):
    d = generate_building(seed, rooms)
    path = plan_path(d, speed=0.7)
    xy = path.poses[:, :2]

    def low(kinds):  # solids the robot body (< 1 m) could touch
        b = np.concatenate([e.boxes for e in d.elements if e.kind in kinds])
        return b[b[:, 0, 2] < 1.0]

    assert clearance(xy, low({"wall", "column", "window"})).min() >= 0.45  # half door width
    assert clearance(xy, low({"door"})).min() >= 0.35  # frames and open leaves
    furniture = low({"table", "chair", "sofa", "bookcase", "board", "clutter"})
    assert clearance(xy, furniture).min() >= d.params.path_clearance - 1e-6
    steps = np.linalg.norm(np.diff(xy, axis=0), axis=1)
    assert steps.max() <= 0.7 / path.rate_hz + 1e-9  # drives at the set speed
    assert np.all(np.diff(path.t) > 0)
    # it visits every room
    for rm in d.rooms:
        ix = rm.interior
        assert np.any((xy[:, 0] > ix[0]) & (xy[:, 0] < ix[2]) & (xy[:, 1] > ix[1]) & (xy[:, 1] < ix[3]))


@pytest.mark.parametrize("stage", [0.25, 0.5, 0.7])
def test_scan_sees_only_built_elements(stage, survey):
    sv = simulate_building_survey(0, stage=stage, **FAST)
    built = {k for k, v in sv.truth.items() if v["built"]}
    seen = set(np.unique(sv.scan.fields["element_id"]).tolist())
    assert seen <= built
    if stage <= 0.25:
        assert not set(np.unique(sv.scan.fields["label"]).tolist()) & {2, 5, 6, 7, 8, 9, 10, 11, 12}
    # the design cloud is the full design whatever the stage
    assert np.array_equal(sv.design.xyz, survey.design.xyz)
    assert any(not v["built"] for v in sv.truth.values())


def test_written_files_keep_labels_ids_and_truth(survey, tmp_path):
    paths = write_building_survey(survey, tmp_path, "stage100")
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(
        ["stage100.las", "design.las", "design.elements.json", "design.glb", "stage100.truth.json", "stage100.poses.npz"]
    )
    scan = io.read(paths["scan"])
    assert scan.schema.name == "s3dis"
    for k in ("label", "element_id", "ring", "scan"):
        assert np.array_equal(scan.fields[k], survey.scan.fields[k]), k
    assert np.abs(scan.points - survey.scan.points).max() <= 0.0005 + 1e-9
    assert np.allclose(scan.fields["timestamp"], survey.scan.fields["timestamp"])
    ref = io.read(paths["design"])
    assert np.array_equal(ref.fields["label"], survey.design.fields["label"])
    assert np.array_equal(ref.fields["element_id"], survey.design.fields["element_id"])
    truth = json.loads(paths["truth"].read_text())
    assert len(truth["elements"]) == len(survey.building.elements)
    row = truth["elements"][5]
    assert {"id", "class", "name", "built", "fraction"} <= set(row) and row["id"] == 5
    table = json.loads(paths["elements"].read_text())
    assert table["fingerprint"] == truth["fingerprint"] and len(table["elements"]) == len(truth["elements"])
    with np.load(paths["poses"]) as z:
        assert np.array_equal(z["true"], survey.poses["true"]) and z["odometry"].shape == z["true"].shape


def test_stages_share_a_folder_other_buildings_do_not(survey, tmp_path):
    write_building_survey(survey, tmp_path, "stage100")
    write_building_survey(simulate_building_survey(0, stage=0.5, **FAST), tmp_path, "stage050")
    assert (tmp_path / "stage050.las").exists()
    other = simulate_building_survey(7, stage=0.5, **FAST)
    before = sorted(p.name for p in tmp_path.iterdir())
    with pytest.raises(WriteError):
        write_building_survey(other, tmp_path, "other")
    assert sorted(p.name for p in tmp_path.iterdir()) == before  # no partial output
    write_building_survey(other, tmp_path, "other", design_name="other.design")
    assert (tmp_path / "other.design.las").exists()
    with pytest.raises(WriteError):
        write_building_survey(other, tmp_path / "missing", "x")


def test_survey_offsets_round_trip(tmp_path):
    sv = simulate_building_survey(3, stage="complete", origin=(1.0e6, 2.0e6, 100.0), **FAST)
    assert np.allclose(sv.scan.offset, [1e6, 2e6, 100]) and sv.scan.xyz[:, 0].max() < 100
    paths = write_building_survey(sv, tmp_path, "s")
    back = io.read(paths["scan"])
    assert np.abs(back.points - sv.scan.points).max() <= 0.001


def test_same_seed_identical_other_seed_differs(survey):
    again = simulate_building_survey(0, stage=1.0, **FAST)
    assert np.array_equal(again.scan.xyz, survey.scan.xyz) and np.array_equal(again.design.xyz, survey.design.xyz)
    for k in survey.scan.fields:
        assert np.array_equal(again.scan.fields[k], survey.scan.fields[k])
    other = simulate_building_survey(1, stage=1.0, **FAST)
    assert len(other.scan) != len(survey.scan) or not np.array_equal(other.scan.xyz, survey.scan.xyz)


def test_bad_arguments():
    with pytest.raises(ParameterError):
        simulate_building_survey(0, stage=2.0)
    with pytest.raises(ParameterError):
        simulate_building_survey(0, drift="yes")
    with pytest.raises(ParameterError):
        simulate_building_survey(0, sensor="VLP-16")
    with pytest.raises(ParameterError):
        simulate_building_survey(0, origin=(1, 2))
