"""The vertical-dropper refinement: messenger points right above a dropper point of their frame."""

from __future__ import annotations

import numpy as np
import pytest

from lidarinspect.core.errors import ParameterError
from lidarinspect.core.schema import get_schema
from lidarinspect.models.refine import vertical_droppers

CAT = get_schema("catenary")
CONTACT, DROPPER, MESSENGER, STEADY = (CAT.names.index(n) for n in ("contact wire", "dropper", "catenary wire",
                                                                    "steady arm"))


def _scene():
    """Frame 0 holds a dropper (bottom clamp at y = 5.3 m, x = 0.10); x across, y up, z along."""
    rows = [  # x, y, frame, predicted, should become
        (0.10, 5.30, 0, DROPPER, DROPPER),        # the bottom clamp the model found
        (0.09, 5.28, 0, CONTACT, CONTACT),        # the contact wire under it: below, stays
        (0.12, 6.45, 0, MESSENGER, DROPPER),      # top clamp 1.15 m above, 2 cm across: relabelled
        (0.06, 6.47, 0, MESSENGER, DROPPER),      # 4 cm across: relabelled
        (0.18, 6.46, 0, MESSENGER, MESSENGER),    # 8 cm across: the messenger beside the clamp stays
        (0.10, 5.40, 0, MESSENGER, MESSENGER),    # only 10 cm above (< 0.15 m): stays
        (0.11, 6.46, 1, MESSENGER, MESSENGER),    # the next frame: stays
        (0.10, 6.40, 0, STEADY, STEADY),          # another class above: untouched
    ]
    a = np.array(rows, dtype=float)
    xyz = np.c_[a[:, 0], a[:, 1], a[:, 2] * 0.04]
    return xyz, a[:, 2].astype(np.int64), a[:, 3].astype(np.int64), a[:, 4].astype(np.int64)


def test_messenger_points_right_above_a_dropper_of_their_frame_become_dropper():
    xyz, frames, pred, want = _scene()
    got = vertical_droppers(xyz, frames, pred, CAT)
    assert got.tolist() == want.tolist() and got.dtype == pred.dtype
    assert pred[2] == MESSENGER  # the input is not modified
    # the order of the points does not matter
    perm = np.random.default_rng(0).permutation(len(pred))
    assert np.array_equal(vertical_droppers(xyz[perm], frames[perm], pred[perm], CAT), want[perm])
    # the thresholds are parameters: 10 cm across takes the messenger beside the clamp too
    wide = vertical_droppers(xyz, frames, pred, CAT, lateral=0.10)
    assert wide[4] == DROPPER and np.array_equal(np.delete(wide, 4), np.delete(want, 4))


def test_nothing_moves_without_a_dropper_or_a_messenger():
    xyz, frames, pred, _ = _scene()
    no_drop = np.where(pred == DROPPER, CONTACT, pred)
    assert np.array_equal(vertical_droppers(xyz, frames, no_drop, CAT), no_drop)
    no_mess = np.where(pred == MESSENGER, STEADY, pred)
    assert np.array_equal(vertical_droppers(xyz, frames, no_mess, CAT), no_mess)
    assert vertical_droppers(np.zeros((0, 3)), np.zeros(0, int), np.zeros(0, int), CAT).shape == (0,)


def test_bad_inputs_and_schemas_without_the_classes_are_refused():
    xyz, frames, pred, _ = _scene()
    with pytest.raises(ParameterError, match="catenary model.*'dropper' or 'catenary wire'"):
        vertical_droppers(xyz, frames, pred, get_schema("s3dis"))
    with pytest.raises(ParameterError, match=r"xyz must be \(n, 3\)"):
        vertical_droppers(xyz[:, :2], frames, pred, CAT)
    with pytest.raises(ParameterError, match="frames"):
        vertical_droppers(xyz, frames[:-1], pred, CAT)
    with pytest.raises(ParameterError, match="lateral must be > 0"):
        vertical_droppers(xyz, frames, pred, CAT, lateral=0.0)
