"""Segmenting surveys with the shipped models: one label per point, independent of chunking,
tile order and offsets; typed errors and no partial output on bad input."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from lidarinspect import io
from lidarinspect.cli.main import app
from lidarinspect.core import PointCloud
from lidarinspect.core.errors import FieldScaleMismatch, ParameterError, ReadError
from lidarinspect.segment import Segmenter, guess_scene, label_stream, segment_file


@pytest.fixture(scope="module")
def survey(tmp_path_factory):
    """A fresh 150 m catenary survey (seed never trained on) as LAS, and its cloud."""
    folder = tmp_path_factory.mktemp("survey")
    result = CliRunner().invoke(app, ["simulate", "catenary", "--km", "0.15", "--seed", "424242", "-o", str(folder)])
    assert result.exit_code == 0, result.output
    path = folder / "catenary-s424242.las"
    return path, io.read(path)


@pytest.fixture(scope="module")
def seg():
    return Segmenter(model="robotnet-catenary", batch_size=32)


def test_every_point_gets_one_label_and_chunking_does_not_matter(tmp_path, survey, seg):
    path, cloud = survey
    a = segment_file(path, tmp_path / "a.las", seg=seg, chunk_size=1_000_000)
    b = segment_file(path, tmp_path / "b.laz", seg=seg, chunk_size=4_321)
    la, lb = io.read(tmp_path / "a.las"), io.read(tmp_path / "b.laz")
    assert len(la) == len(lb) == len(cloud) == a["points"]
    assert la.fields["label"].max() < 8 and a["unlabelled"] == 0
    assert np.array_equal(la.fields["label"], lb.fields["label"])
    assert np.allclose(la.points, cloud.points, atol=1e-3)  # same points, same order
    assert np.array_equal(la.fields["frame"], cloud.fields["frame"])
    assert la.schema.name == "catenary" and "classification" in la.fields  # ASPRS-mapped too
    assert sum(c["points"] for c in a["classes"]) == len(cloud)
    assert a["accuracy"]["miou"] > 0.6 and a["accuracy"]["points_scored"] == len(cloud)
    summary = json.loads((tmp_path / "a.las.json").read_text())
    assert summary["model"]["name"] == "robotnet" and summary["backend"] == "torch"
    assert summary["points_per_second"] > 0 and b["accuracy"] == a["accuracy"]


def test_tile_order_does_not_matter(survey, seg):
    _, cloud = survey
    frames = cloud.fields["frame"]
    width = seg.load("catenary")[2].frames_per_window
    order = np.argsort(-(frames // (2 * width)), kind="stable")  # the tiles of 2 windows, last first
    shuffled = cloud[order]
    assert len(np.unique(frames // (2 * width))) >= 5
    forward, _, _ = label_stream([cloud[i:i + 5000] for i in range(0, len(cloud), 5000)], seg, "catenary")
    backward, _, _ = label_stream([shuffled[i:i + 3000] for i in range(0, len(cloud), 3000)], seg, "catenary",
                                  tile_windows=2)
    assert np.array_equal(backward, forward[order])


def test_a_survey_far_from_the_origin_gets_the_same_labels(tmp_path, survey, seg):
    path, cloud = survey
    far = PointCloud(cloud.xyz, cloud.offset + np.array([1e6, 2e6, 1e6]), fields=cloud.fields, schema=cloud.schema)
    io.write(far, tmp_path / "far.las")
    near = segment_file(path, tmp_path / "near.las", seg=seg)
    moved = segment_file(tmp_path / "far.las", tmp_path / "far_out.las", seg=seg)
    a, b = io.read(tmp_path / "near.las"), io.read(tmp_path / "far_out.las")
    assert np.array_equal(a.fields["label"], b.fields["label"])
    assert np.abs(b.points - a.points - [1e6, 2e6, 1e6]).max() < 2e-3
    assert near["accuracy"] == moved["accuracy"]


def test_a_building_is_labelled_with_the_indoor_model(tmp_path):
    result = CliRunner().invoke(app, ["simulate", "building", "--seed", "424242", "--rooms", "1", "--stage", "1",
                                      "--tilt", "20", "-o", str(tmp_path / "b")])
    assert result.exit_code == 0, result.output
    src = tmp_path / "b" / "building-s424242" / "building-s424242.las"
    cloud = io.read(src)
    assert guess_scene(cloud) == "building"
    seg = Segmenter()
    summary = segment_file(src, tmp_path / "b.las", seg=seg, chunk_size=100_000)
    out = io.read(tmp_path / "b.las")
    assert len(out) == len(cloud) and out.fields["label"].max() < 13 and summary["scene"] == "building"
    assert out.schema.name == "s3dis" and summary["accuracy"]["overall_accuracy"] > 0.5
    # x-y tiles of 2 x 2 blocks read in small chunks (points on shared block edges sit in two or
    # four tiles) give exactly the labels of the whole building labelled in memory
    whole = seg.predict(cloud).labels
    assert np.array_equal(out.fields["label"], whole)
    tiled = segment_file(src, tmp_path / "t.laz", seg=seg, chunk_size=7_777, tile_blocks=2)
    assert np.array_equal(io.read(tmp_path / "t.laz").fields["label"], whole)
    assert tiled["samples"] == summary["samples"] and tiled["accuracy"] == summary["accuracy"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["b", "b.las", "b.las.json", "t.laz", "t.laz.json"]
    from lidarinspect.segment.dask_engine import DaskTiles

    with DaskTiles(seg, workers=2, scene="building") as engine:  # the x-y tiles on a LocalCluster
        dist = segment_file(src, tmp_path / "d.las", seg=seg, chunk_size=50_000, tile_blocks=3, engine=engine)
    assert dist["engine"] == "dask" and np.array_equal(io.read(tmp_path / "d.las").fields["label"], whole)
    from lidarinspect.segment.process_engine import ProcessTiles

    with ProcessTiles(seg, workers=2, scene="building") as engine:  # the x-y tiles in worker processes
        proc = segment_file(src, tmp_path / "p.las", seg=seg, chunk_size=50_000, tile_blocks=3, engine=engine)
    assert proc["engine"] == "processes" and np.array_equal(io.read(tmp_path / "p.las").fields["label"], whole)
    # the default overlapping blocks (a third of a block apart) against the checkpoint's own 1 m stride
    fast = segment_file(src, tmp_path / "f.las", seg=Segmenter(block_stride=None), chunk_size=100_000)
    assert 4 * fast["samples"] < summary["samples"]  # ~9 blocks per point, fewer at the edges


def test_bad_inputs_raise_typed_errors_and_leave_no_output(tmp_path, survey, seg):
    path, _ = survey
    data = path.read_bytes()
    broken = tmp_path / "broken.las"
    broken.write_bytes(data[: len(data) // 2])  # a truncated tile
    with pytest.raises(ReadError, match="broken.las"):
        segment_file(broken, tmp_path / "out.las", seg=seg, chunk_size=2000)
    assert not (tmp_path / "out.las").exists() and not (tmp_path / "out.las.json").exists()
    assert [p.name for p in tmp_path.iterdir()] == ["broken.las"]
    with pytest.raises(ParameterError, match="scene"):
        Segmenter(scene="tunnel")
    with pytest.raises(ParameterError):
        Segmenter(batch_size=0)
    with pytest.raises(ParameterError, match="knn"):
        Segmenter(knn="faiss")
    result = CliRunner().invoke(app, ["segment", str(tmp_path / "missing.las")])
    assert isinstance(result.exception, ReadError) and "missing.las" in str(result.exception)


def test_segment_command_prints_the_summary(tmp_path, survey):
    path, cloud = survey
    result = CliRunner().invoke(app, ["segment", str(path), "-o", str(tmp_path / "o.laz"), "--no-progress"],
                                env={"COLUMNS": "200"})
    assert result.exit_code == 0, result.output
    assert "contact wire" in result.output and "points/s" in result.output and "mIoU" in result.output
    assert "--frame-stride" not in result.output  # 1 m/s: the shipped model's own frame spacing, no hint
    assert len(io.read(tmp_path / "o.laz")) == len(cloud)


def test_dask_engine_matches_local_and_reports_failed_tiles(tmp_path, survey, seg):
    from lidarinspect.segment.dask_engine import DaskTiles, TileError

    path, _ = survey
    local = segment_file(path, tmp_path / "local.las", seg=seg, tile_windows=4)
    with DaskTiles(seg, workers=2) as engine:
        dist = segment_file(path, tmp_path / "dask.las", seg=seg, tile_windows=4, engine=engine)
        assert dist["engine"] == "dask"
        engine.settings = {**engine.settings, "model": str(tmp_path / "gone.safetensors")}  # every task fails
        with pytest.raises(TileError, match="tile 0 failed .* 2 retries"):
            segment_file(path, tmp_path / "bad.las", seg=seg, tile_windows=4, engine=engine)
    a, b = io.read(tmp_path / "local.las"), io.read(tmp_path / "dask.las")
    assert np.array_equal(a.fields["label"], b.fields["label"]) and local["accuracy"] == dist["accuracy"]
    assert not (tmp_path / "bad.las").exists() and not (tmp_path / "bad.las.json").exists()


def test_process_engine_matches_local_and_reports_failed_tiles(tmp_path, survey, seg, monkeypatch):
    from lidarinspect.segment.process_engine import ProcessTiles, TileError

    path, _ = survey
    monkeypatch.setenv("OMP_NUM_THREADS", "2")
    local = segment_file(path, tmp_path / "local.las", seg=seg, tile_windows=4)
    with ProcessTiles(seg, workers=2) as engine:
        # the engine's own tile size (16 windows), and the output written while the tiles are labelled
        many = segment_file(path, tmp_path / "proc.las", seg=seg, engine=engine)
        assert many["engine"] == "processes" and engine.settings["threads"] == 1
        # the workers' OpenMP runtimes started single-threaded (torch-aot's kernels read only that);
        # this process's environment is as it was
        assert engine._pool.submit(os.getenv, "OMP_NUM_THREADS").result() == "1"
        assert os.environ["OMP_NUM_THREADS"] == "2"
        engine.settings = {**engine.settings, "model": str(tmp_path / "gone.safetensors")}  # every task fails
        with pytest.raises(TileError, match="tile 0 failed in a worker process after 1 retries: .*gone.safetensors"):
            segment_file(path, tmp_path / "bad.las", seg=seg, engine=engine)
        assert engine.failed == [0]
    a, b = io.read(tmp_path / "local.las"), io.read(tmp_path / "proc.las")
    assert np.array_equal(a.fields["label"], b.fields["label"]) and local["accuracy"] == many["accuracy"]
    assert not (tmp_path / "bad.las").exists() and not (tmp_path / "bad.las.json").exists()
    with pytest.raises(ParameterError, match="workers"):
        ProcessTiles(seg, workers=0)


def test_labels_are_final_in_order_and_a_waiting_writer_learns_of_a_failure():
    import threading

    from lidarinspect.segment.files import _Labels

    labels = _Labels()
    labels.put(np.arange(5, 10), np.full(5, 3, np.uint8))
    labels.finish(0)  # points 0..4 not labelled yet: nothing is final
    got: list = []
    reader = threading.Thread(target=lambda: got.append(labels.wait(0, 10)))
    reader.start()
    reader.join(0.2)
    assert reader.is_alive()  # still waiting for points 0..4
    labels.put(np.arange(5), np.full(5, 1, np.uint8))
    labels.finish(10)
    reader.join(5)
    assert got[0].tolist() == [1] * 5 + [3] * 5
    labels.put(np.arange(70_000, 70_001), np.ones(1, np.uint8))  # grows the array: final labels kept
    assert labels.wait(0, 10).tolist() == got[0].tolist()
    labels.finish(0, closed=True)  # labelling failed: a writer waiting for more gets None, not a hang
    assert labels.wait(10, 20) is None


def test_segment_command_runs_the_process_engine(tmp_path, survey):
    path, cloud = survey
    result = CliRunner().invoke(app, ["segment", str(path), "-o", str(tmp_path / "o.las"), "--no-progress",
                                      "--engine", "processes", "--workers", "2"], env={"COLUMNS": "200"})
    assert result.exit_code == 0, result.output
    assert "processes engine" in result.output and len(io.read(tmp_path / "o.las")) == len(cloud)
    bad = CliRunner().invoke(app, ["segment", str(path), "--engine", "threads"])
    assert isinstance(bad.exception, ParameterError) and "local, processes or dask" in str(bad.exception)


def _frames_head(folder, n):
    from lidarinspect.io.frames import Frames, read_frames_raw

    f = read_frames_raw(next(folder.glob("*.frames.npz")))
    cut = (lambda a: None if a is None else a[:n])  # noqa: E731
    angles = f.angles if f.angles.ndim == 1 else f.angles[:n]
    return Frames(f.ranges[:n], angles, f.distance[:n], cut(f.timestamp), cut(f.intensity), cut(f.label),
                  cut(f.element_id), f.schema)


def test_streaming_from_a_socket_labels_every_frame_and_stops_cleanly(tmp_path, survey, seg):
    import socket
    import threading

    from lidarinspect.io.sick import format_telegram, frames_to_telegrams
    from lidarinspect.segment.stream import socket_source, stream_to_file

    path, _ = survey
    frames = _frames_head(path.parent, 160)
    payload = b"".join(format_telegram(t) for t in frames_to_telegrams(frames))
    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen(1)
    port = server.getsockname()[1]

    def serve():
        conn, _ = server.accept()
        for i in range(0, len(payload), 4096):  # arbitrary packet boundaries
            conn.sendall(payload[i:i + 4096])
        conn.sendall(b"\x02sSN LMDscandata 1 1")  # a telegram cut short by the disconnect
        conn.close()

    thread = threading.Thread(target=serve, daemon=True)
    thread.start()
    summary = stream_to_file(socket_source("127.0.0.1", port, speed=1.0), tmp_path / "live.las", seg, emit_every=4)
    thread.join(5)
    server.close()
    assert summary["frames"] == 160
    out = io.read(tmp_path / "live.las")
    valid = np.isfinite(frames.ranges).sum()
    assert len(out) == summary["points"] == valid
    assert sorted(np.unique(out.fields["frame"]).tolist()) == sorted(
        {i for i in range(160) if np.isfinite(frames.ranges[i]).any()})
    assert out.fields["label"].max() < 8 and summary["latency_ms"]["max"] > 0
    # the travel of frame i is 1 m/s x its time stamp, as eq. 7 wants
    z = out.points[:, 2]
    assert z.min() >= -1e-6 and z.max() == pytest.approx(frames.timestamp[159] - frames.timestamp[0], abs=0.01)


def test_streaming_a_frames_file_with_the_command(tmp_path, survey):
    from lidarinspect.io.frames import write_frames

    path, _ = survey
    frames = _frames_head(path.parent, 120)
    write_frames(frames, tmp_path / "head.frames.npz")
    result = CliRunner().invoke(app, ["segment", "--stream", str(tmp_path / "head.frames.npz"),
                                      "-o", str(tmp_path / "head.laz")])
    assert result.exit_code == 0, result.output
    assert "120 frames" in result.output and "latency per frame" in result.output
    summary = json.loads((tmp_path / "head.laz.json").read_text())
    assert summary["frames"] == 120 and len(io.read(tmp_path / "head.laz")) == summary["points"]


@pytest.mark.parametrize("ext", ["las", "bag"])
def test_a_laserscan_bag_in_gives_a_labelled_las_or_bag_out(tmp_path, survey, seg, ext):
    from lidarinspect.io._bag_write import write_laserscan_bag

    path, _ = survey
    frames = _frames_head(path.parent, 200)
    write_laserscan_bag(frames, tmp_path / "run.bag")
    summary = segment_file(tmp_path / "run.bag", tmp_path / f"out.{ext}", seg=seg)
    out = io.read(tmp_path / f"out.{ext}")
    assert summary["scene"] == "catenary" and len(out) == np.isfinite(frames.ranges).sum() == summary["points"]
    assert out.fields["label"].max() < 8 and summary["unlabelled"] == 0
    assert np.array_equal(np.unique(out.fields["frame"]), np.flatnonzero(np.isfinite(frames.ranges).any(axis=1)))


def test_streaming_a_laserscan_bag_labels_it_frame_by_frame(tmp_path, survey, seg):
    from lidarinspect.io._bag_write import write_laserscan_bag
    from lidarinspect.io.frames import write_frames
    from lidarinspect.segment.stream import open_source, stream_to_file

    path, _ = survey
    frames = _frames_head(path.parent, 90)
    write_laserscan_bag(frames, tmp_path / "run.bag")
    write_frames(frames, tmp_path / "run.frames.npz")
    from_bag = stream_to_file(open_source(str(tmp_path / "run.bag")), tmp_path / "bag.las", seg)
    from_file = stream_to_file(open_source(str(tmp_path / "run.frames.npz")), tmp_path / "file.las", seg)
    assert from_bag["frames"] == from_file["frames"] == 90
    a, b = io.read(tmp_path / "bag.las"), io.read(tmp_path / "file.las")
    assert len(a) == np.isfinite(frames.ranges).sum() == from_bag["points"]
    assert np.array_equal(a.fields["frame"], b.fields["frame"])
    assert np.mean(a.fields["label"] == b.fields["label"]) > 0.99  # same frames (the bag stores float32 ranges)



@pytest.mark.tvm  # TVM tests run in their own process (see tests/deploy/test_tvm.py)
def test_the_tvm_backend_segments_a_survey_like_eager(tmp_path, survey, seg, monkeypatch):
    pytest.importorskip("tvm", reason="the tvm extra is installed by the test set-up (pip install -e '.[test]')")
    monkeypatch.setenv("LIDARINSPECT_CACHE", str(tmp_path / "cache"))
    path, _ = survey
    eager = segment_file(path, tmp_path / "eager.las", seg=seg)
    tvm = segment_file(path, tmp_path / "tvm.las", seg=Segmenter(model="robotnet-catenary", batch_size=32, backend="tvm"))
    a, b = io.read(tmp_path / "eager.las").fields["label"], io.read(tmp_path / "tvm.las").fields["label"]
    assert tvm["backend"] == "tvm" and (a == b).mean() >= 0.999
    assert abs(tvm["accuracy"]["miou"] - eager["accuracy"]["miou"]) <= 0.002


def test_tta_adds_the_evidence_of_the_mirrored_survey(tmp_path, survey, seg):
    path, cloud = survey
    tta = Segmenter(model="robotnet-catenary", batch_size=32, tta=True, context=False)  # labels: the argmax
    both, plain = tta.predict(cloud), seg.predict(cloud)
    # the survey mirrored across the track centre (x = 0 in eq. 7), cut into the same windows
    mirrored = seg.predict(PointCloud(cloud.xyz * np.array([-1.0, 1.0, 1.0]), fields={"frame": cloud.fields["frame"]}))
    assert np.allclose(both.logp, plain.logp + mirrored.logp, atol=1e-3)
    assert both.samples == plain.samples and np.array_equal(both.votes, plain.votes)
    agree = both.labels == np.argmax(plain.logp + mirrored.logp, axis=1)
    assert agree.mean() > 0.999 and not np.array_equal(both.labels, plain.labels)
    result = CliRunner().invoke(app, ["segment", str(path), "-o", str(tmp_path / "t.las"), "--no-progress", "--tta",
                                      "--no-context"],
                                env={"COLUMNS": "200"})
    assert result.exit_code == 0, result.output
    assert np.array_equal(io.read(tmp_path / "t.las").fields["label"], both.labels)


def test_refine_turns_the_messenger_right_above_a_dropper_into_dropper_by_default_for_catenary_models(
        tmp_path, survey, seg):
    from lidarinspect.core.schema import get_schema
    from lidarinspect.models.refine import vertical_droppers

    path, cloud = survey
    off = Segmenter(model="robotnet-catenary", batch_size=32, refine=False)
    on = Segmenter(model="robotnet-catenary", batch_size=32, refine=True)
    plain, refined = off.predict(cloud), on.predict(cloud)
    schema = seg.schema_for(cloud)
    drop, mess = schema.id_of("dropper"), schema.id_of("catenary wire")
    changed = plain.labels != refined.labels
    assert changed.any() and set(plain.labels[changed]) == {mess} and set(refined.labels[changed]) == {drop}
    assert np.array_equal(refined.labels, vertical_droppers(cloud.xyz, cloud.fields["frame"], plain.labels, schema))
    assert np.array_equal(seg.predict(cloud).labels, refined.labels)  # the default (None) refines a catenary model
    truth = cloud.fields["label"]
    assert ((refined.labels == drop) & (truth == drop)).sum() > ((plain.labels == drop) & (truth == drop)).sum()
    for flags, want, said in (([], refined, True), (["--no-refine"], plain, False), (["--refine"], refined, True)):
        out = tmp_path / f"r{len(flags)}{said}.las"
        result = CliRunner().invoke(app, ["segment", str(path), "-o", str(out), "--no-progress", *flags],
                                    env={"COLUMNS": "200"})
        assert result.exit_code == 0, result.output
        assert np.array_equal(io.read(out).fields["label"], want.labels), flags
        assert json.loads(Path(f"{out}.json").read_text())["refine"] is said
    building = Segmenter(model="robotnet-building")
    assert building.refine is None and not building.refines(get_schema("s3dis"))  # the default skips other models
    with pytest.raises(ParameterError, match="needs a catenary model"):
        Segmenter(model="robotnet-building", refine=True).load()


def test_a_model_that_reads_intensity_refuses_a_cloud_on_another_scale(tmp_path, survey, seg):
    path, cloud = survey
    seg_i = Segmenter(model="robotnet-catenary-intensity", batch_size=32)
    labels = seg_i.predict(cloud).labels  # the LMS511's 0..255, as trained
    assert (labels == cloud.fields["label"]).mean() > 0.9
    wide = cloud.with_fields(intensity=cloud.fields["intensity"].astype(np.float64) * 256)  # 16-bit LAS
    with pytest.raises(FieldScaleMismatch, match="robotnet-catenary-intensity"):
        seg_i.predict(wide)
    assert (seg.predict(wide).labels == seg.predict(cloud).labels).all()  # an xyz model does not read it
    blank = tmp_path / "blank.las"  # a scanner that wrote no intensity: LAS's field, all zeros
    io.write(cloud.with_fields(intensity=np.zeros(len(cloud))), blank)
    out = tmp_path / "out.las"
    result = CliRunner().invoke(app, ["segment", str(blank), "-o", str(out), "--model", "robotnet-catenary-intensity",
                                      "--no-progress"])
    assert isinstance(result.exception, FieldScaleMismatch) and result.exception.exit_code == 6  # as MissingField
    assert "blank.las" in str(result.exception) and "no intensity recorded" in str(result.exception)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["blank.las"]  # no partial output


def test_shifted_window_passes_add_evidence_and_do_not_depend_on_tiles(tmp_path, survey, seg):
    path, cloud = survey
    two = Segmenter(model="robotnet-catenary", batch_size=32, shifts=2)
    plain, both = seg.predict(cloud), two.predict(cloud)
    assert (both.votes >= plain.votes).all() and (both.votes > plain.votes).mean() > 0.5  # pass 1 skips run ends
    assert both.samples > plain.samples and not np.array_equal(both.labels, plain.labels)
    one = Segmenter(model="robotnet-catenary", batch_size=32, shifts=1).predict(cloud)
    assert np.array_equal(one.labels, plain.labels) and np.allclose(one.logp, plain.logp)
    # shifted windows are cut at runs of 16 window widths (960 frames, 38 m here), so tiles and chunks
    # do not change a label: 150 m is 4 tiles of 16 widths
    assert cloud.fields["frame"].max() > 3 * 960
    forward, _, _ = label_stream([cloud[i:i + 5000] for i in range(0, len(cloud), 5000)], two, "catenary")
    tiled, _, _ = label_stream([cloud[i:i + 3000] for i in range(0, len(cloud), 3000)], two, "catenary",
                               tile_windows=3)  # 'auto': tiles of 4 x 3 widths rounded up to 16
    fixed = Segmenter(model="robotnet-catenary", batch_size=32, shifts=2, frame_stride=1)
    small, _, _ = label_stream([cloud[i:i + 3000] for i in range(0, len(cloud), 3000)], fixed, "catenary",
                               tile_windows=2)  # rounded up to 16 widths
    assert np.array_equal(forward, both.labels) and np.array_equal(tiled, both.labels)
    assert np.array_equal(small, both.labels)
    result = CliRunner().invoke(app, ["segment", str(path), "-o", str(tmp_path / "s.las"), "--no-progress",
                                      "--shifts", "2"], env={"COLUMNS": "200"})
    assert result.exit_code == 0, result.output
    assert np.array_equal(io.read(tmp_path / "s.las").fields["label"], both.labels)
    assert json.loads((tmp_path / "s.las.json").read_text())["shifts"] == 2
    with pytest.raises(ParameterError, match="blocks"):
        Segmenter(model="robotnet-building", shifts=2).load()
    with pytest.raises(ParameterError, match="shifts"):
        Segmenter(shifts=0)
    result = CliRunner().invoke(app, ["segment", "--stream", str(path), "-o", str(tmp_path / "x.las"), "--shifts", "2"])
    assert isinstance(result.exception, ParameterError) and "--shifts" in str(result.exception)


def test_the_context_stage_runs_by_default_and_can_be_turned_off(survey, seg):
    _, cloud = survey
    assert seg.context_stage("catenary") is not None
    off = Segmenter(model="robotnet-catenary", batch_size=32, context=False)
    assert off.context_stage("catenary") is None
    a, b = seg.predict(cloud), off.predict(cloud)
    assert np.array_equal(a.logp, b.logp) and np.array_equal(a.votes, b.votes)  # the same network evidence
    assert not np.array_equal(a.labels, b.labels)
    truth = np.asarray(cloud.fields["label"])
    assert np.mean(a.labels == truth) > np.mean(b.labels == truth)  # 150 m never trained on: better with it
    with pytest.raises(ParameterError, match="no context stage"):
        Segmenter(model="robotnet-building", context=True).load("building")
