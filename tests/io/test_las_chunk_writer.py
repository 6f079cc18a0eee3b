"""LasChunkWriter: chunk by chunk equals one write; failure leaves no file."""

import numpy as np
import pytest

from lidarinspect import io
from lidarinspect.core import PointCloud
from lidarinspect.core.errors import WriteError
from lidarinspect.io.las import LasChunkWriter


def _cloud(n, seed=0):
    rng = np.random.default_rng(seed)
    pts = rng.uniform(0, 100, (n, 3)) + np.array([5e5, 4e6, 10.0])
    return PointCloud.from_absolute(pts, fields={"label": rng.integers(0, 8, n).astype(np.uint8),
                                                 "intensity": rng.uniform(0, 1, n).astype(np.float32),
                                                 "frame": rng.integers(0, 50, n).astype(np.int32)},
                                    schema="catenary")


@pytest.mark.parametrize("ext", ["las", "laz"])
def test_chunks_equal_one_write(tmp_path, ext):
    cloud = _cloud(1000)
    io.write(cloud, tmp_path / f"whole.{ext}")
    with LasChunkWriter(tmp_path / f"chunks.{ext}", compress=ext == "laz") as w:
        for start in range(0, 1000, 300):
            w.write(cloud[start:start + 300])
    a, b = io.read(tmp_path / f"whole.{ext}"), io.read(tmp_path / f"chunks.{ext}")
    assert np.allclose(a.points, b.points, atol=1e-3) and len(b) == 1000
    for key in ("label", "frame", "classification"):
        assert np.array_equal(a.fields[key], b.fields[key])
    assert np.allclose(a.fields["intensity"], b.fields["intensity"])
    assert b.schema.name == "catenary"


def test_failure_leaves_no_file_and_mismatched_chunk_is_refused(tmp_path):
    dest = tmp_path / "out.las"
    cloud = _cloud(100)
    with pytest.raises(WriteError, match="differ"):
        with LasChunkWriter(dest) as w:
            w.write(cloud)
            w.write(cloud.drop(["frame"]))
    assert not dest.exists() and not list(tmp_path.iterdir())
    with pytest.raises(RuntimeError):
        with LasChunkWriter(dest) as w:
            w.write(cloud)
            raise RuntimeError("killed")
    assert not list(tmp_path.iterdir())
    with pytest.raises(WriteError, match="does not exist"):
        LasChunkWriter(tmp_path / "missing" / "x.las")
