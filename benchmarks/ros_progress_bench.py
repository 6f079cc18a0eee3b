"""Live ROS 1 progress node: one ``~compare`` service call on the demo's building, timed.

    python benchmarks/ros_progress_bench.py [--strides model,auto] [--repeats 3] [--no-trajectory]
        [--work runs/ros_progress_bench]

Simulates the demo's building (seed 21, 3 rooms, stage 0.6: walls up, no openings or furniture), starts
Debian's ``rosmaster`` on 127.0.0.1 and, for each ``--block-stride`` in ``--strides``, ``lidarinspect
ros-node --design design.glb --scan-labels model --trajectory building-s21.poses.npz`` (registration on, the
shipped indoor model, the robot's path for the visibility analysis as ``progress`` takes it from beside the
scan, 2 threads). A second process publishes the scan once as a latched PointCloud2 *without* its labels (no
``label``, ``classification`` or ``element_id``: xyz, intensity, ring, scan, timestamp) and calls
``~compare`` ``--repeats`` times; each call is timed from request to answer, and the node's own split
(registration, model, comparison: the ``timings`` of the JSON on ``~report``) is read for each call.
Prints the median and the spread per stride, and the node's start-up (design loading and sampling).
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

CLIENT = r"""
import json, sys, time
from lidarinspect.io import read
from lidarinspect.service._ros1 import pointcloud2_msg, rospy_modules
ros = rospy_modules(); rospy = ros.rospy
rospy.init_node("robot", anonymous=True, disable_signals=True)
scan = read(sys.argv[1])
scan = scan.drop([f for f in scan.fields if f in ("label", "classification", "element_id")])
reports = []
rospy.Subscriber("/lidarinspect_progress/report", ros.std_msgs.String, lambda m: reports.append(json.loads(m.data)))
rospy.wait_for_service("/lidarinspect_progress/compare", timeout=600)
call = rospy.ServiceProxy("/lidarinspect_progress/compare", ros.std_srvs.Trigger)
pub = rospy.Publisher("/scan_map", ros.sensor_msgs.PointCloud2, queue_size=1, latch=True)
pub.publish(pointcloud2_msg(scan, ros.std_msgs.Header(frame_id="map")))
calls = []
while len(calls) < int(sys.argv[2]):
    n = len(reports)
    t0 = time.perf_counter()
    answer = call()
    seconds = time.perf_counter() - t0
    if not answer.success and answer.message.startswith("no point cloud"):  # the latched cloud is on its way
        time.sleep(0.2)
        continue
    while answer.success and len(reports) == n:
        time.sleep(0.05)
    calls.append({"seconds": seconds, "success": answer.success, "message": answer.message,
                  "timings": reports[-1]["timings"] if answer.success else {},
                  "completion": reports[-1]["completion"]["completion_pct"] if answer.success else None,
                  "registration": reports[-1]["registration"] if answer.success else None})
print(json.dumps({"points": len(scan), "fields": sorted(scan.fields), "calls": calls}))
"""


def _port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _stop(proc: subprocess.Popen) -> str:
    proc.send_signal(signal.SIGINT)  # what Ctrl-C or rosnode kill does
    text, _ = proc.communicate(timeout=300)
    return text


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--strides", default="model,auto", help="--block-stride values, comma separated")
    ap.add_argument("--repeats", type=int, default=3, help="service calls per stride")
    ap.add_argument("--no-trajectory", action="store_true", help="no --trajectory: every design point counts as observable")
    ap.add_argument("--work", type=Path, default=Path("runs/ros_progress_bench"))
    args = ap.parse_args()
    cli = str(Path(sys.executable).with_name("lidarinspect"))
    args.work.mkdir(parents=True, exist_ok=True)
    bld = args.work / "bld" / "building-s21"
    if not (bld / "design.glb").is_file():
        subprocess.run([cli, "simulate", "building", "--stage", "0.6", "--seed", "21", "-o", str(args.work / "bld"),
                        "--overwrite"], check=True, stdout=subprocess.DEVNULL)
    port = _port()
    env = {**os.environ, "ROS_MASTER_URI": f"http://127.0.0.1:{port}", "ROS_IP": "127.0.0.1",
           "ROS_HOME": str(args.work / "ros"), "ROS_LOG_DIR": str(args.work / "ros" / "log"),
           "OMP_NUM_THREADS": os.environ.get("OMP_NUM_THREADS", "2")}
    master = subprocess.Popen(["rosmaster", "--core", "-p", str(port)], env=env, stdout=subprocess.DEVNULL,
                              stderr=subprocess.DEVNULL)
    try:
        for stride in args.strides.split(","):
            traj = [] if args.no_trajectory else ["--trajectory", str(bld / "building-s21.poses.npz")]
            node = subprocess.Popen([cli, "ros-node", "--design", str(bld / "design.glb"), "--cloud-topic", "/scan_map",
                                     "--scan-labels", "model", "--block-stride", stride, *traj],
                                    env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
            try:
                client = subprocess.run([sys.executable, "-c", CLIENT, str(bld / "building-s21.las"), str(args.repeats)],
                                        env=env, capture_output=True, text=True, timeout=7200)
            finally:
                text = _stop(node)
            if client.returncode != 0:
                raise SystemExit(client.stderr[-3000:] + text[-3000:])
            out = json.loads(client.stdout.strip().splitlines()[-1])
            flat = " ".join(text.split())  # the console wraps the node's ready line: unwrap, keep it up to its figures
            at = flat.find(": ready:")
            ready = flat[at + 2:flat.find(" s);", at) + 3] if at >= 0 else "(no ready line)"
            secs = np.array([c["seconds"] for c in out["calls"]])
            ok = [c for c in out["calls"] if c["success"]]
            if not ok:
                raise SystemExit(f"--block-stride {stride}: no call succeeded: {out['calls'][-1]['message']}\n" + text[-3000:])
            split = {k: np.median([c["timings"].get(k, np.nan) for c in ok]) for k in ok[0]["timings"]}
            reg = ok[-1]["registration"] or {}
            print(f"ros_progress_bench: --block-stride {stride}, {'no trajectory' if args.no_trajectory else 'trajectory'}: scan {out['points']:,} points sent over rosmaster "
                  f"(fields {', '.join(out['fields']) or 'none'}), {len(secs)} ~compare call(s), "
                  f"{len(ok)} succeeded")
            print(f"  call, request -> answer: median {np.median(secs):.1f} s (min {secs.min():.1f}, max {secs.max():.1f})")
            print("  node's split (median): " + ", ".join(f"{k} {v:.1f} s" for k, v in split.items()))
            done = ", ".join(f"{c['completion']:.2f} %" for c in ok)
            print(f"  overall completion: {done}; registration fitness {reg.get('fitness', float('nan')):.3f}, inlier RMSE "
                  f"{100 * reg.get('inlier_rmse', float('nan')):.2f} cm; answer: {ok[-1]['message']}")
            print(f"  node: {ready}")
    finally:
        master.kill()
        master.wait(10)


if __name__ == "__main__":
    main()
