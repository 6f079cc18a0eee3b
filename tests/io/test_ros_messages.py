"""PointCloud2 message objects (rospy / rclpy / rosbags style) <-> PointCloud."""

from types import SimpleNamespace

import numpy as np
import pytest

from lidarinspect.core.errors import ReadError
from lidarinspect.core.pointcloud import PointCloud
from lidarinspect.io.ros_messages import (
    cloud_to_pointcloud2_parts,
    pointcloud2_to_cloud,
    stamp_nanoseconds,
    stamp_seconds,
)


def _message(cloud: PointCloud, ros1: bool = True) -> SimpleNamespace:
    pfs, data, step = cloud_to_pointcloud2_parts(cloud)
    stamp = SimpleNamespace(secs=12, nsecs=500_000_000) if ros1 else SimpleNamespace(sec=12, nanosec=500_000_000)
    return SimpleNamespace(header=SimpleNamespace(stamp=stamp, frame_id="map"), height=1, width=len(cloud),
                           fields=pfs, is_bigendian=False, point_step=step, row_step=step * len(cloud),
                           data=data.tobytes(), is_dense=True)


@pytest.mark.parametrize("ros1", [True, False])
def test_a_cloud_survives_a_message_round_trip(ros1):
    rng = np.random.default_rng(0)
    xyz = rng.uniform(-5, 5, (200, 3))
    cloud = PointCloud.from_absolute(xyz, fields={"label": rng.integers(0, 13, 200).astype(np.uint8),
                                                  "intensity": rng.uniform(0, 1, 200).astype(np.float32)})
    back = pointcloud2_to_cloud(_message(cloud, ros1), where="/scan")
    assert np.allclose(back.points, xyz, atol=1e-5)  # float32 on the wire for small coordinates
    assert np.array_equal(back.label, cloud.label) and np.allclose(back.fields["intensity"], cloud.fields["intensity"])
    assert back.metadata["frame_id"] == "map"
    assert stamp_seconds(_message(cloud, ros1).header.stamp) == 12.5
    assert stamp_nanoseconds(_message(cloud, ros1).header.stamp) == 12_500_000_000


def test_survey_coordinates_go_as_float64_and_nan_returns_are_dropped():
    xyz = np.array([[500000.123, 5400000.456, 301.789], [np.nan, 0, 0], [500001.5, 5400001.5, 302.0]])
    cloud = PointCloud.from_absolute(np.nan_to_num(xyz), fields={})
    msg = _message(cloud)
    assert {f.name: f.datatype for f in msg.fields}["x"] == 8  # FLOAT64
    raw = np.frombuffer(msg.data, dtype=np.float64).copy().reshape(3, 3)
    raw[1, 0] = np.nan
    msg.data = raw.tobytes()
    back = pointcloud2_to_cloud(msg)
    assert len(back) == 2 and np.allclose(back.points, xyz[[0, 2]], atol=1e-6)


def test_a_malformed_message_names_where_it_came_from():
    cloud = PointCloud.from_absolute(np.zeros((10, 3)), fields={})
    msg = _message(cloud)
    msg.data = msg.data[:-5]
    with pytest.raises(ReadError, match="/rtabmap/cloud_map.*truncated"):
        pointcloud2_to_cloud(msg, where="/rtabmap/cloud_map")
    with pytest.raises(ReadError, match="not a PointCloud2"):
        pointcloud2_to_cloud(SimpleNamespace(fields=[]), where="/x")
