"""A live ROS 1 node for construction progress (seed 001 §4.2.6–4.2.7): scan in, report out.

The node subscribes to the robot's point cloud (``sensor_msgs/PointCloud2``, e.g. RTAB-Map's
``/rtabmap/cloud_map``), keeps the latest one (or, with ``accumulate``, all of them), and compares it
with the design — loaded and sampled once at start — when its service ``~compare``
(``std_srvs/Trigger``) is called, or on every cloud with ``on_cloud``. Each comparison publishes,
latched:

* ``~result`` — ``lidarinspect_msgs/ProgressReport`` (seed 001's message: reference file, prediction
  file, class names, counts, colours; plus completion %, element statuses, deviation, registration
  and the whole JSON; see ``msg/ProgressReport.msg``), generated at run time;
* ``~report`` — the same JSON as ``std_msgs/String`` (for tools without the message definition);
* ``~cloud`` — the scan in design coordinates with its deviation heat map and labels (PointCloud2).

The service answers ``success`` and a one-line summary, or ``success: false`` with the error (no
cloud yet, registration failed, …); the node keeps running. Start it with ``lidarinspect ros-node``.
"""

from __future__ import annotations

import json
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np

from ..core.errors import LidarInspectError, ParameterError
from ..core.pointcloud import PointCloud
from ..io.ros_messages import pointcloud2_to_cloud
from ..progress import CompareOptions, load_reference, run_progress, run_warnings
from ..progress.prior import DEFAULT_ODDS
from ..progress.report import heatmap_cloud, write_report
from ..progress.visibility import load_trajectory
from ._ros1 import (
    check_master,
    odometry_class,
    pointcloud2_msg,
    report_message_class,
    rospy_modules,
)

__all__ = ["ProgressNode", "report_fields", "summary_line", "sensor_position"]


def _hex(color: Any) -> str:
    r, g, b = (int(c) for c in color)
    return f"#{r:02x}{g:02x}{b:02x}"


def _num(v: Any) -> float:
    return float("nan") if v is None else float(v)


def report_fields(result: dict[str, Any]) -> dict[str, Any]:
    """The ProgressReport message fields of a progress result (``ProgressRun.to_dict()``)."""
    msg, comp, dev, reg = result["message"], result["completion"], result["deviation"], result["registration"] or {}
    return {
        "reference_file": str(msg["reference_file"]), "prediction_file": str(msg["prediction_file"]),
        "class_names": list(msg["class_names"]), "colors": [_hex(c) for c in msg["colors"]],
        "reference_counts": [int(c) for c in msg["reference_counts"]],
        "prediction_counts": [int(c) for c in msg["prediction_counts"]],
        "present": [bool(p) for p in msg["present"]], "missing_classes": list(msg["missing_classes"]),
        "completion_pct": [_num(c["completion_pct"]) for c in result["classes"]],
        "overall_completion_pct": _num(comp["completion_pct"]),
        "elements_built": int(comp["built"]), "elements_partial": int(comp["partial"]),
        "elements_missing": int(comp["missing"]), "elements_unobserved": int(comp["unobserved"]),
        "extra_objects": len(result["extras"]),
        "deviation_mean": _num(dev.get("mean")), "deviation_p95": _num(dev.get("p95")),
        "registration_fitness": _num(reg.get("fitness")), "registration_rmse": _num(reg.get("inlier_rmse")),
        "json": json.dumps(result),
    }


def sensor_position(base: Any, quaternion: Any, offset: Any) -> np.ndarray:
    """The scanner's position: the base ``(x, y, z)`` plus the mount ``offset`` (base frame) turned by the
    yaw of ``quaternion`` ``(x, y, z, w)`` (a ground robot: roll and pitch ignored). Shapes: → (3,)."""
    qx, qy, qz, qw = (float(v) for v in quaternion)
    yaw = np.arctan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
    c, s = np.cos(yaw), np.sin(yaw)
    ox, oy, oz = (float(v) for v in offset)
    bx, by, bz = (float(v) for v in base)
    return np.array([bx + c * ox - s * oy, by + s * ox + c * oy, bz + oz], np.float64)


def summary_line(result: dict[str, Any]) -> str:
    """One line for the service's answer: completion, element counts, missing classes (and a warning when the
    comparison had no sensor positions: then surfaces never looked at count as not built)."""
    c = result["completion"]
    missing = result["message"]["missing_classes"]
    blind = "".join(f"; {w}" for w in run_warnings(result["inputs"]))
    return (f"completion {c['completion_pct']}%: built {c['built']}, partial {c['partial']}, missing {c['missing']}, "
            f"unobserved {c['unobserved']}; missing classes: {', '.join(missing) if missing else 'none'}{blind}")


class ProgressNode:
    """The node's state and callbacks (see the module docstring); :meth:`start` then :meth:`spin`.

    ``design``: any design source of :func:`lidarinspect.progress.load_reference`; ``trajectory``:
    sensor positions in the scan's frame (file) for the visibility analysis, or None; ``odom_topic``:
    else a ``nav_msgs/Odometry`` topic in the scan's frame whose poses, moved by ``sensor_offset``
    (the scanner's mount in the base frame, metres), give those positions as the robot drives; ``sweeps``:
    each cloud is one sweep of the scanner (in the odometry's frame, not a map), measured from the sensor
    position of the latest odometry message, so every point's ray origin is known and the comparison gets
    the rays' evidence of what the robot looked through (:func:`lidarinspect.progress.point_frames`); ``output``: a
    folder that also gets each report (``progress.json``, ``report.html``, …) and the scan received.
    The other arguments are those of :func:`lidarinspect.progress.run_progress`.
    """

    def __init__(self, design: Any, *, name: str = "lidarinspect_progress", cloud_topic: str = "/rtabmap/cloud_map",
                 register_scan: bool = True, scan_labels: str = "auto", reference_labels: str = "design",
                 model: str = "auto", backend: str = "torch", trajectory: Any = None, odom_topic: str | None = None,
                 sensor_offset: tuple[float, float, float] = (0.0, 0.0, 0.0), spacing: float = 0.02,
                 units: str | None = None, options: CompareOptions | None = None, on_cloud: bool = False,
                 accumulate: bool = False, output: Path | None = None, frame_id: str = "map",
                 block_stride: Any = "auto", design_prior: float | None = DEFAULT_ODDS, sweeps: bool = False) -> None:
        if not name or "/" in name:
            raise ParameterError(f"a node name is one word without '/', got {name!r}")
        if sweeps and (not odom_topic or trajectory is not None):
            raise ParameterError("sweeps needs an odometry topic (the pose each sweep was measured from) and no trajectory file")
        self.ros = rospy_modules()  # fails early, with the install hint, when rospy is missing
        check_master()  # and before the design is sampled, when no master answers
        self.name, self.cloud_topic, self.frame_id = name, cloud_topic, frame_id
        self.settings = {"register_scan": register_scan, "scan_labels": scan_labels, "reference_labels": reference_labels,
                         "model": model, "backend": backend, "options": options, "block_stride": block_stride,
                         "design_prior": design_prior}
        self.trajectory = None if trajectory is None else load_trajectory(trajectory)
        self.odom_topic, self.sensor_offset = odom_topic, np.asarray(sensor_offset, np.float64).reshape(3)
        self._path: list[np.ndarray] = []  # sensor positions from the odometry (subsampled)
        self.sweeps, self._latest, self._origins = sweeps, None, []  # with sweeps: each received cloud's sensor position
        self.on_cloud, self.accumulate, self.output = on_cloud, accumulate, output
        t0 = time.perf_counter()
        self.reference = load_reference(design, spacing=spacing, units=units)
        self.reference_seconds = time.perf_counter() - t0
        self._clouds: list[PointCloud] = []
        self._lock = threading.Lock()  # guards the clouds and the path (subscriber threads)
        self._busy = threading.Lock()  # one comparison at a time
        self.comparisons = 0

    # -- ROS wiring ------------------------------------------------------------------------------
    def start(self) -> None:
        """Register with the ROS master: subscriber, three latched publishers, the service."""
        ros = self.ros
        check_master()  # again: the master may have gone while the design loaded
        ros.rospy.init_node(self.name, anonymous=False, disable_signals=False)
        self._report_type = report_message_class()
        self.pub_result = ros.rospy.Publisher("~result", self._report_type, queue_size=1, latch=True)
        self.pub_report = ros.rospy.Publisher("~report", ros.std_msgs.String, queue_size=1, latch=True)
        self.pub_cloud = ros.rospy.Publisher("~cloud", ros.sensor_msgs.PointCloud2, queue_size=1, latch=True)
        self.sub = ros.rospy.Subscriber(self.cloud_topic, ros.sensor_msgs.PointCloud2, self.handle_cloud,
                                        queue_size=1, buff_size=1 << 26)
        self.service = ros.rospy.Service("~compare", ros.std_srvs.Trigger, self.handle_compare)
        if self.odom_topic:
            ros.rospy.Subscriber(self.odom_topic, odometry_class(), self.handle_odometry, queue_size=100)

    def spin(self) -> None:
        """Serve until the node is shut down (Ctrl-C, SIGTERM, ``rosnode kill``)."""
        self.ros.rospy.spin()

    def resolved(self, name: str) -> str:
        """The full name of one of the node's topics or services (``'~compare'`` → ``/NODE/compare``)."""
        return self.ros.rospy.resolve_name(name)

    # -- callbacks ------------------------------------------------------------------------------
    def handle_cloud(self, msg: Any) -> None:
        try:
            cloud = pointcloud2_to_cloud(msg, where=f"a message on {self.cloud_topic}")
        except LidarInspectError as exc:
            self.ros.rospy.logerr(f"{self.name}: dropped {exc}")
            return
        with self._lock:
            if self.sweeps:
                if self._latest is None:
                    self.ros.rospy.logerr(f"{self.name}: dropped a sweep on {self.cloud_topic}: no odometry on {self.odom_topic} yet")
                    return
                self._origins.append(self._latest)
                cloud = cloud.with_fields(frame=np.full(len(cloud), len(self._origins) - 1, np.int32))
            self._clouds = [*self._clouds, cloud] if self.accumulate else [cloud]
        self.ros.rospy.loginfo(f"{self.name}: received {len(cloud):,} points on {self.cloud_topic}")
        if self.on_cloud:
            ok, line = self.compare()
            (self.ros.rospy.loginfo if ok else self.ros.rospy.logerr)(f"{self.name}: {line}")

    def handle_odometry(self, msg: Any) -> None:
        """The sensor's position (base pose + ``sensor_offset`` turned by the yaw), kept every 5 cm."""
        p, q = msg.pose.pose.position, msg.pose.pose.orientation
        pos = sensor_position((p.x, p.y, p.z), (q.x, q.y, q.z, q.w), self.sensor_offset)
        with self._lock:
            self._latest = pos
            if not self._path or np.linalg.norm(pos - self._path[-1]) >= 0.05:
                self._path.append(pos)

    def sensors(self) -> np.ndarray | None:
        """The trajectory for the visibility analysis: the file given, the sweeps' sensor positions
        (their points' ``frame`` field indexes them), else the odometry so far."""
        if self.trajectory is not None:
            return self.trajectory
        with self._lock:
            if self.sweeps:
                return np.array(self._origins) if self._origins else None
            return np.array(self._path) if len(self._path) >= 2 else None

    def handle_compare(self, _request: Any) -> Any:
        ok, line = self.compare()
        return self.ros.std_srvs.TriggerResponse(success=ok, message=line)

    # -- the work ------------------------------------------------------------------------------
    def scan(self) -> PointCloud | None:
        """The cloud to compare: the latest received, or all of them with ``accumulate``."""
        with self._lock:
            clouds = list(self._clouds)
        if not clouds:
            return None
        if len(clouds) == 1:
            return clouds[0]
        common = [k for k in clouds[0].fields if all(k in c.fields for c in clouds[1:])]
        return PointCloud.concat([c.select(common) for c in clouds])  # the fields every cloud has

    def compare(self) -> tuple[bool, str]:
        """Compare the current scan with the design and publish; (success, one-line summary or error)."""
        scan, sensors = self.scan(), self.sensors()
        if scan is None:
            return False, f"no point cloud received on {self.cloud_topic} yet"
        with self._busy:
            try:
                run = run_progress(scan, self.reference, trajectory=sensors, **self.settings)
            except LidarInspectError as exc:
                return False, f"{type(exc).__name__}: {exc}"
            result = run.to_dict()
            result["inputs"]["scan"] = f"{self.cloud_topic} ({len(scan):,} points)"
            self._publish(run, result)
            if self.output is not None:
                write_report(run, self.output)
            self.comparisons += 1
        return True, f"{summary_line(result)} ({run.timings['total_s']:.1f} s)"

    def _publish(self, run: Any, result: dict[str, Any]) -> None:
        ros = self.ros
        header = ros.std_msgs.Header(stamp=ros.rospy.Time.now(), frame_id=self.frame_id)
        fields = report_fields(result)
        fields["prediction_file"] = result["inputs"]["scan"]
        self.pub_result.publish(self._report_type(header=header, **fields))
        self.pub_report.publish(ros.std_msgs.String(data=fields["json"]))
        self.pub_cloud.publish(pointcloud2_msg(heatmap_cloud(run), header))
