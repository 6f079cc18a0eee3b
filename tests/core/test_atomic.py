import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from lidarinspect import io
from lidarinspect.core import PointCloud, WriteError
from lidarinspect.core._atomic import atomic_path


def test_exception_inside_leaves_dest_untouched(tmp_path):
    dest = tmp_path / "out.las"
    dest.write_bytes(b"previous")
    with pytest.raises(RuntimeError):
        with atomic_path(dest) as tmp:
            tmp.write_bytes(b"half")
            raise RuntimeError("boom")
    assert dest.read_bytes() == b"previous"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.las"]


def test_missing_folder_is_a_write_error(tmp_path):
    with pytest.raises(WriteError, match="does not exist"):
        io.write(PointCloud(np.zeros((1, 3))), tmp_path / "nope" / "x.las")


def test_killed_writer_leaves_no_output(tmp_path):
    dest = tmp_path / "big.laz"
    code = (
        "import numpy as np; from lidarinspect import io; from lidarinspect.core import PointCloud;"
        "c = PointCloud(np.random.rand(6_000_000, 3) * 100, fields={'label': np.zeros(6_000_000, np.uint8)});"
        "print('ready', flush=True);"
        f"io.write(c, {str(dest)!r})"
    )
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    assert proc.stdout.readline().strip() == "ready"
    deadline = time.time() + 20
    while not list(tmp_path.glob(".big.laz.*.part")) and time.time() < deadline:
        time.sleep(0.02)
    time.sleep(0.3)
    assert list(tmp_path.glob(".big.laz.*.part")), "the write never started"
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    assert not dest.exists()  # only a hidden .big.laz.*.part temporary may remain


def test_output_gets_umask_permissions(tmp_path):
    io.write(PointCloud(np.zeros((2, 3))), tmp_path / "p.npz")
    mask = os.umask(0)
    os.umask(mask)
    assert (tmp_path / "p.npz").stat().st_mode & 0o777 == 0o666 & ~mask
