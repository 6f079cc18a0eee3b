"""A live ROS 1 node that labels the catenary scanner's frames as they arrive (seed 000, online).

The node subscribes to the 2D scanner's ``sensor_msgs/LaserScan`` (a SICK driver's ``/scan``) and
the robot's ``nav_msgs/Odometry`` (or takes a constant ``speed``) for the travel distance d_i of
eq. 7, feeds every scan to :class:`lidarinspect.segment.stream.FrameStream` (bounded history, one
trailing window every ``emit_every`` frames) and publishes each labelled frame on ``~labelled`` as a
``PointCloud2`` (eq. 7 coordinates: x, y in the scan plane, z = d_i; ``label``, class ``rgb``,
``frame``, ``intensity``), optionally also written to a LAS / LAZ file when the node stops.

A scan waits until the odometry has reached its stamp (as message filters do; at most ``max_wait``
seconds, then the path length so far is used), so d_i is the bag reader's: the labels of a run
played live equal those of ``lidarinspect segment --stream`` on its bag (tested). Start it with
``lidarinspect ros-segment``; Ctrl-C labels what is pending, closes the file and prints the
latency per frame.
"""

from __future__ import annotations

import queue
import threading
import time
from collections import deque
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from ..core.errors import ParameterError
from ..core.pointcloud import PointCloud
from ..io.frames import Frames
from ..io.ros_messages import laserscan_frame, stamp_nanoseconds
from ..segment.engine import Segmenter
from ..segment.stream import FrameStream, LabelledFrame, latency_summary, stream_to_file
from ._ros1 import check_master, odometry_class, pointcloud2_msg, rospy_modules
from ._travel import LiveTravel

__all__ = ["SegmentNode"]


class SegmentNode:
    """The node's state and callbacks (see the module docstring); :meth:`start` then :meth:`run`."""

    def __init__(self, seg: Segmenter, *, name: str = "lidarinspect_segment", scan_topic: str = "/scan",
                 odom_topic: str | None = "/odom", speed: float | None = None, emit_every: int = 2,
                 output: Path | None = None, frame_id: str = "track", max_wait: float = 0.5) -> None:
        if not name or "/" in name:
            raise ParameterError(f"a node name is one word without '/', got {name!r}")
        if speed is None and not odom_topic:
            raise ParameterError("the travel distance d_i needs an odometry topic or a constant speed (m/s)")
        if not max_wait > 0:
            raise ParameterError(f"max_wait must be > 0 s, got {max_wait}")
        self.ros = rospy_modules()
        check_master()
        self.seg, self.name, self.scan_topic, self.frame_id = seg, name, scan_topic, frame_id
        self.odom_topic = None if speed is not None else odom_topic
        self.emit_every, self.output, self.max_wait = int(emit_every), output, float(max_wait)
        self.stream = FrameStream(seg, self.emit_every)  # loads the model before the first scan
        self.schema = self.stream.ckpt.schema
        self.colours = np.array([c.color for c in self.schema.classes], np.uint8)
        self.travel = LiveTravel(speed)
        self._waiting: deque[tuple[int, Any, float]] = deque()  # scans waiting for odometry
        self._lock = threading.Lock()
        self._ready: queue.Queue[tuple[int, Frames]] = queue.Queue()
        self.received = self.published = 0
        self.backlog = 0  # the most scans ever waiting for the model (0-1: it keeps up)
        self.summary: dict[str, Any] | None = None

    # -- ROS wiring ------------------------------------------------------------------------------
    def start(self) -> None:
        ros = self.ros
        check_master()
        ros.rospy.init_node(self.name, anonymous=False)
        self.pub = ros.rospy.Publisher("~labelled", ros.sensor_msgs.PointCloud2, queue_size=100)
        ros.rospy.Subscriber(self.scan_topic, ros.sensor_msgs.LaserScan, self.handle_scan, queue_size=1000)
        if self.odom_topic:
            ros.rospy.Subscriber(self.odom_topic, odometry_class(), self.handle_odometry, queue_size=1000)

    def resolved(self, name: str) -> str:
        return self.ros.rospy.resolve_name(name)

    # -- callbacks (subscriber threads) ------------------------------------------------------------
    def handle_scan(self, msg: Any) -> None:
        with self._lock:
            self._waiting.append((stamp_nanoseconds(msg.header.stamp), msg, time.monotonic()))
        self._release()

    def handle_odometry(self, msg: Any) -> None:
        p = msg.pose.pose.position
        with self._lock:
            self.travel.add_odometry(stamp_nanoseconds(msg.header.stamp), (float(p.x), float(p.y), float(p.z)))
        self._release()

    def _release(self, everything: bool = False) -> None:
        """Hand the scans whose d_i is known (or that waited ``max_wait``) to the labelling loop, in order."""
        with self._lock:
            while self._waiting:
                stamp, msg, arrived = self._waiting[0]
                late = everything or time.monotonic() - arrived > self.max_wait
                d = self.travel.at(stamp, late=late)
                if d is None:
                    return
                self._waiting.popleft()
                self._ready.put((self.received, laserscan_frame(msg, d)))
                self.received += 1
                self.backlog = max(self.backlog, self._ready.qsize())

    # -- the labelling loop (main thread) ------------------------------------------------------------
    def frames(self) -> Iterator[tuple[int, Frames]]:
        """Scans ready for labelling until the node shuts down (then the ones still waiting)."""
        rospy = self.ros.rospy
        while True:
            try:
                yield self._ready.get(timeout=0.05)
                continue
            except queue.Empty:
                pass
            if rospy.is_shutdown():
                break
            self._release()  # scans whose odometry never came: after max_wait
        self._release(everything=True)
        while not self._ready.empty():
            yield self._ready.get_nowait()

    def publish(self, done: list[LabelledFrame]) -> None:
        """Each labelled frame as one PointCloud2 on ``~labelled``."""
        ros = self.ros
        if ros.rospy.is_shutdown():  # the frames labelled at shutdown go to the file only
            return
        for f in done:
            if not len(f.labels):
                continue
            ids = np.minimum(f.labels, len(self.colours) - 1)
            fields = {k: v for k, v in f.fields.items() if k not in ("label", "classification", "rgb")}
            cloud = PointCloud(f.xyz, fields={**fields, "label": f.labels, "rgb": self.colours[ids],
                                              "frame": np.full(len(f.labels), f.index, np.int32)})
            ts = f.fields.get("timestamp")
            stamp = ros.rospy.Time.from_sec(float(ts[0])) if ts is not None and np.isfinite(ts[0]) else ros.rospy.Time.now()
            self.pub.publish(pointcloud2_msg(cloud, ros.std_msgs.Header(stamp=stamp, frame_id=self.frame_id), "float32"))
            self.published += 1

    def run(self) -> dict[str, Any]:
        """Label until shut down; the summary (frames, points, latency per frame in ms)."""
        if self.output is not None:
            self.summary = stream_to_file(self.frames(), self.output, self.seg, self.emit_every,
                                          on_labelled=self.publish)
            return self.summary
        points = 0
        for index, row in self.frames():
            done = self.stream.push(index, row)
            self.publish(done)
            points += sum(len(d.labels) for d in done)
        done = self.stream.flush()
        self.publish(done)
        points += sum(len(d.labels) for d in done)
        self.summary = {"frames": self.received, "points": points, "latency_ms": latency_summary(self.stream.latencies)}
        return self.summary
