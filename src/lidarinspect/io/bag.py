"""ROS 1 ``.bag`` files and ROS 2 bag folders (sqlite3 ``.db3`` / ``.mcap``), through ``rosbags``.

Reading (:func:`read_bag`):

* ``sensor_msgs/msg/PointCloud2``: any field layout (see :mod:`._pointcloud2`); all
  messages of the topic are concatenated and ``frame`` holds the message index
  (unless the points carry a ``frame`` field of their own, as the clouds written here do).
* ``sensor_msgs/msg/LaserScan``: eq. 7 of seed 000 with ``a_j = angle_min + j *
  angle_increment`` used as is and ``d_i`` the travel distance at the scan's header
  stamp, from (a) ``nav_msgs/msg/Odometry`` (path length of the positions, linearly
  interpolated), (b) ``/tf`` transforms whose child frame is ``tf_frame`` (same), or
  (c) ``speed`` m/s times the time since the first scan.

Writing: :func:`write_bag` (ROS 1) and :func:`write_bag2` (ROS 2) store one
PointCloud2 per value of the cloud's ``frame`` field; :func:`write_laserscan_bag`
writes :class:`~.frames.Frames` as LaserScan + Odometry messages.

ROS message time is a header stamp (``sec``, ``nanosec``); clouds and frames use float
seconds. A cloud's class schema and offset are not stored (PointCloud2 has no place
for them); coordinates are written as absolute values, FLOAT64 when any
``|coordinate| >= 1e4``. Writing is in :mod:`._bag_write`, the travel distance of
LaserScan frames in :mod:`._bag_distance`.
"""

from __future__ import annotations

import math
import os
from typing import Any

import numpy as np

from ..core.errors import ParameterError, ReadError
from ..core.pointcloud import PointCloud
from ._bag_common import PC2, SCAN, choose_topic, messages, open_bag, stamp_ns, topic_types
from ._bag_distance import travel
from ._bag_write import write_bag, write_bag2, write_laserscan_bag, write_report_bag
from ._pointcloud2 import cloud_parts, decode_points
from .frames import Frames, _check_average, frames_to_cloud
from .ros_messages import laserscan_arrays

__all__ = ["read_bag", "read_bag_frames", "write_bag", "write_bag2", "write_laserscan_bag", "write_report_bag", "bag_topics"]


def bag_topics(source: Any) -> dict[str, str]:
    """``{topic: message type}`` of a bag."""
    with open_bag(source) as reader:
        return topic_types(reader)


# -- reading ------------------------------------------------------------------------------------
def _check_limits(speed: float | None, max_messages: int | None) -> None:
    if max_messages is not None and (not isinstance(max_messages, (int, np.integer)) or max_messages < 1):
        raise ParameterError(f"max_messages must be a whole number >= 1, got {max_messages!r}")
    if speed is not None and not math.isfinite(speed):
        raise ParameterError(f"speed must be a finite number of m/s, got {speed!r}")


def read_bag(
    source: Any,
    topic: str | None = None,
    odom_topic: str | None = None,
    tf_frame: str | None = None,
    speed: float | None = None,
    average: int = 0,
    max_messages: int | None = None,
) -> PointCloud:
    """Read a PointCloud2 or LaserScan topic of a ROS 1 / ROS 2 bag.

    Args:
        source: ``.bag`` file, ROS 2 bag folder, or a ``.db3`` / ``.mcap`` file in one.
        topic: the topic; None picks the only PointCloud2/LaserScan topic.
        odom_topic: LaserScan only: Odometry topic for ``d_i`` (auto-detected when the
            bag has exactly one).
        tf_frame: LaserScan only: use ``/tf`` transforms whose child frame is this
            (``base_link`` when ``/tf`` is used without it being given).
        speed: LaserScan only: constant speed in m/s, ``d_i = speed * (t_i - t_0)``.
        average: LaserScan only: frame averaging (0 = off, k = frames i-k..i+k).
        max_messages: read at most this many messages of the topic.

    Raises:
        TopicNotFound: no such topic / no or several candidate topics (lists them).
        ParameterError: a LaserScan topic but no way to get the travel distance.
        ReadError: a damaged or truncated bag.
    """
    k = _check_average(average)
    _check_limits(speed, max_messages)
    name = os.fspath(source) if not hasattr(source, "read") else "<stream>"
    with open_bag(source) as reader:
        topics = topic_types(reader)
        topic = choose_topic(topics, topic, name)
        msgtype = topics[topic]
        if msgtype == PC2:
            if k:
                raise ParameterError("average= applies to LaserScan topics; this is a PointCloud2 topic")
            cloud = _read_pointclouds(reader, topic, max_messages, name)
        elif msgtype == SCAN:
            frames = _read_scans(reader, topic, topics, odom_topic, tf_frame, speed, max_messages, name)
            cloud = frames_to_cloud(frames, k)
            cloud.metadata.update({"sensor": "ros-laserscan"})
        else:
            raise ReadError(f"topic {topic} has type {msgtype}; only PointCloud2 and LaserScan topics hold points", name)
    cloud.metadata.update({"topic": topic, "msgtype": msgtype})
    cloud.source = name
    return cloud


def read_bag_frames(
    source: Any,
    topic: str | None = None,
    odom_topic: str | None = None,
    tf_frame: str | None = None,
    speed: float | None = None,
    max_messages: int | None = None,
) -> Frames:
    """The raw 2D frames (ranges, angles, travel distance, stamps) of a LaserScan topic.

    Same arguments and errors as :func:`read_bag`; a PointCloud2 topic is refused (it holds
    no frames), naming the bag.
    """
    _check_limits(speed, max_messages)
    name = os.fspath(source) if not hasattr(source, "read") else "<stream>"
    with open_bag(source) as reader:
        topics = topic_types(reader)
        topic = choose_topic(topics, topic, name)
        if topics[topic] != SCAN:
            raise ReadError(f"topic {topic} has type {topics[topic]}; frames come from a LaserScan topic", name)
        return _read_scans(reader, topic, topics, odom_topic, tf_frame, speed, max_messages, name)


def _read_pointclouds(reader: Any, topic: str, limit: int | None, name: str) -> PointCloud:
    xyz_parts: list[np.ndarray] = []
    field_parts: list[dict[str, np.ndarray]] = []
    frame_id = None
    for i, _t, msg in messages(reader, topic, name, limit):
        stamp = int(msg.header.stamp.sec) + int(msg.header.stamp.nanosec) * 1e-9
        try:
            raw = decode_points(msg.fields, msg.data, int(msg.width), int(msg.height), int(msg.point_step),
                                int(msg.row_step), bool(msg.is_bigendian))
            xyz, fields = cloud_parts(raw, stamp)
        except ReadError as exc:
            raise ReadError(f"message {i} on {topic}: {exc.detail}", name) from None
        if "frame" not in fields:
            fields["frame"] = np.full(len(xyz), i, np.int32)
        frame_id = frame_id if frame_id is not None else str(msg.header.frame_id)
        xyz_parts.append(xyz)
        field_parts.append(fields)
    if not xyz_parts:
        raise ReadError(f"topic {topic} has no messages", name)
    common = set(field_parts[0])
    for f in field_parts[1:]:
        common &= {k for k, v in f.items() if k in common and v.shape[1:] == field_parts[0][k].shape[1:]}
    fields = {k: np.concatenate([f[k] for f in field_parts]) for k in field_parts[0] if k in common}
    meta = {"sensor": "ros-pointcloud2", "frame_id": frame_id, "messages": len(xyz_parts)}
    return PointCloud.from_absolute(np.concatenate(xyz_parts), fields=fields, metadata=meta)


def _read_scans(
    reader: Any, topic: str, topics: dict[str, str], odom_topic: str | None, tf_frame: str | None,
    speed: float | None, limit: int | None, name: str,
) -> Frames:
    stamps: list[int] = []
    ranges: list[np.ndarray] = []
    geometry: list[tuple[float, float, int]] = []
    intens: list[np.ndarray | None] = []
    for _i, _t, msg in messages(reader, topic, name, limit):
        r, a0, da, inten = laserscan_arrays(msg)
        ranges.append(r)
        geometry.append((a0, da, r.size))
        intens.append(inten)
        stamps.append(stamp_ns(msg.header))
    if not ranges:
        raise ReadError(f"topic {topic} has no messages", name)
    n_f, n_b = len(ranges), max(r.size for r in ranges)
    grid = np.full((n_f, n_b), np.nan)
    angles = np.full((n_f, n_b), np.nan)
    for i, (r, (a0, da, n)) in enumerate(zip(ranges, geometry, strict=True)):  # per scan, vectorised
        grid[i, :n] = r
        angles[i, :n] = a0 + np.arange(n) * da
    ang = angles[0] if all(g == geometry[0] for g in geometry) and geometry[0][2] == n_b else angles
    intensity = None
    if any(x is not None for x in intens):
        intensity = np.full((n_f, n_b), np.nan, np.float32)
        for i, x in enumerate(intens):
            if x is not None:
                intensity[i, : x.size] = x
    st = np.array(stamps, dtype=np.int64)
    distance = travel(reader, st, topics, odom_topic, tf_frame, speed, name)
    return Frames(grid, ang, distance, st // 1_000_000_000 + (st % 1_000_000_000) * 1e-9, intensity)
