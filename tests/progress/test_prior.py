"""The design as a prior on model labels; attribution margin and minimum evidence in the comparison."""

import numpy as np
import pytest

from lidarinspect.core.errors import ParameterError, PointCloudError
from lidarinspect.core.mesh import LabelledMesh
from lidarinspect.core.schema import IGNORE
from lidarinspect.progress import CompareOptions, DesignModel, compare, reference_from_design
from lidarinspect.progress.prior import design_prior_labels
from lidarinspect.sim._building_parts import boxes_mesh

WALL, COLUMN, DOOR, CHAIR, BOARD = 2, 4, 6, 8, 11


def _design(parts):
    meshes = [boxes_mesh(np.array([box]), cls, i, f"e{i}") for i, (cls, box) in enumerate(parts)]
    rows = [{"id": i, "class": cls, "name": f"e{i}"} for i, (cls, _) in enumerate(parts)]
    return reference_from_design(DesignModel(LabelledMesh.merge(meshes), rows, "test"), spacing=0.02)


def _logp(n, probs):
    """(n, 13) log-probabilities: ``probs`` {class: p}, the rest shared evenly."""
    p = np.full((n, 13), (1 - sum(probs.values())) / (13 - len(probs)))
    for c, v in probs.items():
        p[:, c] = v
    return np.log(p)


def test_the_prior_picks_the_designs_class_where_the_model_hesitates():
    ref = _design([(WALL, [[0, 0, 0], [3, 0.25, 2.5]]), (COLUMN, [[4, 0, 0], [4.4, 0.4, 3]])])
    on_column = np.array([[4.2, -0.002, 1.0], [4.2, -0.01, 2.0]])  # the column's face at y = 0
    on_wall = np.array([[1.0, -0.003, 1.0]])
    far = np.array([[10.0, 10.0, 1.0]])
    xyz = np.vstack([on_column, on_wall, far])
    logp = _logp(4, {WALL: 0.6, COLUMN: 0.3})  # the model: "wall", twice as sure as "column"
    votes = np.array([2, 1, 1, 3])
    labels = design_prior_labels(xyz, logp * votes[:, None], votes, np.arange(13), ref, odds=30)
    assert labels.tolist() == [COLUMN, COLUMN, WALL, WALL]  # far from the design: the model's own label
    plain = design_prior_labels(xyz, logp, np.ones(4), np.arange(13), ref, odds=1)  # odds 1: no prior at all
    assert plain.tolist() == [WALL] * 4


def test_the_model_overrules_the_design_when_it_is_surer_than_the_odds():
    ref = _design([(WALL, [[0, 0, 0], [3, 0.25, 2.5]])])
    xyz = np.array([[1.0, -0.01, 0.5], [2.0, -0.01, 0.5]])
    logp = np.vstack([_logp(1, {CHAIR: 0.95, WALL: 0.01}), _logp(1, {CHAIR: 0.5, WALL: 0.1})])
    labels = design_prior_labels(xyz, logp, np.ones(2), np.arange(13), ref, odds=30)
    assert labels.tolist() == [CHAIR, WALL]  # 95 : 1 beats odds of 30; 5 : 1 does not


def test_unlabelled_points_stay_unlabelled_and_bad_input_is_refused():
    ref = _design([(WALL, [[0, 0, 0], [3, 0.25, 2.5]])])
    xyz = np.array([[1.0, -0.01, 0.5]])
    assert design_prior_labels(xyz, np.zeros((1, 13)), np.zeros(1), np.arange(13), ref)[0] == IGNORE
    with pytest.raises(PointCloudError):
        design_prior_labels(xyz, np.zeros((1, 12)), np.ones(1), np.arange(13), ref)
    with pytest.raises(PointCloudError):
        design_prior_labels(np.zeros((1, 2)), np.zeros((1, 13)), np.ones(1), np.arange(13), ref)
    with pytest.raises(ParameterError):
        design_prior_labels(xyz, np.zeros((1, 13)), np.ones(1), np.arange(13), ref, odds=0.5)


def test_a_bare_reveal_does_not_build_the_missing_door_frame():
    # a wall's end (its reveal at x = 1) and the 5.2 cm door lining designed on it; no lining built, and
    # the model calls the bare reveal "door": those points lie as near the lining's outer face as the wall
    ref = _design([(WALL, [[0, 0, 0], [1, 0.25, 2.5]]), (DOOR, [[1, 0, 0], [1.052, 0.25, 2.1]])])
    rng = np.random.default_rng(0)
    n = 3000
    reveal = np.column_stack([1 + rng.normal(0, 0.004, n), rng.uniform(0.01, 0.24, n), rng.uniform(0.05, 2.0, n)])
    face = np.column_stack([rng.uniform(0.05, 0.95, n), np.full(n, -0.002), rng.uniform(0.05, 2.45, n)])
    scan = np.vstack([reveal, face])
    labels = np.concatenate([np.full(n, DOOR), np.full(n, WALL)])
    loose = compare(scan, labels, ref, options=CompareOptions(margin=0.0))
    assert loose.element(1)["status"] != "missing"  # without the margin the reveal covers the lining's inner face
    res = compare(scan, labels, ref)
    assert res.element(1)["status"] == "missing" and res.element(1)["covered_points"] == 0
    assert res.element(0)["status"] != "missing"


def test_a_few_stray_points_do_not_build_an_element():
    ref = _design([(WALL, [[0, 0, 0], [3, 0.25, 2.5]]), (BOARD, [[1, -0.08, 1.0], [1.3, 0.0, 1.3]])])
    stray = np.array([[1.05, -0.081, 1.02], [1.15, -0.081, 1.02], [1.25, -0.081, 1.02]])  # 3 points on its face
    wall = np.column_stack([np.linspace(0.1, 0.9, 200), np.full(200, -0.001), np.linspace(0.1, 2.4, 200)])
    scan = np.vstack([stray, wall])
    labels = np.concatenate([np.full(3, BOARD), np.full(200, WALL)])
    assert compare(scan, labels, ref, options=CompareOptions(min_scan_points=1)).element(1)["status"] != "missing"
    assert compare(scan, labels, ref).element(1)["status"] == "missing"
    with pytest.raises(ParameterError):
        CompareOptions(margin=0.06)
    with pytest.raises(ParameterError):
        CompareOptions(min_scan_points=0)


def test_run_progress_labels_the_scan_with_the_model_and_the_design_prior():
    from _buildings import reference, sensors, survey
    from lidarinspect.progress import run_progress

    sv = survey(0.95)
    scan = sv.scan.drop(["label", "element_id"])  # the model, not the simulator, labels it
    runs = {odds: run_progress(scan, reference(), register_scan=False, scan_labels="model", trajectory=sensors(sv),
                               block_stride=None, design_prior=odds) for odds in (0, 30)}
    assert runs[30].inputs["design_prior"] == 30.0 and runs[0].inputs["design_prior"] is None
    truth = np.asarray(sv.scan.label)
    acc = {o: float(np.mean(r.scan_labels == truth)) for o, r in runs.items()}
    changed = runs[30].scan_labels != runs[0].scan_labels
    assert changed.any() and acc[30] > acc[0]  # the prior corrects more points than it spoils
    assert np.mean(truth[changed] == runs[30].scan_labels[changed]) > 0.5
    with pytest.raises(ParameterError):
        run_progress(scan, reference(), register_scan=False, scan_labels="model", design_prior=0.5)
