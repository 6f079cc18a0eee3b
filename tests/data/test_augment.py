"""Augmentations: alignment of points/labels/index, determinism, geometry, parameters."""

import numpy as np
import pytest
import torch

from lidarinspect.core import ParameterError
from lidarinspect.data import CatenaryWindows, RoomBlocks
from lidarinspect.data.augment import (
    Compose,
    Jitter,
    RandomDropout,
    RandomFlip,
    RandomRotate,
    RandomScale,
)
from lidarinspect.io.manifest import read_manifest

ALL = [RandomRotate("y", 90.0), Jitter(0.02, 0.04), RandomScale(0.5, 2.0, anisotropic=True),
       RandomDropout(0.9)]


def _inputs(n=500, seed=0):
    """Points whose column 3 holds the index, labels = index % 7."""
    rng = np.random.default_rng(seed)
    index = rng.permutation(10_000)[:n].astype(np.int64)
    pts = np.column_stack([rng.normal(size=(n, 3)), index]).astype(np.float32)
    return pts, index % 7, index


@pytest.mark.parametrize("aug", [*ALL, Compose(ALL)], ids=repr)
def test_aligned_deterministic_and_pure(aug):
    pts, lab, idx = _inputs()
    before = pts.copy()
    out, lab2, idx2 = aug(pts, lab, idx, np.random.default_rng(1))
    assert np.array_equal(pts, before)  # input untouched
    assert out.shape == pts.shape and out.dtype == np.float32
    assert np.array_equal(out[:, 3], idx2) and np.array_equal(lab2, idx2 % 7)
    again = aug(pts, lab, idx, np.random.default_rng(1))
    assert all(np.array_equal(a, b) for a, b in zip((out, lab2, idx2), again, strict=True))
    other = aug(pts, lab, idx, np.random.default_rng(2))
    assert not np.array_equal(other[0], out)


@pytest.mark.parametrize("axis", ["x", "y", "z"])
def test_rotation_keeps_its_axis(axis):
    pts, lab, idx = _inputs()
    a = "xyz".index(axis)
    out, _, _ = RandomRotate(axis)(pts, lab, idx, np.random.default_rng(3))
    assert np.array_equal(out[:, a], pts[:, a])
    others = [i for i in range(3) if i != a]
    assert np.allclose(np.linalg.norm(out[:, others], axis=1), np.linalg.norm(pts[:, others], axis=1), atol=1e-5)
    assert not np.allclose(out[:, others], pts[:, others])
    # right-handed: a quarter turn about z maps x to y
    unit = np.array([[1, 0, 0, 0]], np.float32)
    q, _, _ = RandomRotate("z", 90.0).forward(unit, np.zeros(1), np.zeros(1), _Fixed(90.0))
    assert np.allclose(q[0, :3], [0, 1, 0], atol=1e-6)


class _Fixed:
    """A stand-in generator whose uniform() returns a fixed value."""

    def __init__(self, value):
        self.value = value

    def uniform(self, lo, hi):
        return self.value


def test_jitter_scale_dropout_specifics():
    pts, lab, idx = _inputs()
    out, _, _ = Jitter(0.5, 0.1)(pts, lab, idx, np.random.default_rng(0))
    assert np.abs(out[:, :3] - pts[:, :3]).max() <= 0.1 + 1e-6
    out, _, _ = RandomScale(2.0, 2.0)(pts, lab, idx, np.random.default_rng(0))
    assert np.allclose(out[:, :3], 2 * pts[:, :3])
    out, lab2, idx2 = RandomDropout(0.9)(pts, lab, idx, np.random.default_rng(5))
    assert len(np.unique(idx2)) < len(idx)  # some were dropped and replaced by duplicates
    assert set(idx2) <= set(idx)
    pos = {v: i for i, v in enumerate(idx)}
    assert np.array_equal(out, pts[[pos[v] for v in idx2]])  # whole rows copied


def test_parameters_and_repr():
    assert repr(RandomRotate("y", 30)) == "RandomRotate(axis='y', degrees=30.0)"
    assert "Jitter(sigma=0.01, clip=0.05)" in repr(Compose([Jitter()]))
    for bad in [lambda: RandomRotate("w"), lambda: RandomRotate("z", 400), lambda: Jitter(-1),
                lambda: RandomScale(0, 1), lambda: RandomScale(2, 1), lambda: RandomDropout(1.0),
                lambda: Compose(Jitter()), lambda: Compose([3])]:
        with pytest.raises(ParameterError):
            bad()
    pts, lab, idx = _inputs()
    with pytest.raises(ParameterError):
        Jitter()(pts[:, :2], lab, idx, np.random.default_rng(0))
    with pytest.raises(ParameterError):
        Jitter()(pts, lab[:3], idx, np.random.default_rng(0))
    with pytest.raises(ParameterError):
        Jitter()(pts, lab, idx, 0)


def test_in_datasets(catenary_dir, building_dir):
    aug = Compose([RandomRotate("y"), Jitter(), RandomDropout(0.5)])
    ds = CatenaryWindows(catenary_dir, "train", points=64, frames_per_window=4,
                         features=("xyz", "pid"), augment=aug, seed=1)
    s, t = ds[3], ds[3]
    assert torch.equal(s["points"], t["points"]) and torch.equal(s["index"], t["index"])
    assert np.array_equal(s["points"][:, 3].numpy(), s["index"].numpy())
    m = read_manifest(catenary_dir)
    cloud = m.read_cloud(m.get(s["scene"]))
    assert np.array_equal(s["labels"].numpy(), cloud.fields["label"][s["index"].numpy()])
    plain = CatenaryWindows(catenary_dir, "train", points=64, frames_per_window=4, seed=1)
    assert not torch.equal(plain[3]["points"], s["points"][:, :3])
    rb = RoomBlocks(building_dir, "train", points=64, augment=RandomRotate("z"))
    p = rb[0]["points"].numpy()
    q = RoomBlocks(building_dir, "train", points=64)[0]["points"].numpy()
    assert np.array_equal(p[:, 2], q[:, 2]) and not np.allclose(p[:, :2], q[:, :2])


def test_flip_mirrors_one_axis_about_half_the_time():
    pts, lab, idx = _inputs()
    out, lab2, idx2 = RandomFlip("x", p=1.0)(pts, lab, idx, np.random.default_rng(0))
    assert np.array_equal(out[:, 0], -pts[:, 0]) and np.array_equal(out[:, 1:], pts[:, 1:])
    assert np.array_equal(lab2, lab) and np.array_equal(idx2, idx)
    same, *_ = RandomFlip("x", p=0.0)(pts, lab, idx, np.random.default_rng(0))
    assert np.array_equal(same, pts) and same is not pts
    flips = [RandomFlip("z")(pts, lab, idx, np.random.default_rng(s))[0][0, 2] == -pts[0, 2] for s in range(200)]
    assert 70 < sum(flips) < 130
    assert repr(RandomFlip()) == "RandomFlip(axis='x', p=0.5)"
    for bad in [lambda: RandomFlip("w"), lambda: RandomFlip("x", 1.5)]:
        with pytest.raises(ParameterError):
            bad()
