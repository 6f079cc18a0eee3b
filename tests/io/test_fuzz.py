"""Property-based: random bytes and damaged files give only typed errors; random clouds round-trip."""

import io as pyio
import tempfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from lidarinspect import io
from lidarinspect.core import LidarInspectError, PointCloud

READABLE = {
    "las": ".las", "laz": ".laz", "ply": ".ply", "pcd": ".pcd", "e57": ".e57", "npy": ".npy", "npz": ".npz",
    "text": ".txt", "frames": ".frames.csv", "sick": ".lmd", "rosbag1": ".bag",
}
# formats that store labels and arbitrary per-point fields
LOSSLESS = ["las", "laz", "ply", "pcd", "npy", "npz", "text", "rosbag1"]
SETTINGS = settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def _read_bytes(fmt: str, data: bytes) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / f"fuzz{READABLE[fmt]}"
        path.write_bytes(data)
        try:
            io.read(path, fmt, nonfinite="keep")
        except LidarInspectError:
            pass
    if io.get_format(fmt).streams:
        try:
            io.read(pyio.BytesIO(data), fmt, nonfinite="keep")
        except LidarInspectError:
            pass


@pytest.mark.parametrize("fmt", sorted(READABLE))
@SETTINGS
@given(data=st.binary(max_size=600))
def test_random_bytes_give_typed_errors(fmt, data):
    _read_bytes(fmt, data)


@pytest.mark.parametrize("fmt", sorted(READABLE))
@SETTINGS
@given(data=st.binary(max_size=200))
def test_random_bytes_after_magic_give_typed_errors(fmt, data):
    magic = (io.get_format(fmt).magic or (b"x y z\n",))[0]
    _read_bytes(fmt, magic + data)


def _valid_bytes(fmt: str) -> bytes:
    rng = np.random.default_rng(1)
    c = PointCloud(rng.random((40, 3)), fields={"label": rng.integers(0, 8, 40), "intensity": rng.random(40)})
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / f"valid{READABLE[fmt]}"
        io.write(c, path)
        return path.read_bytes()


@pytest.mark.parametrize("fmt", LOSSLESS + ["e57"])
@SETTINGS
@given(cut=st.floats(0.0, 1.0), flips=st.lists(st.tuples(st.floats(0.0, 1.0), st.integers(0, 255)), max_size=8))
def test_damaged_files_give_typed_errors(fmt, cut, flips):
    good = bytearray(_VALID.setdefault(fmt, _valid_bytes(fmt)))
    for where, value in flips:
        good[int(where * (len(good) - 1))] = value
    _read_bytes(fmt, bytes(good[: max(1, int(cut * len(good)))]))


_VALID: dict[str, bytes] = {}

coords = hnp.arrays(np.float64, st.tuples(st.integers(0, 60), st.just(3)), elements=st.floats(-500.0, 500.0))


@pytest.mark.parametrize("fmt", LOSSLESS)
@SETTINGS
@given(xyz=coords, base=st.sampled_from([0.0, 1.0e6]), seed=st.integers(0, 2**16))
def test_random_clouds_round_trip(fmt, xyz, base, seed):
    rng = np.random.default_rng(seed)
    n = len(xyz)
    cloud = PointCloud.from_absolute(
        xyz + base,
        fields={"label": rng.integers(0, 256, n), "intensity": rng.integers(0, 1000, n).astype(np.float32), "element_id": rng.integers(-5, 1000, n)},
    )
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / f"c{READABLE[fmt]}"
        io.write(cloud, path)
        back = io.read(path)
    assert len(back) == n
    if n:
        assert np.abs(back.points - cloud.points).max() <= 1e-3
        assert np.array_equal(back.fields["label"], cloud.fields["label"])
        assert np.array_equal(back.fields["element_id"].astype(np.int64), cloud.fields["element_id"].astype(np.int64))


@pytest.mark.parametrize("what", ["chunk count", "chunk size", "item size"])
def test_laz_damage_that_would_make_lazrs_allocate_gigabytes_is_refused_first(what, tmp_path):
    # each of these aborted the whole process (a failed 51-112 GB allocation in lazrs) before the checks
    good = bytearray(_VALID.setdefault("laz", _valid_bytes("laz")))
    point_offset = int.from_bytes(good[96:100], "little")
    table = int.from_bytes(good[point_offset : point_offset + 8], "little")
    vlr = good.find(b"laszip encoded") - 2 + 54  # the laszip VLR's data
    if what == "chunk count":
        good[table + 4 : table + 8] = (3_187_671_041).to_bytes(4, "little")
    elif what == "chunk size":
        good[vlr + 12 : vlr + 16] = (3_204_498_256).to_bytes(4, "little")
    else:
        good[vlr + 36 : vlr + 38] = (60_000).to_bytes(2, "little")  # the first item's size
    path = tmp_path / "damaged.laz"
    path.write_bytes(bytes(good))
    with pytest.raises(LidarInspectError, match="damaged LAZ"):
        io.read(path)
    assert len(io.read(pyio.BytesIO(_VALID["laz"]), "laz")) == 40  # the intact file still reads
