"""Live ROS 1 segmentation latency: scans published at the scanner's rate, labelled frames received.

    python benchmarks/ros_stream_bench.py [--frames 1000] [--hz 25] [--emit-every 2] [--work runs/ros_stream_bench]

Simulates a catenary run (seed 9300), writes it as a LaserScan + Odometry bag, starts Debian's
``rosmaster`` on 127.0.0.1 and ``lidarinspect ros-segment`` (the shipped model, 2 threads), then
plays the bag's messages at --hz from a second process and times each frame from its LaserScan's
publication to the arrival of its labelled PointCloud2 on ``/lidarinspect_segment/labelled`` —
ROS transport, odometry wait, windowing and the model together. Prints median / p95 / max
latency, the frames labelled, and the node's own summary line.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import socket
import subprocess
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))

PLAYER = r"""
import json, sys, time
from pathlib import Path
from rosbags.highlevel import AnyReader
from lidarinspect.service._ros1 import odometry_class, rospy_modules
ros = rospy_modules(); rospy = ros.rospy
rospy.init_node("player", anonymous=True, disable_signals=True)
Odometry = odometry_class()
import numpy as np
arrived = {}
def on_cloud(m):
    off = next(f.offset for f in m.fields if f.name == "frame")
    arrived.setdefault(int(np.frombuffer(bytes(m.data[off:off + 4]), "<i4")[0]), time.perf_counter())
rospy.Subscriber("/lidarinspect_segment/labelled", ros.sensor_msgs.PointCloud2, on_cloud, queue_size=1000)
scan_pub = rospy.Publisher("/scan", ros.sensor_msgs.LaserScan, queue_size=1000)
odom_pub = rospy.Publisher("/odom", Odometry, queue_size=1000)
while scan_pub.get_num_connections() == 0 or odom_pub.get_num_connections() == 0:
    time.sleep(0.05)
time.sleep(0.5)
hz = float(sys.argv[2])
def header(h):
    return ros.std_msgs.Header(stamp=rospy.Time(h.stamp.sec, h.stamp.nanosec), frame_id=h.frame_id)
sent, index, t0 = {}, 0, time.perf_counter()
with AnyReader([Path(sys.argv[1])]) as reader:
    for conn, _t, raw in reader.messages():
        m = reader.deserialize(raw, conn.msgtype)
        if conn.msgtype.endswith("LaserScan"):
            wait = t0 + index / hz - time.perf_counter()
            if wait > 0:
                time.sleep(wait)
            msg = ros.sensor_msgs.LaserScan(header=header(m.header), angle_min=m.angle_min, angle_max=m.angle_max,
                angle_increment=m.angle_increment, time_increment=m.time_increment, scan_time=m.scan_time,
                range_min=m.range_min, range_max=m.range_max, ranges=m.ranges.tolist(), intensities=m.intensities.tolist())
            sent[index] = time.perf_counter()
            scan_pub.publish(msg)
            index += 1
        else:
            o = Odometry(header=header(m.header), child_frame_id=m.child_frame_id)
            p = m.pose.pose.position
            o.pose.pose.position.x, o.pose.pose.position.y, o.pose.pose.position.z = p.x, p.y, p.z
            odom_pub.publish(o)
time.sleep(2.0)
lat = [1000 * (arrived[i] - sent[i]) for i in sorted(arrived) if i in sent]
print(json.dumps({"sent": index, "labelled": len(lat), "latency_ms": lat, "seconds": time.perf_counter() - t0}))
"""


def _port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--frames", type=int, default=1000)
    ap.add_argument("--hz", type=float, default=25.0)
    ap.add_argument("--emit-every", type=int, default=2)
    ap.add_argument("--work", type=Path, default=Path("runs/ros_stream_bench"))
    args = ap.parse_args()
    from lidarinspect.io._bag_write import write_laserscan_bag
    from lidarinspect.io.frames import Frames, read_frames_raw

    args.work.mkdir(parents=True, exist_ok=True)
    bag = args.work / f"run_{args.frames}.bag"
    if not bag.is_file():
        subprocess.run([str(Path(sys.executable).with_name("lidarinspect")), "simulate", "catenary", "--km",
                        f"{args.frames * 0.04 / 1000 + 0.05:.3f}", "--seed", "9300", "-o", str(args.work / "sim"),
                        "--overwrite"], check=True, stdout=subprocess.DEVNULL)
        f = read_frames_raw(next((args.work / "sim").glob("*.frames.npz")))
        n = min(args.frames, len(f.distance))
        cut = (lambda a: None if a is None else a[:n])  # noqa: E731
        angles = f.angles if f.angles.ndim == 1 else f.angles[:n]
        write_laserscan_bag(Frames(f.ranges[:n], angles, f.distance[:n], cut(f.timestamp), cut(f.intensity)), bag)
    port = _port()
    env = {**os.environ, "ROS_MASTER_URI": f"http://127.0.0.1:{port}", "ROS_IP": "127.0.0.1",
           "ROS_HOME": str(args.work / "ros"), "OMP_NUM_THREADS": os.environ.get("OMP_NUM_THREADS", "2")}
    master = subprocess.Popen(["rosmaster", "--core", "-p", str(port)], env=env, stdout=subprocess.DEVNULL,
                              stderr=subprocess.DEVNULL)
    node = subprocess.Popen([str(Path(sys.executable).with_name("lidarinspect")), "ros-segment", "--emit-every",
                             str(args.emit_every)], env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        player = subprocess.run([sys.executable, "-c", PLAYER, str(bag), str(args.hz)], env=env, capture_output=True,
                                text=True, timeout=3600)
    finally:
        node.send_signal(signal.SIGINT)
        text, _ = node.communicate(timeout=120)
        master.kill()
    if player.returncode != 0:
        raise SystemExit(player.stderr[-3000:] + text[-3000:])
    out = json.loads(player.stdout.strip().splitlines()[-1])
    lat = np.asarray(out["latency_ms"])
    print(f"ros_stream_bench: {out['sent']} LaserScans at {args.hz:g} Hz over rosmaster, emit every {args.emit_every}; "
          f"{out['labelled']} labelled frames received")
    print(f"latency publish -> labelled PointCloud2 received: median {np.median(lat):.1f} ms, p95 "
          f"{np.percentile(lat, 95):.1f} ms, max {lat.max():.1f} ms ({out['seconds']:.1f} s of play)")
    print("node: " + " ".join(line.strip() for line in text.strip().splitlines()[-2:]))


if __name__ == "__main__":
    main()
