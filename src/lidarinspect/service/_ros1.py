"""ROS 1 (rospy) for a lidarinspect environment, and the ProgressReport message type.

Debian's ROS 1 packages (``apt install python3-rospy python3-rosmaster python3-sensor-msgs
python3-std-msgs python3-std-srvs``) or a sourced ROS Noetic install put rospy outside a
virtualenv; :func:`rospy_modules` finds it there, appending those folders to ``sys.path`` (after
the environment's own packages, which keep precedence). The custom message of seed 001 is built at
run time from ``msg/ProgressReport.msg`` with genpy, so no catkin build is needed.
"""

from __future__ import annotations

import importlib
import os
import sys
from functools import cache
from pathlib import Path
from types import SimpleNamespace
from typing import Any

from ..core.errors import LidarInspectError, MissingDependency, MissingTool

__all__ = ["rospy_modules", "report_message_class", "odometry_class", "pointcloud2_msg", "check_master", "MasterUnreachable", "REPORT_TYPE", "MSG_FILE"]

REPORT_TYPE = "lidarinspect_msgs/ProgressReport"
MSG_FILE = Path(__file__).with_name("msg") / "ProgressReport.msg"
_PLACES = ("/opt/ros/noetic/lib/python3/dist-packages", "/usr/lib/python3/dist-packages")
_HINT = ("the ROS 1 node needs rospy: on Debian `apt install python3-rospy python3-rosmaster python3-sensor-msgs "
         "python3-std-msgs python3-std-srvs` (in scripts/apt-packages.txt), or `source /opt/ros/noetic/setup.bash`")


def _import_all() -> SimpleNamespace:
    mods = {name: importlib.import_module(path) for name, path in (
        ("rospy", "rospy"), ("std_msgs", "std_msgs.msg"), ("sensor_msgs", "sensor_msgs.msg"),
        ("std_srvs", "std_srvs.srv"), ("genpy_dynamic", "genpy.dynamic"))}
    return SimpleNamespace(**mods)


class MasterUnreachable(LidarInspectError):
    """No ROS master answers at ``ROS_MASTER_URI``; the message says how to start one."""

    exit_code = 12


@cache
def rospy_modules() -> SimpleNamespace:
    """``rospy``, ``std_msgs.msg``, ``sensor_msgs.msg``, ``std_srvs.srv`` and ``genpy.dynamic``.

    Raises:
        MissingTool: ROS 1's Python packages are not installed (the message says which to install).
    """
    try:
        return _import_all()
    except ImportError:
        pass
    for place in [*os.environ.get("ROS_PYTHONPATH", "").split(os.pathsep), *_PLACES]:
        if place and Path(place, "rospy").is_dir() and place not in sys.path:
            sys.path.append(place)
    try:
        return _import_all()
    except ImportError as exc:
        raise MissingTool(f"{_HINT} ({exc})") from None


@cache
def report_message_class() -> Any:
    """The ``lidarinspect_msgs/ProgressReport`` message class, generated from :data:`MSG_FILE`."""
    ros = rospy_modules()
    header = ros.std_msgs.Header._full_text
    text = MSG_FILE.read_text(encoding="utf-8") + "\n" + "=" * 80 + "\nMSG: std_msgs/Header\n" + header
    return ros.genpy_dynamic.generate_dynamic(REPORT_TYPE, text)[REPORT_TYPE]


def check_master() -> str:
    """The master's URI when a ROS master answers there (rospy would otherwise wait for it forever).

    Raises:
        MasterUnreachable: nothing answers at ``ROS_MASTER_URI``.
    """
    rospy_modules()
    import rosgraph

    uri = rosgraph.get_master_uri()
    if not rosgraph.is_master_online(uri):
        raise MasterUnreachable(f"no ROS master answers at {uri} (ROS_MASTER_URI): start one with `roscore` "
                                "(or `rosmaster --core`), or point ROS_MASTER_URI at the robot's")
    return uri


@cache
def odometry_class() -> Any:
    """``nav_msgs/Odometry``: Debian's python3-nav-msgs when installed, else generated with genpy
    from the ROS 1 definition rosbags carries (the same text, so the same MD5: it talks to any
    odometry publisher)."""
    ros = rospy_modules()
    try:
        return importlib.import_module("nav_msgs.msg").Odometry
    except ImportError:
        pass
    try:
        from rosbags.typesys import Stores, get_typestore
    except ImportError:
        raise MissingDependency("rosbags", "ros", "nav_msgs/Odometry without python3-nav-msgs") from None

    text, _md5 = get_typestore(Stores.ROS1_NOETIC).generate_msgdef("nav_msgs/msg/Odometry")
    return ros.genpy_dynamic.generate_dynamic("nav_msgs/Odometry", text)["nav_msgs/Odometry"]


def pointcloud2_msg(cloud: Any, header: Any, xyz_dtype: str = "auto") -> Any:
    """A rospy ``sensor_msgs/PointCloud2`` holding ``cloud`` (a :class:`PointCloud`), one row."""
    from ..io.ros_messages import cloud_to_pointcloud2_parts

    ros = rospy_modules()
    pfs, data, step = cloud_to_pointcloud2_parts(cloud, xyz_dtype)
    pf = ros.sensor_msgs.PointField
    return ros.sensor_msgs.PointCloud2(
        header=header, height=1, width=len(cloud), is_bigendian=False, point_step=step, row_step=step * len(cloud),
        data=data.tobytes(), is_dense=True, fields=[pf(name=f.name, offset=f.offset, datatype=f.datatype, count=f.count) for f in pfs])
