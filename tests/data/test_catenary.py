"""CatenaryWindows over a tiny synthetic dataset (shuffled LAS clouds with a frame field)."""

import numpy as np
import pytest
import torch

from lidarinspect import io
from lidarinspect.core import MissingField, ParameterError, PointCloud
from lidarinspect.data import CatenaryWindows, adaptive_windows, window_starts
from lidarinspect.io.manifest import Manifest, SceneEntry, read_manifest, write_manifest


@pytest.fixture(scope="module")
def clouds(catenary_dir):
    m = read_manifest(catenary_dir)
    return {s.id: m.read_cloud(s) for s in m.scenes}


def test_window_starts_cover_every_frame():
    for first, last, w, s in [(0, 29, 4, 4), (3, 40, 5, 2), (0, 2, 8, 8), (0, 9, 3, 7)]:
        starts = window_starts(first, last, w, s)
        covered = {f for a in starts for f in range(a, a + w)}
        assert covered >= set(range(first, last + 1)) or s > w
        assert starts[0] == first and starts[-1] + w - 1 >= last
    assert window_starts(0, 29, 4, 4).tolist() == [0, 4, 8, 12, 16, 20, 24, 26]


def test_windows_are_consecutive_frames_and_complete(catenary_dir, clouds):
    ds = CatenaryWindows(catenary_dir, "train", points=200, frames_per_window=4, skip_unlabelled=False)
    assert {sid for sid, _, _ in ds.windows()} == {"cat-1", "cat-2"}
    for i in range(len(ds)):
        s = ds[i]
        cloud = clouds[s["scene"]]
        f0, f1 = s["frames"].tolist()
        assert f1 - f0 == 4
        frames = cloud.fields["frame"][s["index"].numpy()]
        assert frames.min() >= f0 and frames.max() < f1
        # 10..40 points per frame -> at most 160 per window < 200: every point is there, some twice
        want = np.flatnonzero((cloud.fields["frame"] >= f0) & (cloud.fields["frame"] < f1))
        assert s["replaced"] and s["count"] == want.size
        assert np.array_equal(np.unique(s["index"].numpy()), want)
    # every frame of every scene is in some window
    for sid, cloud in clouds.items():
        if sid == "cat-3":
            continue
        seen = {f for scene, a, b in ds.windows() if scene == sid for f in range(a, b)}
        assert seen >= set(np.unique(cloud.fields["frame"]).tolist())


def test_exact_point_count_and_sample_dict(catenary_dir):
    ds = CatenaryWindows(catenary_dir, "train", points=64, frames_per_window=4, features=("xyz", "intensity"))
    s = ds[0]
    assert s["points"].shape == (64, 4) and s["points"].dtype == torch.float32
    assert s["labels"].shape == (64,) and s["labels"].dtype == torch.int64
    assert s["index"].dtype == torch.int64 and s["center"].dtype == torch.float64
    assert not s["replaced"] and s["count"] >= 64
    assert len(np.unique(s["index"].numpy())) == 64  # without replacement
    batch = next(iter(torch.utils.data.DataLoader(ds, batch_size=3)))
    assert batch["points"].shape == (3, 64, 4) and len(batch["scene"]) == 3


def test_labels_and_features_aligned_with_index(catenary_dir, clouds, synth):
    ds = CatenaryWindows(catenary_dir, "train", points=100, frames_per_window=4, stride=2,
                         features=("xyz", "pid", "intensity"), intensity_scale=0.001,
                         skip_unlabelled=False)
    saw_ignored = False
    for i in range(len(ds)):
        s = ds[i]
        idx = s["index"].numpy()
        cloud = clouds[s["scene"]]
        assert np.array_equal(s["points"][:, 3].numpy(), idx)  # pid == file index
        want = synth.cat_label(idx).astype(np.int64)
        unl = np.isin(cloud.fields["frame"][idx], synth.UNLABELLED_FRAMES)
        want[unl] = 255
        assert np.array_equal(s["labels"].numpy(), want)
        saw_ignored |= bool(unl.any())
        assert np.allclose(s["points"][:, 4].numpy(), cloud.fields["intensity"][idx] * 0.001, rtol=1e-6)
    assert saw_ignored  # 255 stays 255


def test_recentred_on_window_centroid(catenary_dir, clouds):
    ds = CatenaryWindows(catenary_dir, "val", points=50, frames_per_window=5)
    assert ds.scene_ids == ["cat-3"]
    cloud = clouds["cat-3"]
    for i in range(len(ds)):
        s = ds[i]
        f0, f1 = s["frames"].tolist()
        window = (cloud.fields["frame"] >= f0) & (cloud.fields["frame"] < f1)
        center = s["center"].numpy()
        assert np.allclose(center, cloud.points[window].mean(axis=0), atol=1e-6)
        assert abs(center[0]) > 9e5  # absolute, survey-sized
        back = s["points"][:, :3].numpy().astype(np.float64) + center
        assert np.allclose(back, cloud.points[s["index"].numpy()], atol=1e-5)
        assert np.abs(s["points"][:, :3].numpy()).max() < 10.0


def test_recentred_along_travel_only_keeps_sensor_x_y(catenary_dir, clouds):
    ds = CatenaryWindows(catenary_dir, "val", points=50, frames_per_window=5, recenter="travel")
    cloud = clouds["cat-3"]
    off = cloud.offset
    for i in range(len(ds)):
        s = ds[i]
        f0, f1 = s["frames"].tolist()
        window = (cloud.fields["frame"] >= f0) & (cloud.fields["frame"] < f1)
        center = s["center"].numpy()  # absolute: the offset in x, y, the window's mean z
        assert np.allclose(center, [off[0], off[1], cloud.points[window, 2].mean()], atol=1e-6)
        pts = s["points"][:, :3].numpy().astype(np.float64)
        local = cloud.xyz[s["index"].numpy()]
        assert np.allclose(pts[:, :2], local[:, :2], atol=1e-6)  # x, y: local (sensor frame)
        assert np.allclose(pts + center, cloud.points[s["index"].numpy()], atol=1e-5)
        assert np.abs(pts).max() < 10.0  # small numbers for float32 whatever the offset
    with pytest.raises(ParameterError, match="recenter"):
        CatenaryWindows(catenary_dir, "val", recenter="mean")


def test_deterministic_and_set_epoch(catenary_dir):
    a = CatenaryWindows(catenary_dir, "train", points=32, frames_per_window=4, seed=7)
    b = CatenaryWindows(catenary_dir, "train", points=32, frames_per_window=4, seed=7, cache=False)
    s0 = a[2]
    for other in (a[2], b[2]):
        assert torch.equal(s0["index"], other["index"]) and torch.equal(s0["points"], other["points"])
    a.set_epoch(1)
    assert not torch.equal(a[2]["index"], s0["index"])
    a.set_epoch(0)
    assert torch.equal(a[2]["index"], s0["index"])
    c = CatenaryWindows(catenary_dir, "train", points=32, frames_per_window=4, seed=8)
    assert not torch.equal(c[2]["index"], s0["index"])
    with pytest.raises(ParameterError):
        a.set_epoch(-1)


def test_unlabelled_windows_skipped(catenary_dir):
    kw = dict(points=16, frames_per_window=4, stride=4)
    skipped = CatenaryWindows(catenary_dir, "train", **kw)
    kept = CatenaryWindows(catenary_dir, "train", skip_unlabelled=False, **kw)
    assert ("cat-1", 4, 8) not in skipped.windows() and ("cat-1", 4, 8) in kept.windows()
    assert len(kept) - len(skipped) == 2  # frames 4..7 of both train scenes
    assert all((s["labels"] != 255).any() for s in (skipped[i] for i in range(len(skipped))))


def test_bad_parameters_and_missing_frame(catenary_dir, tmp_path):
    for kw in [dict(points=0), dict(frames_per_window=0), dict(features=("intensity", "xyz")),
               dict(features="xyz"), dict(seed=-1), dict(augment=3)]:
        with pytest.raises(ParameterError):
            CatenaryWindows(catenary_dir, "train", **kw)
    with pytest.raises(ParameterError):
        CatenaryWindows(catenary_dir, "training")
    cloud = PointCloud(np.random.default_rng(0).random((20, 3)), fields={"label": np.zeros(20)})
    io.write(cloud, tmp_path / "a.las")
    write_manifest(Manifest("catenary", "catenary", [SceneEntry("a", "a.las", "train")]), tmp_path)
    with pytest.raises(MissingField, match="frame"):
        CatenaryWindows(tmp_path, "train")
    with pytest.raises(MissingField, match="nonexistent"):
        CatenaryWindows(catenary_dir, "train", features=("xyz", "nonexistent"))
    ds = CatenaryWindows(catenary_dir, "train", points=8)
    with pytest.raises(IndexError):
        ds[len(ds)]


def test_same_samples_with_loader_workers(catenary_dir):
    ds = CatenaryWindows(catenary_dir, "train", points=32, frames_per_window=4, seed=3)
    load = lambda workers: [b["index"] for b in torch.utils.data.DataLoader(ds, batch_size=4, num_workers=workers)]  # noqa: E731
    assert all(torch.equal(a, b) for a, b in zip(load(0), load(2), strict=True))


def test_adaptive_windows_respect_both_budgets():
    rng = np.random.default_rng(3)
    counts = rng.integers(0, 30, 200)
    counts[50] = 90  # one frame alone over the budget
    counts[100:130] = 0  # a gap wider than a window
    frames = np.repeat(np.arange(200), counts)
    wins = adaptive_windows(frames, width=12, budget=60)
    for (_, b), (c, _) in zip(wins, wins[1:], strict=False):
        assert b <= c  # in order, no overlap
    for a, b in wins:
        held = counts[a:b].sum()
        assert 0 < b - a <= 12 and (held <= 60 or b - a == 1)
    covered = np.zeros(200, bool)
    for a, b in wins:
        covered[a:b] = True
    assert covered[counts > 0].all()
    assert (50, 51) in wins


def test_adaptive_and_cover_score_every_point_once_or_more(catenary_dir, clouds):
    ds = CatenaryWindows(catenary_dir, "train", points=50, frames_per_window=6, adaptive=True,
                         cover=True, skip_unlabelled=False)
    seen = {sid: np.zeros(len(c), bool) for sid, c in clouds.items()}
    for sid, a, b in ds.windows():
        held = ((clouds[sid].fields["frame"] >= a) & (clouds[sid].fields["frame"] < b)).sum()
        assert b - a <= 6 and (held <= 50 or b - a == 1)
    for i in range(len(ds)):
        s = ds[i]
        assert s["points"].shape == (50, 3)
        seen[s["scene"]][s["index"].numpy()] = True
    for sid in ("cat-1", "cat-2"):
        assert seen[sid].all()
    # cover without adaptive: a 6-frame window holds up to 240 points -> several parts
    wide = CatenaryWindows(catenary_dir, "train", points=50, frames_per_window=6, cover=True,
                           skip_unlabelled=False)
    parts = [wide[i]["part"] for i in range(len(wide))]
    assert len(wide) > len(wide.windows()) and max(parts) >= 2
    got = np.zeros(len(clouds["cat-1"]), bool)
    for i in range(len(wide)):
        s = wide[i]
        if s["scene"] == "cat-1":
            got[s["index"].numpy()] = True
    assert got.all()


def test_shifted_passes_put_every_point_in_one_window_per_pass(catenary_dir, clouds):
    from lidarinspect.preprocess.tiling import MAX_FRAME_STRIDE, SHIFT_RUN_WINDOWS

    common = dict(points=50, frames_per_window=6, adaptive=True, cover=True, skip_unlabelled=False)
    plain = CatenaryWindows(catenary_dir, "train", **common)
    two = CatenaryWindows(catenary_dir, "train", shifts=2, **common)
    assert set(plain.windows()) < set(two.windows())  # pass 0 is the plain windows
    edges = {(sid, b) for sid, _, b in plain.windows()}
    assert any((sid, e) in edges for sid, a, b in two.windows() for e in range(a + 1, b))  # pass 1 straddles them
    unit, stride_run = 6 * SHIFT_RUN_WINDOWS, 6 * MAX_FRAME_STRIDE
    assert all(a // unit == (b - 1) // unit for _, a, b in two.windows())  # inside runs of 16 widths
    assert any(a // stride_run != (b - 1) // stride_run for _, a, b in two.windows())  # not cut at 4 widths
    held: dict[int, tuple[str, set]] = {}  # window (item) -> the points its cover chunks hold
    for i in range(len(two)):
        s = two[i]
        item = two._samples[i][0]
        held.setdefault(item, (s["scene"], set()))[1].update(s["index"].tolist())
    seen = {sid: np.zeros(len(c), int) for sid, c in clouds.items()}
    for sid, points in held.values():
        seen[sid][list(points)] += 1
    for sid, c in clouds.items():
        if sid not in ("cat-1", "cat-2"):
            continue
        inner = (c.fields["frame"] % unit >= 3) & (c.fields["frame"] % unit < unit - 3)  # a run's whole blocks
        assert (seen[sid] >= 1).all() and seen[sid].max() == 2  # one window of pass 0, at most one of pass 1
        assert (seen[sid][inner] == 2).all()
    with pytest.raises(ParameterError, match="shifts"):
        CatenaryWindows(catenary_dir, "train", shifts=7, **common)  # more passes than frames in a window


def test_moving_windows_end_on_other_frames_each_epoch(catenary_dir, clouds):
    common = dict(points=50, frames_per_window=6, adaptive=True, skip_unlabelled=False)
    moving = CatenaryWindows(catenary_dir, "train", moving=True, **common)
    plain = CatenaryWindows(catenary_dir, "train", **common)
    assert moving.windows() == plain.windows() and moving.offset == 0  # epoch 0: the plain windows
    seen_offsets = set()
    for epoch in range(1, 6):
        moving.set_epoch(epoch)
        seen_offsets.add(moving.offset)
        covered = {sid: np.zeros(40, int) for sid in ("cat-1", "cat-2")}
        for sid, a, b in moving.windows():
            assert 0 < b - a <= 6
            covered[sid][max(a, 0):b] += 1
        for sid in covered:  # every frame of the scene in exactly one window of this epoch
            frames = np.unique(clouds[sid].fields["frame"])
            assert (covered[sid][frames] == 1).all()
        assert moving[len(moving) - 1]["points"].shape == (50, 3)  # the index follows the new windows
    assert len(seen_offsets - {0}) >= 3  # other frames each epoch
    again = CatenaryWindows(catenary_dir, "train", moving=True, **common)
    again.set_epoch(3)
    moving.set_epoch(3)
    assert again.windows() == moving.windows()  # drawn from (seed, epoch): reproducible, resumable
    plain.set_epoch(3)
    assert plain.windows() == CatenaryWindows(catenary_dir, "train", **common).windows()  # not moving: unchanged
    with pytest.raises(ParameterError, match="do not combine"):
        CatenaryWindows(catenary_dir, "train", moving=True, shifts=2, **common)
