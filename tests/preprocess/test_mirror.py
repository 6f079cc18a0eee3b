"""mirror_x: the features of a sample mirrored across x = 0, for test-time augmentation."""

import numpy as np
import pytest
import torch

from lidarinspect.core.errors import ParameterError
from lidarinspect.preprocess.features import mirror_x


def test_xyz_and_room_xyz_mirror_and_other_features_stay():
    names = ("xyz", "intensity", "room_xyz", "rgb")
    x = np.arange(2 * 3 * 10, dtype=np.float32).reshape(2, 3, 10) / 100
    out = mirror_x(x, names)
    assert np.array_equal(out[..., 0], -x[..., 0])  # local x about the sample centre
    assert np.allclose(out[..., 4], 1 - x[..., 4])  # room x: (x - lo) / extent of the mirrored room
    keep = [1, 2, 3, 5, 6, 7, 8, 9]
    assert np.array_equal(out[..., keep], x[..., keep])
    assert x[0, 0, 4] == 0.04  # the input is not modified
    twice = mirror_x(out, names)
    assert np.allclose(twice, x)  # an involution


def test_torch_tensors_are_mirrored_on_a_copy():
    t = torch.ones(1, 4, 3)
    out = mirror_x(t, ["xyz"])
    assert isinstance(out, torch.Tensor) and out[..., 0].eq(-1).all() and t.eq(1).all()


def test_unknown_features_and_wrong_widths_are_refused():
    with pytest.raises(ParameterError, match="'normal'.*may not mirror|may not mirror"):
        mirror_x(np.zeros((1, 6)), ("xyz", "normal"))
    with pytest.raises(ParameterError, match="4 columns, got 3"):
        mirror_x(np.zeros((1, 3)), ("xyz", "intensity"))
