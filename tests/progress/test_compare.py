"""Scan vs design: element statuses against the simulator's truth, a removed wall, extras, deviation."""

import numpy as np
import pytest

from _buildings import design_model, reference, scan_without, sensors, survey
from lidarinspect.core.errors import ParameterError, PointCloudError
from lidarinspect.core.mesh import LabelledMesh
from lidarinspect.progress import (
    CompareOptions,
    DesignModel,
    compare,
    point_frames,
    reference_from_design,
)
from lidarinspect.sim._building_parts import boxes_mesh
from lidarinspect.sim.building_survey import simulate_building_survey, truth_completion
from lidarinspect.sim.vlp16 import VLP16


def _truth_completion(ref, truth):
    return truth_completion(ref.cloud.points[:, 2], ref.cloud.fields["element_id"], truth)


@pytest.mark.parametrize("stage", [0.4, 0.7, 0.95])
def test_element_statuses_match_the_generators_truth(stage):
    sv = survey(stage)
    ref = reference()
    res = compare(sv.scan.points, sv.scan.label, ref, sensors=sensors(sv), frames=sv.scan.fields["scan"])
    truth = sv.truth
    wrong = [(e["id"], e["name"], e["status"], truth[e["id"]]["state"]) for e in res.elements
             if (e["status"] == "missing") != (not truth[e["id"]]["built"])]
    assert not wrong
    unobserved = [e for e in res.elements if e["status"] == "unobserved"]
    # only what the VLP-16 (±15°, mounted at 0.8 m) cannot see from inside small rooms goes unobserved
    assert all(e["class_name"] in ("ceiling", "beam") for e in unobserved)
    for e in res.elements:  # a partial wall is partial, a complete element built
        t = truth[e["id"]]
        if t["state"] == "complete" and e["status"] != "unobserved":
            assert e["status"] == "built", (e["name"], e["completion"])
        if t["state"] == "partial" and t["fraction"] < 0.9:
            assert e["status"] == "partial" and abs(e["completion"] - _truth_completion(ref, {e["id"]: t})[e["id"]]) < 0.1
    tc = _truth_completion(ref, truth)
    for c in res.classes:
        els = [e for e in res.elements if e["class"] == c["class"]]
        true_pct = 100 * sum(e["design_points"] * tc[e["id"]] for e in els) / sum(e["design_points"] for e in els)
        if c["completion_pct"] is None:
            assert c["class_name"] in ("ceiling", "beam") and c["unobserved_share"] == 1.0
            continue
        assert abs(c["completion_pct"] - true_pct) <= 3.0, (c["class_name"], c["completion_pct"], true_pct)
    assert res.completion["missing"] == sum(not t["built"] for t in truth.values())


def test_a_scan_with_a_removed_wall_reports_that_wall_missing():
    sv = survey(1.0)
    walls = [e.id for e in sv.building.elements if e.kind == "wall"]
    gone = walls[len(walls) // 2]
    cloud, sen = scan_without(gone)
    res = compare(cloud.points, cloud.label, reference(), sensors=sen)
    assert res.element(gone)["status"] == "missing"
    others = [res.element(w)["status"] for w in walls if w != gone]
    assert all(s == "built" for s in others), others
    wall_row = next(c for c in res.classes if c["class_name"] == "wall")
    assert wall_row["missing"] == 1 and wall_row["completion_pct"] < 100


def _room():
    floor = boxes_mesh(np.array([[[0, 0, -0.2], [6, 5, 0]]]), 1, 0, "floor")
    wall = boxes_mesh(np.array([[[0, 5, 0], [6, 5.2, 3]]]), 2, 1, "wall")
    chair = boxes_mesh(np.array([[[1, 1, 0], [1.5, 1.5, 0.9]]]), 8, 2, "chair")
    rows = [{"id": 0, "class": 1, "name": "floor"}, {"id": 1, "class": 2, "name": "wall"}, {"id": 2, "class": 8, "name": "chair"}]
    return reference_from_design(DesignModel(LabelledMesh.merge([floor, wall, chair]), rows, "room"), spacing=0.02)


def test_a_moved_chair_is_out_of_place_and_a_crate_is_extra():
    ref = _room()
    pts, lab, eid = ref.cloud.points, ref.cloud.label, ref.cloud.fields["element_id"]
    keep = (eid != 2) & (pts[:, 2] >= -1e-6)  # the floor's top, the wall; no chair at its place
    chair = pts[eid == 2] + [2.5, 1.5, 0.0]
    rng = np.random.default_rng(0)
    crate = rng.uniform([4.0, 1.0, 0.3], [4.4, 1.4, 0.7], (400, 3))
    scan = np.vstack([pts[keep], chair, crate])
    labels = np.concatenate([lab[keep], np.full(len(chair), 8), np.full(len(crate), 12)])
    res = compare(scan, labels, ref)
    assert res.element(2)["status"] == "missing"
    kinds = {x["class_name"]: x for x in res.extras}
    assert kinds["chair"]["kind"] == "out_of_place" and kinds["chair"]["element"] == 2
    assert np.allclose(kinds["chair"]["offset_m"][:2], [2.5, 1.5], atol=0.1)
    assert kinds["clutter"]["kind"] == "extra" and kinds["clutter"]["points"] == 400


def test_deviation_plane_and_c2c():
    ref = _room()
    floor = ref.cloud.points[ref.cloud.fields["element_id"] == 0]
    top = floor[(floor[:, 2] > -1e-6) & (floor[:, 1] < 4.5) & (floor[:, 1] > 2) & (floor[:, 0] > 2) & (floor[:, 0] < 5.5)][::7]
    scan = top + [0.0, 0.0, 0.03]
    res = compare(scan, None, ref, options=CompareOptions(match="geometry"))
    assert res.deviation_summary["mean"] == pytest.approx(0.03, abs=1e-4)  # plane: exactly the offset
    c2c = compare(scan, None, ref, options=CompareOptions(deviation="c2c", match="geometry"))
    assert c2c.deviation_summary["mean"] >= 0.03 - 1e-6 and c2c.deviation.min() >= 0.03 - 1e-6
    assert res.element(0)["deviation"]["mean"] == pytest.approx(0.03, abs=1e-4)


def test_bad_input_is_refused():
    ref = _room()
    with pytest.raises(PointCloudError):
        compare(np.zeros((5, 2)), None, ref)
    with pytest.raises(PointCloudError):
        compare(np.zeros((5, 3)), np.zeros(4), ref)
    with pytest.raises(ParameterError):
        CompareOptions(match="colour")
    with pytest.raises(ParameterError):
        CompareOptions(tolerance=0.1, extra_distance=0.05)


def _hidden_chair(built: bool):
    """A chair against the wall behind a taller-than-it-looks one, seen from straight in front."""
    floor = boxes_mesh(np.array([[[0, 0, -0.2], [8, 5, 0]]]), 1, 0, "floor")
    wall = boxes_mesh(np.array([[[0, 5, 0], [8, 5.2, 3]]]), 2, 1, "wall")
    front = boxes_mesh(np.array([[[3.4, 4.0, 0], [4.1, 4.5, 0.6]]]), 8, 2, "chair in front")
    behind = boxes_mesh(np.array([[[3.5, 4.6, 0], [4.0, 4.95, 0.7]]]), 8, 3, "chair behind")
    rows = [{"id": i, "class": c, "name": n} for i, c, n in [(0, 1, "floor"), (1, 2, "wall"), (2, 8, "front"), (3, 8, "behind")]]
    ref = reference_from_design(DesignModel(LabelledMesh.merge([floor, wall, front, behind]), rows, "room"), spacing=0.02)
    poses = np.column_stack([np.full(5, 3.75), np.linspace(1.0, 2.0, 5), np.full(5, np.pi / 2)])
    sensor = VLP16(azimuth_step_deg=0.4)
    scan = sensor.scan(LabelledMesh.merge([floor, wall, front] + ([behind] if built else [])), poses, merge=True, seed=1)
    sens = np.column_stack([poses[:, :2], np.full(len(poses), sensor.sensor_to_base()[2, 3])])
    return ref, scan, sens


def test_rays_through_a_hidden_chairs_place_show_it_missing():
    ref, scan, sens = _hidden_chair(built=False)
    frames = point_frames(scan.fields, len(sens))
    assert frames is not None and np.array_equal(frames, scan.fields["scan"])
    sight = compare(scan.points, scan.label, ref, sensors=sens)
    rays = compare(scan.points, scan.label, ref, sensors=sens, frames=frames)
    # line of sight alone: the occupancy around the front chair hides the chair behind it
    assert sight.element(3)["status"] == "unobserved"
    # the rays that passed over the front chair and hit the wall went through the missing one
    assert rays.element(3)["status"] == "missing" and rays.element(3)["observable_points"] >= 20
    assert [rays.element(i)["status"] for i in (0, 1, 2)] == ["built"] * 3
    off = compare(scan.points, scan.label, ref, sensors=sens, frames=frames, options=CompareOptions(through_margin=0))
    assert off.element(3)["status"] == "unobserved"
    ref, scan, sens = _hidden_chair(built=True)  # built, the same rays end on it: built, not missing
    res = compare(scan.points, scan.label, ref, sensors=sens, frames=point_frames(scan.fields, len(sens)))
    assert [res.element(i)["status"] for i in (0, 1, 2, 3)] == ["built"] * 4
    with pytest.raises(PointCloudError):
        compare(scan.points, scan.label, ref, sensors=sens, frames=np.zeros(3, np.int64))
    with pytest.raises(ParameterError):
        CompareOptions(through_margin=-0.1)


def test_corner_columns_seen_through_windows_are_not_cut_short():
    """A 1-room building's corner columns stand out of the walls by 5 cm. Through missing windows
    the line of sight reaches their outer faces, which face away from every sensor position: no
    ray can land there, so those faces are no evidence of a column's missing top."""
    sv = simulate_building_survey(9204, 0.35, 1)
    ref = reference_from_design(design_model(sv.building), spacing=0.03)
    frames = np.asarray(sv.scan.fields["scan"])
    sens = sensors(sv)
    res = compare(sv.scan.points, sv.scan.label, ref, sensors=sens, frames=frames)
    cols = [e["status"] for e in res.elements if e["class_name"] == "column"]
    assert "built" in cols and set(cols) <= {"built", "unobserved"}, cols  # all four are complete
    back = compare(sv.scan.points, sv.scan.label, ref, sensors=sens, frames=frames,
                   options=CompareOptions(front_only=False))  # the outer faces count as seen, and empty
    assert {"partial", "missing"} & {e["status"] for e in back.elements if e["class_name"] == "column"}


def test_an_open_plane_is_seen_from_either_side_and_an_inside_out_box_from_outside():
    plane = LabelledMesh(np.array([[3.0, -2, 0.3], [3, -0.5, 0.3], [3, -0.5, 1.3], [3, -2, 1.3]]),
                         np.array([[0, 1, 2], [0, 2, 3]]), np.full(2, 2, np.uint8), np.full(2, 1, np.int32))
    box = boxes_mesh(np.array([[[3.0, 0.5, 0.3], [3.2, 2, 1.3]]]), 2, 2, "wall")
    box = LabelledMesh(box.vertices, box.faces[:, ::-1], box.label, box.element)  # wound inside out
    rows = [{"id": i, "class": 2, "name": f"wall {i}"} for i in (1, 2)]
    ref = reference_from_design(DesignModel(LabelledMesh.merge([plane, box]), rows, "walls"), spacing=0.02)
    assert (ref.cloud.fields["normal"][ref.cloud.fields["element_id"] == 1][:, 0] > 0.99).all()  # faces away
    floor = np.column_stack([np.random.default_rng(0).uniform(-1, 1, (500, 2)), np.zeros(500)])  # nothing else built
    sens = np.array([[0.0, 0.0, 0.8]])
    res = compare(floor, None, ref, sensors=sens)
    assert [res.element(i)["status"] for i in (1, 2)] == ["missing", "missing"]
    assert res.element(2)["observable_points"] < 0.5 * res.element(2)["design_points"]  # its front face only
