"""CommonShareSampler: every window with a rarer class each epoch, a fresh share of the wire-only ones."""

import numpy as np
import pytest

from lidarinspect import io
from lidarinspect.core import PointCloud
from lidarinspect.core.errors import ParameterError
from lidarinspect.data import CatenaryWindows
from lidarinspect.data.samplers import (
    COMMON_CLASS_SHARE,
    CommonShareSampler,
    common_samples,
    sample_class_counts,
)
from lidarinspect.io.manifest import Manifest, SceneEntry, write_manifest

FRAMES, PER_FRAME, WIDTH = 40, 20, 2
ARM_FRAMES = range(12, 16)  # frames holding a few arm (class 3) points
DROPPER_FRAME = 31  # one dropper (class 1) point


@pytest.fixture(scope="module")
def wires_dir(tmp_path_factory):
    """One scene: the two wires (classes 0 and 4) in every frame, a few arm points in frames 12-15,
    one dropper point in frame 31, frames 36-37 all unlabelled (255) but two wire points."""
    root = tmp_path_factory.mktemp("wires")
    rng = np.random.default_rng(0)
    frame = np.repeat(np.arange(FRAMES, dtype=np.int32), PER_FRAME)
    n = frame.size
    local = np.column_stack([rng.uniform(-1, 1, n), rng.uniform(5, 6, n), 0.04 * frame])
    label = np.where(np.arange(n) % 2 == 0, 0, 4).astype(np.uint8)
    label[np.isin(frame, ARM_FRAMES) & (np.arange(n) % 5 == 0)] = 3
    label[np.flatnonzero(frame == DROPPER_FRAME)[0]] = 1
    label[np.isin(frame, (36, 37))] = 255
    label[np.flatnonzero(frame == 36)[:2]] = 0
    cloud = PointCloud.from_absolute(local, fields={"frame": frame, "label": label}, schema="catenary")
    io.write(cloud, root / "w.las")
    write_manifest(Manifest("catenary", "catenary", [SceneEntry("w", "w.las", "train", 1, points=n)]), root)
    return root, frame, label


def _windows(wires_dir):
    return CatenaryWindows(wires_dir[0], "train", points=16, frames_per_window=WIDTH)


def test_class_counts_are_each_windows_labelled_points(wires_dir):
    _, frame, label = wires_dir
    ds = _windows(wires_dir)
    counts = sample_class_counts(ds, 8)
    assert counts.shape == (len(ds), 8) == (FRAMES // WIDTH, 8)
    for s, (_, f0, f1) in enumerate(ds.windows()):
        lab = label[(frame >= f0) & (frame < f1)].astype(np.int64)
        assert np.array_equal(counts[s], np.bincount(lab[lab != 255], minlength=8))


def test_the_wires_are_common_and_windows_with_an_arm_or_dropper_are_not(wires_dir):
    ds = _windows(wires_dir)
    classes, common = common_samples(sample_class_counts(ds, 8))
    assert np.flatnonzero(classes).tolist() == [0, 4]
    rare = [f0 for (_, f0, f1), c in zip(ds.windows(), common, strict=True) if not c]
    assert rare == [12, 14, 30]  # the arm's two windows and the dropper's; 36-37 (two wire points) is common
    # a class just under the share is not common, one at it is (COMMON_CLASS_SHARE = 0.2)
    assert COMMON_CLASS_SHARE == 0.2
    assert common_samples(np.array([[81, 19]]))[0].tolist() == [True, False]
    assert common_samples(np.array([[80, 20]]))[0].tolist() == [True, True]
    assert common_samples(np.array([[0, 0], [3, 0]]))[1].tolist() == [False, True]  # nothing labelled: kept


def test_each_epoch_draws_every_rare_window_and_a_fresh_share_of_the_common_ones(wires_dir):
    ds = _windows(wires_dir)
    _, common = common_samples(sample_class_counts(ds, 8))
    rare, plain = set(np.flatnonzero(~common).tolist()), set(np.flatnonzero(common).tolist())
    sampler = CommonShareSampler(ds, 0.25, 8, seed=7)
    assert len(sampler) == len(rare) + round(0.25 * len(plain)) == 3 + 4
    drawn = []
    for epoch in range(6):
        sampler.set_epoch(epoch)
        order = list(sampler)
        assert len(order) == len(set(order)) == len(sampler)
        assert rare <= set(order) and set(order) - rare <= plain
        drawn.append(frozenset(set(order) - rare))
        sampler.set_epoch(epoch)
        assert list(sampler) == order  # a function of (seed, epoch): a resumed run draws alike
    assert len(set(drawn)) > 1  # other wire-only windows in other epochs
    assert len(frozenset().union(*drawn)) > 4
    everything = CommonShareSampler(ds, 1.0, 8)
    assert sorted(everything) == list(range(len(ds)))
    assert "share=0.25" in repr(sampler)


@pytest.mark.parametrize("share", [0, -0.5, 1.5])
def test_a_share_outside_zero_to_one_is_refused(wires_dir, share):
    with pytest.raises(ParameterError, match="share"):
        CommonShareSampler(_windows(wires_dir), share, 8)
