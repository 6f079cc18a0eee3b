"""The context stage: features per aligned run (tile- and offset-independent), a contract that ties
the stage to its network's weights, typed errors for foreign or damaged files."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from lidarinspect.core.errors import ParameterError, ReadError, SchemaMismatch
from lidarinspect.models.checkpoint import Checkpoint, weights_digest
from lidarinspect.models.context import (
    FRAME_SCALES_M,
    SCALES_M,
    ContextNet,
    context_features,
    context_path,
    feature_count,
    load_context,
    save_context,
    softmax_evidence,
    sure_points,
)
from lidarinspect.models.pretrained import load_pretrained


def _cloud(n=3000, frames=200, seed=0):
    rng = np.random.default_rng(seed)
    frame = np.sort(rng.integers(0, frames, n))
    xyz = np.column_stack([rng.uniform(-3, 3, n), rng.uniform(4, 7, n), frame * 0.04 + rng.normal(0, 0.003, n)])
    prob = rng.dirichlet(np.ones(8), n)
    return xyz, frame, prob


def test_features_have_the_documented_width_and_see_the_neighbours():
    xyz, frame, prob = _cloud()
    f = context_features(xyz, frame, prob, run_frames=960)
    assert f.shape == (len(xyz), 8 * 34 + 8 + 12) == (len(xyz), feature_count(8))
    assert f.dtype == np.float32 and np.isfinite(f).all()
    assert np.allclose(f[:, :8], prob, atol=1e-6)  # the point's own probabilities first
    # a box mean is a mean of probabilities: rows sum to 1
    for k in range(len(SCALES_M) + len(FRAME_SCALES_M)):
        block = f[:, 16 + 9 * k:16 + 9 * k + 8]
        assert np.allclose(block.sum(axis=1), 1, atol=1e-5)
    # one point alone in space: its 1.5 m box mean is its own probability
    lone = np.vstack([xyz, [[50.0, 50.0, 4.0]]])
    g = context_features(lone, np.r_[frame, 100], np.vstack([prob, np.eye(8)[3]]), 960)
    assert np.allclose(g[-1, 16 + 27:16 + 35], np.eye(8)[3])
    assert np.allclose(g[-1, 88:100], 0)  # and it is the mean position of its boxes
    assert np.allclose(g[-1, 100:], 0)  # and its class's centroid; the other classes are absent


def test_class_offsets_measure_from_each_class_centroid():
    # a contact-wire point and two dropper points 0.3 m across from it, 0.2 m apart in height
    xyz = np.array([[0.0, 0.0, 0.0], [0.3, 0.0, 0.0], [0.3, 0.2, 0.0]])
    prob = np.eye(8)[[0, 1, 1]]
    g = context_features(xyz, np.zeros(3, int), prob, 960)
    first = 100 + 3 * 24  # the 1.5 m box: all three points in one voxel
    across, up, along = (g[0, first + 8 * d:first + 8 * d + 8] for d in range(3))
    assert np.isclose(across[1], -0.3 / 1.5) and np.isclose(up[1], -0.1 / 1.5) and np.isclose(along[1], 0)
    assert np.allclose([across[0], up[0]], 0)  # its own class's centroid is itself
    assert np.allclose(np.delete(across, [0, 1]), 0)  # classes the box does not hold give 0
    assert np.isclose(g[1, first + 8 + 1], -0.1 / 1.5)  # the lower dropper point sits under its centroid


def test_sure_points_are_confident_wires_and_poles():
    names = ["contact wire", "dropper", "steady arm", "registration arm", "catenary wire", "pole",
             "cantilever", "insulator"]
    prob = np.full((4, 8), 0.001)
    prob[0, 0] = prob[1, 5] = prob[2, 1] = 0.993
    prob[3, 4] = 0.5
    assert sure_points(prob, names).tolist() == [True, True, False, False]


def test_features_depend_only_on_their_run_and_not_on_an_offset():
    xyz, frame, prob = _cloud(frames=400)
    run = 100
    whole = context_features(xyz, frame, prob, run)
    second = (frame >= 100) & (frame < 200)
    alone = context_features(xyz[second], frame[second], prob[second], run)
    assert np.array_equal(alone, whole[second])
    moved = context_features(xyz + [1000.0, -20.0, 5000.0], frame + 4 * run, prob, run)
    assert np.allclose(moved, whole, atol=1e-6)
    # a run boundary cuts the context: the same points in runs of 400 frames see across it
    assert not np.array_equal(context_features(xyz, frame, prob, 400), whole)
    # a mask keeps some points' rows only, in order, each as computed with every point in its boxes;
    # the same with the points out of frame order (runs as index arrays, the rows put back where they belong)
    mask = np.random.default_rng(1).random(len(xyz)) < 0.3
    assert np.array_equal(context_features(xyz, frame, prob, run, mask=mask), whole[mask])
    order = np.random.default_rng(2).permutation(len(xyz))
    shuffled = context_features(xyz[order], frame[order], prob[order], run, mask=mask[order])
    assert np.allclose(shuffled, whole[order][mask[order]], atol=1e-5)  # the box sums in another order
    assert context_features(xyz, frame, prob, run, mask=np.zeros(len(xyz), bool)).shape == (0, whole.shape[1])


def test_bad_shapes_are_refused():
    xyz, frame, prob = _cloud(n=50)
    with pytest.raises(ParameterError, match="xyz must be"):
        context_features(xyz[:, :2], frame, prob, 960)
    with pytest.raises(ParameterError, match="prob"):
        context_features(xyz, frame, prob[:10], 960)
    with pytest.raises(ParameterError, match="run_frames"):
        context_features(xyz, frame, prob, 0)
    with pytest.raises(ParameterError, match="mask must be"):
        context_features(xyz, frame, prob, 960, mask=np.ones(10, bool))


def test_softmax_evidence_is_the_mean_log_probability_renormalised():
    logp = np.log(np.array([[0.2, 0.8], [0.5, 0.5], [0.3, 0.7]])) * np.array([[2], [1], [0]])
    p = softmax_evidence(logp, np.array([2, 1, 0]))
    assert np.allclose(p[0], [0.2, 0.8]) and np.allclose(p[1], [0.5, 0.5]) and np.allclose(p[2], [0.5, 0.5])


@pytest.fixture(scope="module")
def base():
    return load_pretrained("robotnet-catenary")


def test_a_stage_round_trips_and_refuses_other_weights(tmp_path, base):
    torch.manual_seed(0)
    net = ContextNet(feature_count(8), 8, hidden=16)
    path = save_context(tmp_path / "m.context.safetensors", net, base, run_frames=960, extra={"note": "test"})
    stage = load_context(path, base)
    assert stage.run_frames == 960 and stage.contract["note"] == "test"
    assert stage.contract["base_sha256"] == weights_digest(base.state_dict)
    xyz, frame, prob = _cloud(n=500)
    x = torch.from_numpy(context_features(xyz, frame, prob, 960))
    assert np.array_equal(stage.relabel(xyz, frame, prob), net(x).argmax(1).numpy())
    # a point the network is sure is a wire or a pole keeps its label; the MLP labels the others
    sure = prob.copy()
    sure[::3] = np.eye(8)[0] * 0.993 + 0.001
    sure[1::3] = np.eye(8)[2] * 0.993 + 0.001  # sure, but of a class the MLP always sees
    expect = net(torch.from_numpy(context_features(xyz, frame, sure, 960))).argmax(1).numpy()
    expect[::3] = 0
    assert np.array_equal(stage.relabel(xyz, frame, sure), expect)
    other = Checkpoint({k: v + 1e-3 if v.is_floating_point() else v for k, v in base.state_dict.items()},
                       base.contract)
    with pytest.raises(SchemaMismatch, match="other weights"):
        load_context(path, other)


def test_damaged_and_foreign_files_raise_read_errors(tmp_path, base):
    with pytest.raises(ReadError, match="no such"):
        load_context(tmp_path / "missing.context.safetensors", base)
    bad = tmp_path / "bad.context.safetensors"
    bad.write_bytes(b"not a safetensors file")
    with pytest.raises(ReadError, match="damaged"):
        load_context(bad, base)
    with pytest.raises(ReadError, match="without a context-stage contract"):
        load_context(base.path, base)  # a checkpoint is not a context stage
    net = ContextNet(feature_count(8), 8, hidden=4)
    old = save_context(tmp_path / "old.context.safetensors", net, base, 960, extra={"version": 1})
    with pytest.raises(ReadError, match="version 1 file.*refit"):
        load_context(old, base)  # stop 47's features differ


def test_context_path_sits_beside_the_checkpoint(tmp_path):
    assert context_path(tmp_path / "run" / "best.safetensors") == tmp_path / "run" / "best.context.safetensors"
