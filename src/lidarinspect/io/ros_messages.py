"""``sensor_msgs/PointCloud2`` message objects <-> :class:`PointCloud`, for live ROS nodes.

Works on any object with the message's attributes: ``rospy`` messages (ROS 1: ``header.stamp.secs``
/ ``nsecs``), ``rclpy`` or ``rosbags`` ones (``sec`` / ``nanosec``). Decoding and encoding are those
of the bag reader and writer (:mod:`._pointcloud2`), so a cloud received live and one read from a bag
give the same fields.

Shapes: a message of W × H points → a cloud of n = W·H points; ``cloud_to_pointcloud2_parts`` gives
``(fields, data (point_step·n,) uint8, point_step)``.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..core.errors import ParameterError, ReadError
from ..core.pointcloud import PointCloud
from ._pointcloud2 import PointField, cloud_parts, decode_points, encode_points
from .frames import Frames

__all__ = ["pointcloud2_to_cloud", "cloud_to_pointcloud2_parts", "stamp_seconds", "stamp_nanoseconds", "laserscan_arrays", "laserscan_frame"]

#: coordinates at least this large are sent as FLOAT64 (float32 would lose millimetres)
_SMALL = 1e4


def stamp_seconds(stamp: Any) -> float:
    """A header stamp in seconds (ROS 1 ``secs``/``nsecs`` or ROS 2 ``sec``/``nanosec``)."""
    if hasattr(stamp, "secs"):
        return int(stamp.secs) + int(stamp.nsecs) * 1e-9
    return int(getattr(stamp, "sec", 0)) + int(getattr(stamp, "nanosec", 0)) * 1e-9


def stamp_nanoseconds(stamp: Any) -> int:
    """A header stamp in integer nanoseconds (ROS 1 ``secs``/``nsecs`` or ROS 2 ``sec``/``nanosec``)."""
    if hasattr(stamp, "secs"):
        return int(stamp.secs) * 1_000_000_000 + int(stamp.nsecs)
    return int(getattr(stamp, "sec", 0)) * 1_000_000_000 + int(getattr(stamp, "nanosec", 0))


def pointcloud2_to_cloud(msg: Any, where: str = "PointCloud2 message") -> PointCloud:
    """The points of one PointCloud2 message (any field layout; a ``label`` field stays ``label``).

    Raises:
        ReadError: a malformed message, naming ``where`` (e.g. the topic).
    """
    try:
        raw = decode_points(msg.fields, msg.data, int(msg.width), int(msg.height), int(msg.point_step),
                            int(msg.row_step), bool(msg.is_bigendian))
        xyz, fields = cloud_parts(raw, stamp_seconds(msg.header.stamp))
    except AttributeError as exc:
        raise ReadError(f"not a PointCloud2 message ({exc})", where) from None
    except ReadError as exc:
        raise ReadError(exc.detail, where) from None
    keep = np.isfinite(xyz).all(axis=1)  # drivers mark missing returns with NaN (is_dense false)
    if not keep.all():
        xyz, fields = xyz[keep], {k: v[keep] for k, v in fields.items()}
    meta = {"sensor": "ros-pointcloud2", "frame_id": str(getattr(msg.header, "frame_id", ""))}
    return PointCloud.from_absolute(xyz, fields=fields, metadata=meta, source=where)


def cloud_to_pointcloud2_parts(cloud: PointCloud, xyz_dtype: str = "auto") -> tuple[list[PointField], np.ndarray, int]:
    """``(fields, data, point_step)`` of ``cloud`` as one PointCloud2 (little-endian, height 1): absolute
    coordinates, FLOAT64 when any ``|coordinate| >= 1e4`` (``'auto'``), label UINT8, rgb packed."""
    if not isinstance(cloud, PointCloud):
        raise ParameterError(f"needs a PointCloud, got {type(cloud).__name__}")
    pts = cloud.points
    if xyz_dtype == "auto":
        finite = pts[np.isfinite(pts)]
        xyz_dtype = "float64" if finite.size and np.abs(finite).max() >= _SMALL else "float32"
    return encode_points(pts, dict(cloud.fields), xyz_dtype)


def laserscan_arrays(msg: Any) -> tuple[np.ndarray, float, float, np.ndarray | None]:
    """``(ranges (B,) float64 with NaN outside [range_min, range_max], angle_min, angle_increment,
    intensities (B,) float32 or None)`` of one ``sensor_msgs/LaserScan`` (eq. 7's r_j, a_j)."""
    r = np.asarray(msg.ranges, dtype=np.float64)
    lo, hi = float(msg.range_min), float(msg.range_max)
    with np.errstate(invalid="ignore"):
        ok = np.isfinite(r) & (r >= lo) & (r <= hi)
    inten = np.asarray(msg.intensities, dtype=np.float32)
    return np.where(ok, r, np.nan), float(msg.angle_min), float(msg.angle_increment), (
        inten if inten.size == r.size and r.size else None)


def laserscan_frame(msg: Any, distance: float) -> Frames:
    """One LaserScan as a one-frame :class:`Frames` at travel ``distance`` (m; eq. 7's d_i), with its
    header stamp as the timestamp."""
    r, a0, da, inten = laserscan_arrays(msg)
    angles = a0 + np.arange(r.size) * da
    return Frames(r.reshape(1, -1), angles, np.array([float(distance)]), np.array([stamp_seconds(msg.header.stamp)]),
                  None if inten is None else inten.reshape(1, -1))
