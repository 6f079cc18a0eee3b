"""A ROS 1 master on 127.0.0.1 for the live-node tests (Debian's rosmaster, scripts/apt-packages.txt)."""

from __future__ import annotations

import contextlib
import os
import socket
import subprocess
import sys
from pathlib import Path

CLI = str(Path(sys.executable).with_name("lidarinspect"))
ROSMASTER = "/usr/bin/rosmaster"


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@contextlib.contextmanager
def ros_master(tmp_path: Path):
    """A ROS master on a free port of 127.0.0.1; yields the environment that points nodes to it."""
    port = free_port()
    env = {**os.environ, "ROS_MASTER_URI": f"http://127.0.0.1:{port}", "ROS_IP": "127.0.0.1",
           "ROS_HOME": str(tmp_path / "ros"), "ROS_LOG_DIR": str(tmp_path / "ros" / "log"), "OMP_NUM_THREADS": "1"}
    master = subprocess.Popen([ROSMASTER, "--core", "-p", str(port)], env=env, stdout=subprocess.DEVNULL,
                              stderr=subprocess.DEVNULL)
    try:
        yield env
    finally:
        stop(master)


def stop(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        proc.kill()
        proc.wait(10)
