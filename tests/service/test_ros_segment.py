"""The live ROS 1 segmentation node: a LaserScan + Odometry run played over a real ROS master is
labelled exactly as `segment --stream` labels the bag it came from."""

from __future__ import annotations

import json
import signal
import subprocess
import sys

import numpy as np
import pytest
from typer.testing import CliRunner

from _ros import CLI, ros_master
from lidarinspect import io
from lidarinspect.cli.main import app
from lidarinspect.core.errors import ParameterError
from lidarinspect.service._travel import LiveTravel

# the robot: republishes a bag's LaserScan and Odometry messages in time order (rospy messages now),
# then waits for the node's labelled frames
PLAYER = r"""
import json, sys, time
from rosbags.highlevel import AnyReader
from pathlib import Path
from lidarinspect.service._ros1 import odometry_class, rospy_modules
from lidarinspect.io.ros_messages import pointcloud2_to_cloud
ros = rospy_modules(); rospy = ros.rospy
rospy.init_node("robot", anonymous=True, disable_signals=True)
Odometry = odometry_class()
labelled = []
rospy.Subscriber("/lidarinspect_segment/labelled", ros.sensor_msgs.PointCloud2, lambda m: labelled.append(pointcloud2_to_cloud(m)))
scan_pub = rospy.Publisher("/scan", ros.sensor_msgs.LaserScan, queue_size=1000)
odom_pub = rospy.Publisher("/odom", Odometry, queue_size=1000)
deadline = time.time() + 120
while (scan_pub.get_num_connections() == 0 or odom_pub.get_num_connections() == 0 ) and time.time() < deadline:
    time.sleep(0.05)
def header(h):
    return ros.std_msgs.Header(stamp=rospy.Time(h.stamp.sec, h.stamp.nanosec), frame_id=h.frame_id)
scans = 0
with AnyReader([Path(sys.argv[1])]) as reader:
    for conn, _t, raw in reader.messages():
        m = reader.deserialize(raw, conn.msgtype)
        if conn.msgtype.endswith("LaserScan"):
            scan_pub.publish(ros.sensor_msgs.LaserScan(
                header=header(m.header), angle_min=m.angle_min, angle_max=m.angle_max, angle_increment=m.angle_increment,
                time_increment=m.time_increment, scan_time=m.scan_time, range_min=m.range_min, range_max=m.range_max,
                ranges=list(map(float, m.ranges)), intensities=list(map(float, m.intensities))))
            scans += 1
            time.sleep(0.01)
        else:
            o = Odometry(header=header(m.header), child_frame_id=m.child_frame_id)
            p = m.pose.pose.position
            o.pose.pose.position.x, o.pose.pose.position.y, o.pose.pose.position.z = p.x, p.y, p.z
            odom_pub.publish(o)
want = int(sys.argv[2])
while sum(1 for c in labelled) < want and time.time() < deadline:
    time.sleep(0.05)
frames = sorted({int(c.fields["frame"][0]) for c in labelled})
print(json.dumps({"scans": scans, "labelled_frames": frames, "fields": sorted(labelled[0].fields)}))
"""


@pytest.fixture(scope="module")
def frames(tmp_path_factory):
    from lidarinspect.io.frames import Frames, read_frames_raw

    folder = tmp_path_factory.mktemp("run")
    result = CliRunner().invoke(app, ["simulate", "catenary", "--km", "0.15", "--seed", "424243", "-o", str(folder)])
    assert result.exit_code == 0, result.output
    f = read_frames_raw(next(folder.glob("*.frames.npz")))
    n = 90
    cut = (lambda a: None if a is None else a[:n])  # noqa: E731
    angles = f.angles if f.angles.ndim == 1 else f.angles[:n]
    return Frames(f.ranges[:n], angles, f.distance[:n], cut(f.timestamp), cut(f.intensity), None, None, None)


def test_travel_waits_for_odometry_and_matches_the_bag_definition():
    t = LiveTravel()
    assert t.at(10) is None  # no odometry yet: the scan waits
    t.add_odometry(0, (0.0, 0.0, 0.0))
    t.add_odometry(100, (3.0, 4.0, 0.0))
    assert t.at(100) == 5.0 and t.at(50) == 2.5
    assert t.at(150) is None and t.at(150, late=True) == 5.0  # past the odometry: waits, or the length so far
    t.add_odometry(90, (9.0, 9.0, 9.0))  # older than the last: ignored
    assert t.at(100) == 5.0
    epoch = 1_797_000_000_123_456_789
    e = LiveTravel()
    e.add_odometry(epoch, (0.0, 0.0, 0.0))
    e.add_odometry(epoch + 40_000_000, (0.04, 0.0, 0.0))
    assert e.at(epoch + 20_000_000) == pytest.approx(0.02, abs=1e-12)  # epoch stamps keep their nanoseconds
    s = LiveTravel(speed=2.0)
    assert s.at(1_000_000_000) == 0.0 and s.at(1_500_000_000) == pytest.approx(1.0)
    with pytest.raises(ParameterError):
        LiveTravel(speed=0.0)


def test_a_live_run_is_labelled_as_its_bag_is(tmp_path, frames):
    from lidarinspect.io._bag_write import write_laserscan_bag
    from lidarinspect.segment import Segmenter
    from lidarinspect.segment.stream import open_source, stream_to_file

    write_laserscan_bag(frames, tmp_path / "run.bag")
    offline = stream_to_file(open_source(str(tmp_path / "run.bag")), tmp_path / "offline.las", Segmenter(scene="catenary"))
    with_points = np.flatnonzero(np.isfinite(frames.ranges).any(axis=1))
    with ros_master(tmp_path) as env:
        node = subprocess.Popen([CLI, "ros-segment", "-o", str(tmp_path / "live.las")], env=env,
                                stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        try:
            player = subprocess.run([sys.executable, "-c", PLAYER, str(tmp_path / "run.bag"), str(len(with_points) - 2)],
                                    env=env, capture_output=True, text=True, timeout=240)
        finally:
            node.send_signal(signal.SIGINT)
            text, _ = node.communicate(timeout=60)
    assert player.returncode == 0, player.stderr[-3000:] + text[-3000:]
    out = json.loads(player.stdout.strip().splitlines()[-1])
    assert out["scans"] == 90
    assert set(out["labelled_frames"]) <= set(with_points.tolist()) and len(out["labelled_frames"]) >= len(with_points) - 2
    assert {"frame", "label", "rgb", "intensity"} <= set(out["fields"])
    assert node.returncode == 0 and "shut down: 90 frames" in text and "latency per frame median" in text, text[-3000:]
    live, ref = io.read(tmp_path / "live.las"), io.read(tmp_path / "offline.las")
    assert len(live) == len(ref) == offline["points"]
    assert np.array_equal(live.fields["frame"], ref.fields["frame"])
    assert np.array_equal(live.fields["label"], ref.fields["label"])  # the same d_i, the same windows, the same labels
    assert np.allclose(live.points, ref.points)


def test_the_segment_node_needs_a_travel_source(tmp_path):
    from lidarinspect.segment import Segmenter
    from lidarinspect.service.ros_segment import SegmentNode

    with pytest.raises(ParameterError, match="odometry topic or a constant speed"):
        SegmentNode(Segmenter(scene="catenary"), odom_topic=None)
