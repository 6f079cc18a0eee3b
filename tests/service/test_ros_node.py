"""The live ROS 1 progress node against a real ROS master on 127.0.0.1 (Debian's rosmaster)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys

import numpy as np
import pytest

from _ros import CLI, free_port, ros_master
from lidarinspect.core.errors import MissingTool, ParameterError
from lidarinspect.core.mesh import LabelledMesh
from lidarinspect.core.pointcloud import PointCloud
from lidarinspect.progress import DesignModel, reference_from_design, run_progress, save_reference
from lidarinspect.service import _ros1
from lidarinspect.service.ros_node import ProgressNode, report_fields, sensor_position, summary_line
from lidarinspect.sim._building_parts import boxes_mesh

# the robot's side: waits for the node's service, calls it before and after sending the scan, and
# decodes the custom message from its connection header alone (as a subscriber without the package)
CLIENT = r"""
import io, json, sys, time
import numpy as np
from lidarinspect.io import read
from lidarinspect.io.ros_messages import pointcloud2_to_cloud
from lidarinspect.service._ros1 import pointcloud2_msg, rospy_modules
ros = rospy_modules(); rospy = ros.rospy
rospy.init_node("robot", anonymous=True, disable_signals=True)
scan = read(sys.argv[1])
got = {}
def keep(key):
    def cb(msg):
        got[key] = msg
    return cb
rospy.Subscriber("/lidarinspect_progress/result", rospy.AnyMsg, keep("result"))
rospy.Subscriber("/lidarinspect_progress/report", ros.std_msgs.String, keep("report"))
rospy.Subscriber("/lidarinspect_progress/cloud", ros.sensor_msgs.PointCloud2, keep("cloud"))
rospy.wait_for_service("/lidarinspect_progress/compare", timeout=180)
call = rospy.ServiceProxy("/lidarinspect_progress/compare", ros.std_srvs.Trigger)
early = call()
pub = rospy.Publisher("/scan_map", ros.sensor_msgs.PointCloud2, queue_size=1, latch=True)
pub.publish(pointcloud2_msg(scan, ros.std_msgs.Header(frame_id="map")))
deadline = time.time() + 180
while True:
    answer = call()
    if answer.success or time.time() > deadline:
        break
    time.sleep(0.2)
while len(got) < 3 and time.time() < deadline:
    time.sleep(0.1)
raw = got["result"]
defn = raw._connection_header["message_definition"]
kind = raw._connection_header["type"]
cls = ros.genpy_dynamic.generate_dynamic(kind, defn)[kind]
msg = cls().deserialize(raw._buff)
heat = pointcloud2_to_cloud(got["cloud"])
print(json.dumps({
    "early": [early.success, early.message], "answer": [answer.success, answer.message], "type": kind,
    "class_names": list(msg.class_names), "present": [bool(p) for p in msg.present],
    "missing_classes": list(msg.missing_classes), "overall": msg.overall_completion_pct,
    "missing": msg.elements_missing, "colors": list(msg.colors), "frame_id": msg.header.frame_id,
    "report": json.loads(got["report"].data)["completion"], "embedded": json.loads(msg.json)["completion"],
    "heat_points": len(heat), "heat_fields": sorted(heat.fields)}))
"""

# a robot sending its scan in two halves to a node started with --on-cloud --accumulate
STREAM_CLIENT = r"""
import json, sys, time
from lidarinspect.io import read
from lidarinspect.service._ros1 import odometry_class, pointcloud2_msg, rospy_modules
ros = rospy_modules(); rospy = ros.rospy
rospy.init_node("robot", anonymous=True, disable_signals=True)
scan = read(sys.argv[1])
reports = []
rospy.Subscriber("/lidarinspect_progress/report", ros.std_msgs.String, lambda m: reports.append(json.loads(m.data)))
pub = rospy.Publisher("/scan_part", ros.sensor_msgs.PointCloud2, queue_size=2)
Odometry = odometry_class()
odom = rospy.Publisher("/odom", Odometry, queue_size=50)
deadline = time.time() + 120
while (pub.get_num_connections() == 0 or odom.get_num_connections() == 0) and time.time() < deadline:
    time.sleep(0.1)
for k in range(10):  # the robot drives along y = 2.5 m, facing +x, its scanner 0.8 m up
    o = Odometry(header=ros.std_msgs.Header(stamp=rospy.Time(k, 0), frame_id="map"))
    o.pose.pose.position.x, o.pose.pose.position.y, o.pose.pose.orientation.w = 1.0 + 0.4 * k, 2.5, 1.0
    odom.publish(o)
    time.sleep(0.01)
time.sleep(0.5)
west = scan.points[:, 0] < 3.0  # the western half of the room first, then the rest
for part in (scan[west], scan[~west]):
    pub.publish(pointcloud2_msg(part, ros.std_msgs.Header(frame_id="map")))
    n = len(reports)
    while len(reports) == n and time.time() < deadline:
        time.sleep(0.1)
print(json.dumps([{"points": r["inputs"]["scan_points"], "trajectory": r["inputs"]["trajectory"],
                   "ray_origins": r["inputs"]["ray_origins"],
                   "completion": r["completion"]} for r in reports]))
"""


def _room_reference():
    floor = boxes_mesh(np.array([[[0, 0, -0.2], [6, 5, 0]]]), 1, 0, "floor")
    wall = boxes_mesh(np.array([[[0, 5, 0], [6, 5.2, 3]]]), 2, 1, "wall")
    chair = boxes_mesh(np.array([[[1, 1, 0], [1.5, 1.5, 0.9]]]), 8, 2, "chair")
    rows = [{"id": 0, "class": 1, "name": "floor"}, {"id": 1, "class": 2, "name": "wall"},
            {"id": 2, "class": 8, "name": "chair"}]
    return reference_from_design(DesignModel(LabelledMesh.merge([floor, wall, chair]), rows, "room"), spacing=0.03)


def _scan_without_chair(ref) -> PointCloud:
    pts, lab, eid = ref.cloud.points, ref.cloud.label, ref.cloud.fields["element_id"]
    keep = (eid != 2) & (pts[:, 2] >= -1e-6)
    return PointCloud.from_absolute(pts[keep], fields={"label": np.asarray(lab[keep], np.uint8)}, schema="s3dis")


def test_the_report_fields_carry_the_seed_message_and_completion():
    ref = _room_reference()
    d = run_progress(_scan_without_chair(ref), ref, register_scan=False, scan_labels="file", trajectory=None).to_dict()
    f = report_fields(d)
    assert f["missing_classes"] == ["chair"] and f["elements_missing"] == 1
    assert f["class_names"] == ["floor", "wall", "chair"]
    assert len(f["completion_pct"]) == len(f["colors"]) == len(f["present"]) == len(f["reference_counts"]) == 3
    assert f["colors"][1] == "#ff0000" and f["present"] == [True, True, False]
    assert f["completion_pct"][2] == 0.0 and f["completion_pct"][1] == 100.0
    assert np.isnan(f["registration_fitness"])  # not registered
    assert json.loads(f["json"])["completion"]["missing"] == 1
    assert "missing classes: chair" in summary_line(d) and "no trajectory" in summary_line(d)  # none given
    d["inputs"]["trajectory"] = True
    assert "no trajectory" not in summary_line(d)


def test_the_scanner_position_follows_the_robots_heading():
    half = np.sqrt(0.5)
    assert np.allclose(sensor_position((1, 2, 0), (0, 0, 0, 1), (0.5, 0, 0.8)), [1.5, 2, 0.8])  # facing +x
    assert np.allclose(sensor_position((1, 2, 0), (0, 0, half, half), (0.5, 0, 0.8)), [1, 2.5, 0.8])  # +90° yaw
    assert np.allclose(sensor_position((0, 0, 0), (0, 0, 1, 0), (0.5, 0.2, 0)), [-0.5, -0.2, 0])  # 180°


def test_a_missing_rospy_gives_the_install_hint(monkeypatch):
    monkeypatch.setattr(sys, "path", [p for p in sys.path if "dist-packages" not in p])
    for name in [m for m in sys.modules if m.split(".")[0] in ("rospy", "std_msgs", "sensor_msgs", "std_srvs", "genpy")]:
        monkeypatch.delitem(sys.modules, name)
    monkeypatch.setattr(_ros1, "_PLACES", ())
    monkeypatch.setenv("ROS_PYTHONPATH", "")
    _ros1.rospy_modules.cache_clear()
    try:
        with pytest.raises(MissingTool, match="apt install python3-rospy"):
            _ros1.rospy_modules()
    finally:
        _ros1.rospy_modules.cache_clear()


def test_sweeps_need_the_odometry_they_were_measured_from(tmp_path):
    for kw in ({}, {"odom_topic": "/odom", "trajectory": tmp_path / "t.npy"}):
        with pytest.raises(ParameterError, match="sweeps needs an odometry topic"):
            ProgressNode(tmp_path / "design.npy", sweeps=True, **kw)


def test_the_node_compares_a_scan_sent_over_ros_and_stops_cleanly(tmp_path):
    ref = _room_reference()
    save_reference(ref, tmp_path / "design.npy")
    from lidarinspect.io import write

    write(_scan_without_chair(ref), tmp_path / "scan.las")
    with ros_master(tmp_path) as env:
        node = subprocess.Popen([CLI, "ros-node", "--design", str(tmp_path / "design.npy"), "--cloud-topic", "/scan_map",
                                 "--no-register", "--scan-labels", "file", "-o", str(tmp_path / "report")],
                                env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        try:
            client = subprocess.run([sys.executable, "-c", CLIENT, str(tmp_path / "scan.las")], env=env,
                                    capture_output=True, text=True, timeout=420)
        finally:
            node.send_signal(signal.SIGINT)  # what Ctrl-C or rosnode kill does
            text, _ = node.communicate(timeout=30)
    assert client.returncode == 0, client.stderr[-3000:] + text[-3000:]
    out = json.loads(client.stdout.strip().splitlines()[-1])
    assert out["early"] == [False, "no point cloud received on /scan_map yet"]
    ok, line = out["answer"]
    assert ok and "missing 1" in line and "missing classes: chair" in line, line
    assert out["type"] == "lidarinspect_msgs/ProgressReport" and out["frame_id"] == "map"
    assert out["missing_classes"] == ["chair"] and out["missing"] == 1
    assert out["present"][out["class_names"].index("wall")] and not out["present"][out["class_names"].index("chair")]
    assert out["report"] == out["embedded"] and out["report"]["missing"] == 1
    assert 0 < out["overall"] < 100
    assert out["heat_points"] == len(_scan_without_chair(ref)) and {"deviation", "label", "rgb"} <= set(out["heat_fields"])
    assert (tmp_path / "report" / "progress.json").is_file()
    assert node.returncode == 0, text[-3000:]
    assert "ready" in text and "shut down after 1 comparison(s)" in text, text[-3000:]


@pytest.mark.parametrize("sweeps", [False, True])
def test_the_node_compares_every_cloud_it_accumulates(tmp_path, sweeps):
    ref = _room_reference()
    save_reference(ref, tmp_path / "design.npy")
    from lidarinspect.io import read, write

    scan = _scan_without_chair(ref)
    write(scan, tmp_path / "scan.las")
    with ros_master(tmp_path) as env:
        node = subprocess.Popen([CLI, "ros-node", "--design", str(tmp_path / "design.npy"), "--cloud-topic", "/scan_part",
                                 "--no-register", "--on-cloud", "--accumulate", "--odom-topic", "/odom",
                                 "--sensor-offset", "0,0,0.8", *(["--sweeps"] if sweeps else [])],
                                env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        try:
            client = subprocess.run([sys.executable, "-c", STREAM_CLIENT, str(tmp_path / "scan.las")], env=env,
                                    capture_output=True, text=True, timeout=240)
            assert client.returncode == 0, client.stderr[-3000:]
            reports = json.loads(client.stdout.strip().splitlines()[-1])
        finally:
            node.send_signal(signal.SIGINT)
            text, _ = node.communicate(timeout=30)
    sent = read(tmp_path / "scan.las")
    west = int((sent.points[:, 0] < 3.0).sum())
    assert [r["points"] for r in reports] == [west, len(scan)], (reports, text[-3000:])
    assert [r["completion"]["missing"] for r in reports] == [1, 1]  # the chair, seen from both halves
    assert all(r["trajectory"] for r in reports)  # the odometry gave the visibility analysis its path
    assert [r["ray_origins"] for r in reports] == [sweeps, sweeps]  # with --sweeps, each point's ray too
    assert node.returncode == 0 and "shut down after 2 comparison(s)" in text, text[-3000:]


def test_no_ros_master_is_a_clear_error_not_a_hang(tmp_path):
    env = {**os.environ, "ROS_MASTER_URI": f"http://127.0.0.1:{free_port()}", "ROS_HOME": str(tmp_path)}
    run = subprocess.run([CLI, "ros-node", "--design", str(tmp_path / "none.npy")], env=env, capture_output=True,
                         text=True, timeout=60)
    assert run.returncode == 12, run.stderr
    assert "no ROS master answers at http://127.0.0.1:" in run.stderr and "roscore" in run.stderr
