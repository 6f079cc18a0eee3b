"""One call from a scan and a design to a progress result: :func:`run_progress`."""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..core.errors import MissingField, ParameterError
from ..core.pointcloud import PointCloud
from .compare import CompareOptions, ProgressResult, compare
from .prior import DEFAULT_ODDS, design_prior_labels
from .reference import Reference, load_reference
from .register import Registration, register, structure_mask
from .visibility import load_trajectory, point_frames, trajectory_times

__all__ = ["ProgressRun", "run_progress", "run_warnings", "SCAN_LABELS", "REFERENCE_LABELS", "NO_TRAJECTORY_WARNING"]

#: Where the scan's class labels come from ('auto': the scan's own labels when it has them — e.g. the
#: output of ``lidarinspect segment`` — else the shipped indoor model).
SCAN_LABELS = ("auto", "model", "file", "none")
#: Where the reference's class labels come from: the design's own (default) or the model (seed 001).
REFERENCE_LABELS = ("design", "model")
#: The one wording of the no-trajectory warning, shared by the JSON result, the report, the CLI and the ROS node.
NO_TRAJECTORY_WARNING = ("no trajectory (--trajectory FILE, <scan>.poses.npz beside the scan, or the ROS node's "
                         "--odom-topic): every design surface counted as observable, so surfaces the scanner never "
                         "looked at (a slab's top, a wall's outer face, a high beam) count as not built and completion "
                         "is a lower bound")


def run_warnings(inputs: dict[str, Any]) -> list[str]:
    """The warnings a result's ``inputs`` call for (today: :data:`NO_TRAJECTORY_WARNING` when it had none)."""
    return [] if inputs.get("trajectory", True) else [NO_TRAJECTORY_WARNING]


@dataclass
class ProgressRun:
    """Everything :func:`run_progress` produced; ``scan`` is in design coordinates."""

    result: ProgressResult
    reference: Reference
    scan: PointCloud
    scan_labels: np.ndarray | None
    registration: Registration | None
    inputs: dict[str, Any]
    timings: dict[str, float] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """The JSON result: inputs, warnings, registration, completion, classes, elements, deviation, extras, and the
        seed-001 message (reference file, prediction file, class names, counts, colours)."""
        classes = self.result.classes
        message = {"reference_file": self.inputs["design"], "prediction_file": self.inputs["scan"],
                   "class_names": [c["class_name"] for c in classes], "colors": [c["color"] for c in classes],
                   "reference_counts": [c["reference_points"] for c in classes],
                   "prediction_counts": [c["scan_points"] for c in classes],
                   "present": [c["present"] for c in classes],
                   "missing_classes": [c["class_name"] for c in classes if c["reference_points"] and not c["present"]]}
        return {"format": "lidarinspect-progress", "version": 1, "inputs": self.inputs,
                "warnings": run_warnings(self.inputs),
                "registration": self.registration.to_dict() if self.registration else None,
                **self.result.to_dict(), "message": message, "timings": {k: round(v, 3) for k, v in self.timings.items()}}


def _labels(cloud: PointCloud, how: str, model: str, backend: str, block_stride: Any = "auto",
            prior: tuple[Reference, float, float] | None = None) -> np.ndarray | None:
    """The scan's labels from ``how``; model labels with ``prior`` = (reference, odds, tolerance) use the design as a
    prior (:mod:`.prior`; the cloud must then be in design coordinates)."""
    if how == "none":
        return None
    if how == "file":
        if cloud.label is None:
            raise MissingField("--scan-labels file needs a 'label' or 'classification' field; use "
                               "--scan-labels model to segment the scan", cloud.source)
        return np.asarray(cloud.label, np.uint8)
    from ..segment import Segmenter

    seg = Segmenter(model=model, scene="building", backend=backend, block_stride=block_stride)
    pred = seg.predict(cloud, scene="building")
    if prior is None:
        return pred.labels.astype(np.uint8)
    ids = [c.id for c in seg.load("building")[0].schema.classes]
    return design_prior_labels(cloud.points, pred.logp, pred.votes, ids, prior[0], odds=prior[1], tolerance=prior[2])


def run_progress(
    scan: Any, design: Any, *, register_scan: bool = True, init: np.ndarray | None = None, scan_labels: str = "auto",
    reference_labels: str = "design", model: str = "auto", backend: str = "torch", trajectory: Any = "auto",
    spacing: float = 0.02, units: str | None = None, options: CompareOptions | None = None,
    voxel: float = 0.1, seed: int = 0, block_stride: Any = "auto", design_prior: float | None = DEFAULT_ODDS,
) -> ProgressRun:
    """Load, register, label and compare (see :mod:`lidarinspect.progress`).

    ``scan``: a path or PointCloud; ``design``: a path (mesh, URDF / SDF, IFC, labelled cloud)
    or a :class:`Reference`. ``trajectory``: sensor positions in scan coordinates (path or
    (m, 3) array), ``'auto'`` (a ``<scan>.poses.npz`` beside the scan, as the simulator
    writes) or None (no visibility analysis); a ``scan`` / ``frame`` field of the scan, or its
    timestamps against the trajectory's times, ties each point to its ray's origin
    (:func:`.visibility.point_frames`) for the ray evidence of what was looked through. ``block_stride``: the model's block stride (see
    :class:`lidarinspect.segment.Segmenter`). ``design_prior``: the prior odds of the design's classes
    near each point when the model labels the scan (:mod:`.prior`; None or 0: the model's labels as they are).
    """
    from .. import io

    if scan_labels not in SCAN_LABELS:
        raise ParameterError(f"scan_labels must be one of {', '.join(SCAN_LABELS)}, got {scan_labels!r}")
    if reference_labels not in REFERENCE_LABELS:
        raise ParameterError(f"reference_labels must be one of {', '.join(REFERENCE_LABELS)}, got {reference_labels!r}")
    if design_prior is not None and design_prior != 0 and not design_prior >= 1:
        raise ParameterError(f"design_prior must be >= 1 (odds), or 0 / None for none, got {design_prior!r}")
    t: dict[str, float] = {}
    t0 = time.perf_counter()
    scan_path = Path(scan) if not isinstance(scan, PointCloud) else None
    cloud = io.read(scan_path) if scan_path is not None else scan
    if not len(cloud):
        raise ParameterError(f"{scan_path or 'the scan'}: holds no points")
    ref = design if isinstance(design, Reference) else load_reference(design, spacing=spacing, units=units, seed=seed)
    t["load_s"] = time.perf_counter() - t0
    sensors, times = _trajectory(trajectory, scan_path)
    frames = None if sensors is None else point_frames(cloud.fields, len(sensors), times)
    t1 = time.perf_counter()
    reg = None
    xyz = cloud.points
    if register_scan:
        normals = ref.cloud.fields.get("normal")
        reg = register(xyz, ref.cloud.points, voxel=voxel, init=init, seed=seed, sensors=sensors,
                       design_normals=None if normals is None else np.asarray(normals, np.float64),
                       fine_design=structure_mask(ref.cloud.label))
        xyz = reg.apply(xyz)
        if sensors is not None:
            sensors = reg.apply(sensors)
    t["register_s"] = time.perf_counter() - t1
    aligned = PointCloud.from_absolute(xyz, offset=ref.cloud.offset, fields=dict(cloud.fields), schema=cloud.schema,
                                       source=cloud.source, metadata=dict(cloud.metadata))
    t2 = time.perf_counter()
    if scan_labels == "auto":
        scan_labels = "file" if cloud.label is not None else "model"
    tol = (options or CompareOptions()).tolerance
    prior = (ref, float(design_prior), tol) if design_prior else None
    labels = _labels(aligned, scan_labels, model, backend, block_stride, prior)
    if reference_labels == "model":
        ref = Reference(ref.cloud.with_fields(label=_labels(ref.cloud, "model", model, backend, block_stride)), ref.elements,
                        ref.source, ref.spacing, ref.unmapped)
    t["segment_s"] = time.perf_counter() - t2
    t3 = time.perf_counter()
    result = compare(xyz, labels, ref, sensors=sensors, frames=frames, options=options)
    t["compare_s"] = time.perf_counter() - t3
    t["total_s"] = time.perf_counter() - t0
    inputs = {"scan": str(scan_path) if scan_path else (cloud.source or "scan"), "design": ref.source,
              "scan_points": len(cloud), "reference_points": len(ref.cloud), "spacing": ref.spacing,
              "scan_labels": scan_labels, "reference_labels": reference_labels,
              "model": model if scan_labels == "model" or reference_labels == "model" else None,
              "design_prior": float(design_prior) if design_prior and scan_labels == "model" else None,
              "registered": bool(register_scan), "trajectory": sensors is not None,
              "ray_origins": frames is not None, "unmapped": ref.unmapped}
    return ProgressRun(result, ref, aligned, labels, reg, inputs, t)


def _trajectory(trajectory: Any, scan_path: Path | None) -> tuple[np.ndarray | None, np.ndarray | None]:
    """Sensor positions and, from an ``.npz`` with ``t``, their times (for :func:`point_frames`)."""
    if trajectory is None:
        return None, None
    if isinstance(trajectory, str) and trajectory == "auto":
        if scan_path is None:
            return None, None
        side = scan_path.with_name(scan_path.name.split(".")[0] + ".poses.npz")
        return (load_trajectory(side), trajectory_times(side)) if side.is_file() else (None, None)
    if isinstance(trajectory, (str, Path)):
        return load_trajectory(trajectory), trajectory_times(trajectory)
    arr = np.asarray(trajectory, np.float64)
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise ParameterError(f"trajectory must be an (m, 3) array of sensor positions, got shape {arr.shape}")
    return arr, None
