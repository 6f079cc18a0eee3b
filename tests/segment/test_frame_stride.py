"""Frame interleaving for surveys recorded slower than the model was trained (``frame_stride``)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from lidarinspect import io
from lidarinspect.cli.main import app
from lidarinspect.core.errors import ParameterError
from lidarinspect.models.pretrained import resolve_checkpoint
from lidarinspect.preprocess.tiling import auto_frame_stride, frame_spacing
from lidarinspect.segment import SamplingPlan, Segmenter, label_stream, segment_file
from lidarinspect.segment._samples import window_samples, window_tile_key
from lidarinspect.segment.stream import FrameStream


@pytest.fixture(scope="module")
def slow_survey(tmp_path_factory):
    """A 150 m catenary survey at 0.4 m/s (a frame every 1.6 cm; the shipped model learnt 4 cm)."""
    folder = tmp_path_factory.mktemp("slow")
    result = CliRunner().invoke(app, ["simulate", "catenary", "--km", "0.15", "--speed", "0.4", "--seed", "424243",
                                      "-o", str(folder)])
    assert result.exit_code == 0, result.output
    path = folder / "catenary-s424243.las"
    return path, io.read(path)


def _miou(truth: np.ndarray, pred: np.ndarray) -> float:
    cm = np.bincount(truth.astype(np.int64) * 8 + pred, minlength=64).reshape(8, 8)
    union = cm.sum(0) + cm.sum(1) - np.diag(cm)
    return float(np.mean(np.diag(cm)[union > 0] / union[union > 0]))


def test_each_sample_holds_the_frames_of_one_sub_survey(slow_survey):
    _, cloud = slow_survey
    frames = np.asarray(cloud.fields["frame"]).astype(np.int64)
    spans = {}
    for m in (1, 2, 3):
        seg = Segmenter(model="robotnet-catenary", frame_stride=m)
        plan = seg.load("catenary")[2]
        assert plan.frame_stride == m
        seen = np.zeros(len(cloud), np.int64)
        groups, extent = set(), []
        for idx, _centre in seg.samples(cloud, plan):
            residue = np.unique(frames[idx] % m)
            assert len(residue) == 1  # one sub-survey per sample
            groups.add(int(residue[0]))
            seen[np.unique(idx)] += 1
            extent.append(np.ptp(cloud.xyz[idx, 2]))
        # every point in a sample; in exactly one, unless its frame alone holds more than the model's
        # points: such a frame is a window of its own, cut into several samples, the last topped up
        # with copies of the frame's other points
        ids, counts = np.unique(frames, return_counts=True)
        crowded = np.isin(frames, ids[counts > plan.points])
        assert groups == set(range(m)) and seen.min() == 1 and (seen[~crowded] == 1).all()
        assert seen[crowded].max(initial=1) <= 2
        spans[m] = float(np.median(extent))
    # a sub-survey has 1/m of the frames, so a window of the same point budget spans ~m times the track
    assert spans[2] > 1.6 * spans[1] and spans[3] > 1.3 * spans[2]


def test_labels_do_not_depend_on_chunks_or_tile_order(tmp_path, slow_survey):
    path, cloud = slow_survey
    seg = Segmenter(model="robotnet-catenary", frame_stride=2, batch_size=32)
    a = segment_file(path, tmp_path / "a.las", seg=seg, chunk_size=1_000_000)
    b = segment_file(path, tmp_path / "b.laz", seg=seg, chunk_size=3_333)
    assert b["accuracy"] == a["accuracy"]
    la, lb = io.read(tmp_path / "a.las"), io.read(tmp_path / "b.laz")
    assert len(la) == len(cloud) and a["unlabelled"] == 0
    assert np.array_equal(la.fields["label"], lb.fields["label"])
    assert a["model"]["frame_stride"] == 2 and json.loads((tmp_path / "a.las.json").read_text())["model"]["frame_stride"] == 2
    frames = cloud.fields["frame"]
    tile = 2 * seg.load("catenary")[2].frames_per_window * 2  # tiles of 2 windows of each sub-survey
    order = np.argsort(-(frames // tile), kind="stable")
    shuffled = cloud[order]
    assert len(np.unique(frames // tile)) >= 4
    forward, _, _ = label_stream([cloud[i:i + 5000] for i in range(0, len(cloud), 5000)], seg, "catenary")
    backward, _, _ = label_stream([shuffled[i:i + 2500] for i in range(0, len(cloud), 2500)], seg, "catenary",
                                  tile_windows=2)
    assert np.array_equal(backward, forward[order])
    assert np.array_equal(forward, la.fields["label"])


def test_interleaving_a_slow_survey_labels_it_better(slow_survey):
    _, cloud = slow_survey
    truth = np.asarray(cloud.fields["label"])
    plain = Segmenter(model="robotnet-catenary", frame_stride=1).predict(cloud).labels
    dealt = Segmenter(model="robotnet-catenary", frame_stride=2).predict(cloud).labels
    assert _miou(truth, dealt.astype(np.int64)) > _miou(truth, plain.astype(np.int64)) + 0.01


def test_a_bad_frame_stride_is_refused_where_it_cannot_apply(tmp_path, slow_survey):
    path, _ = slow_survey
    for bad in (0, 65, 1.5, True, "2"):
        with pytest.raises(ParameterError, match="frame stride"):
            Segmenter(frame_stride=bad)
    blocks = SamplingPlan.from_contract(resolve_checkpoint("robotnet-building").contract)
    assert blocks.with_frame_stride(3) == blocks  # block plans have no frames
    with pytest.raises(ParameterError, match="frame_stride"):
        FrameStream(Segmenter(model="robotnet-catenary", frame_stride=2))
    result = CliRunner().invoke(app, ["segment", "--stream", str(path), "--frame-stride", "2"])
    assert isinstance(result.exception, ParameterError) and "--frame-stride" in str(result.exception)
    result = CliRunner().invoke(app, ["segment", str(path), "-o", str(tmp_path / "o.las"), "--frame-stride", "2",
                                      "--no-progress"])
    assert result.exit_code == 0, result.output
    assert json.loads((tmp_path / "o.las.json").read_text())["model"]["frame_stride"] == 2


def test_frame_spacing_is_the_median_travel_per_frame():
    frames = np.array([0, 0, 1, 2, 4, 4, 5])
    travel = np.array([0.0, 0.002, 0.041, 0.080, 0.160, 0.162, 0.2])  # frame 3 missing: a gap of two frames
    assert frame_spacing(frames, travel) == pytest.approx(0.04, abs=1e-3)
    assert frame_spacing(np.zeros(5, int), np.arange(5.0)) is None


def test_the_command_hints_at_the_frame_stride_for_a_slow_survey(tmp_path, slow_survey):
    path, _ = slow_survey
    runner = CliRunner()
    plain = runner.invoke(app, ["segment", str(path), "-o", str(tmp_path / "p.las"), "--no-progress",
                                "--frame-stride", "1"], env={"COLUMNS": "200"})
    assert plain.exit_code == 0, plain.output
    summary = json.loads((tmp_path / "p.las.json").read_text())
    assert summary["frame_spacing_m"] == pytest.approx(0.016, abs=5e-4)
    assert "--frame-stride 2" in " ".join(plain.output.split())
    auto = runner.invoke(app, ["segment", str(path), "-o", str(tmp_path / "d.las"), "--no-progress"],
                         env={"COLUMNS": "200"})
    assert auto.exit_code == 0 and "--frame-stride" not in auto.output  # the default picks the stride itself
    assert json.loads((tmp_path / "d.las.json").read_text())["model"]["frame_stride"] == "auto"
    bad = runner.invoke(app, ["segment", str(path), "--frame-stride", "fast"])
    assert isinstance(bad.exception, ParameterError) and "--frame-stride" in str(bad.exception)


def test_the_auto_rule_follows_the_measured_best_strides():
    trained = 0.04  # robotnet-catenary: 1 m/s at 25 Hz
    picks = {v: auto_frame_stride(0.04 * v, trained) for v in (1.0, 0.7, 0.5, 0.4, 0.3, 0.25, 0.05)}
    assert picks == {1.0: 1, 0.7: 1, 0.5: 2, 0.4: 2, 0.3: 3, 0.25: 4, 0.05: 4}  # density_bench.py's best; at most 4
    assert auto_frame_stride(0.0201, trained) == 2 and auto_frame_stride(0.0215, trained) == 1  # the 5 % slack
    assert auto_frame_stride(None, trained) == auto_frame_stride(0.01, None) == 1


def test_auto_picks_the_stride_per_stretch_of_track_from_the_frames(slow_survey):
    _, cloud = slow_survey
    auto = Segmenter(model="robotnet-catenary")  # frame_stride='auto' is the default
    assert auto.frame_stride == "auto" and auto.load("catenary")[2].trained_spacing == pytest.approx(0.04)
    two = Segmenter(model="robotnet-catenary", frame_stride=2)
    assert np.array_equal(auto.predict(cloud).labels, two.predict(cloud).labels)  # 1.6 cm frames: 2
    # the robot at 1 m/s for the first half: frames 2.5 times as far apart there, so stride 1 there
    frames = np.asarray(cloud.fields["frame"]).astype(np.int64)
    xyz = cloud.xyz.copy()
    half = frames < frames.max() // 2
    xyz[half, 2] *= 2.5
    xyz[~half, 2] += xyz[half, 2].max() - cloud.xyz[half, 2].max()
    plan = auto.load("catenary")[2]
    unit = frames // (plan.frames_per_window * 4)
    checked = {1: 0, 2: 0}
    for idx, _centre in window_samples(xyz, frames, plan, 0):
        steps = np.unique(np.diff(np.unique(frames[idx])))
        if len(steps) == 0:
            continue
        if unit[idx[0]] < unit[half].max():  # fast stretch: consecutive frames together
            assert steps.min() == 1
            checked[1] += 1
        elif unit[idx[0]] > unit[half].max():  # slow stretch: every other frame
            assert steps.min() == 2
            checked[2] += 1
    assert min(checked.values()) >= 5
    # a model whose contract does not say its frame spacing: 'auto' deals nothing
    blind = SamplingPlan(**{**plan.__dict__, "trained_spacing": None})
    plain = SamplingPlan(**{**plan.__dict__, "frame_stride": 1})
    a = [i.tolist() for i, _ in window_samples(cloud.xyz, frames, blind, 0)]
    b = [i.tolist() for i, _ in window_samples(cloud.xyz, frames, plain, 0)]
    assert a == b


@pytest.mark.parametrize("shifts", [1, 2])
def test_auto_stride_windows_do_not_depend_on_the_tiles(slow_survey, shifts):
    """Stride 3 (1.2 cm frames): a sub-survey's windows do not line up with the runs of 4 widths the
    stride is decided in, so windowing two runs together would change them; every tile, cut as
    ``window_tile_key`` cuts (without shifts at any run, with them at runs of 16 widths), must
    give the very samples the whole survey gives."""
    _, cloud = slow_survey
    frames = np.asarray(cloud.fields["frame"]).astype(np.int64)
    xyz = cloud.xyz.copy()
    xyz[:, 2] *= 0.75
    plan = SamplingPlan(**{**Segmenter(model="robotnet-catenary").load("catenary")[2].__dict__, "shifts": shifts})
    assert auto_frame_stride(frame_spacing(frames, xyz[:, 2]), plan.trained_spacing) == 3
    whole = sorted(tuple(sorted(idx.tolist())) for idx, _ in window_samples(xyz, frames, plan, 0))
    key = window_tile_key(frames, plan, 1)
    assert len(np.unique(key)) >= (4 if shifts > 1 else 8)
    tiled = []
    for k in np.unique(key):
        rows = np.flatnonzero(key == k)
        tiled += [tuple(sorted(rows[idx].tolist())) for idx, _ in window_samples(xyz[rows], frames[rows], plan, 0)]
    assert sorted(tiled) == whole
