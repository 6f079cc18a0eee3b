"""The deviation (C2C) agrees with CloudCompare's command line (`-C2C_DIST`) on the mean within 1 mm.

CloudCompare is a Debian package (`cloudcompare`, in scripts/apt-packages.txt); it runs headless
with QT_QPA_PLATFORM=offscreen.
"""

import os
import shutil
import subprocess

import numpy as np

from _buildings import reference, survey
from lidarinspect.progress import CompareOptions, compare


def _cloudcompare() -> str:
    exe = shutil.which("CloudCompare") or shutil.which("cloudcompare")
    assert exe, "CloudCompare is not installed: apt-get install cloudcompare (scripts/setup.sh does it)"
    return exe


def test_c2c_mean_matches_cloudcompare_within_1mm(tmp_path):
    sv = survey(0.7)
    rng = np.random.default_rng(3)
    scan = sv.scan.points[rng.choice(len(sv.scan), 20000, replace=False)]
    scan = scan + rng.normal(0, 0.01, scan.shape)  # some noise off the surfaces
    ref = reference()
    res = compare(scan, None, ref, options=CompareOptions(deviation="c2c", match="geometry"))
    ours = float(res.deviation.mean())
    np.savetxt(tmp_path / "scan.asc", scan, fmt="%.6f")
    np.savetxt(tmp_path / "ref.asc", ref.cloud.points, fmt="%.6f")
    env = {**os.environ, "QT_QPA_PLATFORM": "offscreen"}
    cmd = [_cloudcompare(), "-SILENT", "-AUTO_SAVE", "OFF", "-C_EXPORT_FMT", "ASC", "-O", "scan.asc", "-O", "ref.asc",
           "-C2C_DIST", "-SAVE_CLOUDS"]
    out = subprocess.run(cmd, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stdout + out.stderr
    saved = [p for p in tmp_path.glob("scan_C2C_DIST*.asc")]
    assert len(saved) == 1, out.stdout
    cc = np.loadtxt(saved[0])
    assert cc.shape == (len(scan), 4)  # x y z + the C2C distance scalar field
    assert np.allclose(cc[:, :3], scan, atol=1e-5)
    assert abs(float(cc[:, 3].mean()) - ours) < 0.001, (cc[:, 3].mean(), ours)
    assert np.percentile(np.abs(cc[:, 3] - res.deviation), 99) < 0.001
