"""One-call catenary survey: generate a scene, drive the SICK LMS511 along it, apply eq. 7, write files.

>>> survey = simulate_catenary_survey(300.0, seed=7)            # doctest: +SKIP
>>> write_catenary_survey(survey, "out", "line7")                # doctest: +SKIP
{'las': PosixPath('out/line7.las'), 'frames': ..., 'params': ...}

The cloud is exactly what the robot's software makes of the frames (seed 000 eq. 7,
:func:`lidarinspect.io.frames.frames_to_cloud`): ``x`` lateral (left +), ``y`` height
*above the sensor* (add ``meta["mount_height"]`` for height above rail), ``z`` the
odometry distance; fields ``label``, ``element_id``, ``frame``, ``intensity`` and
``timestamp``; schema ``catenary``. ``average=k`` applies the §4.2 frame averaging.

Seeds: the scene uses ``seed`` itself (so ``survey.scene`` equals
``generate_catenary(length_m, seed, params)``); the sensor noise and odometry use a
stream derived from ``seed``. One seed gives identical arrays; another seed differs.

Files (:func:`write_catenary_survey`, each written atomically): ``<name>.las`` (labels
in an extra-bytes ``label`` dimension + ASPRS classification, element ids, frame,
intensity, GPS time), ``<name>.frames.npz`` (the raw frames with per-beam labels and
element ids) and ``<name>.params.json`` (survey meta without the timings, sensor settings, every
generated parameter, per-support / per-span / per-dropper truth, element names). The
three are renamed into place together, after all of them have been written.
"""

from __future__ import annotations

import contextlib
import json
import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..core._atomic import atomic_path
from ..core.errors import ParameterError
from ..core.pointcloud import PointCloud
from ..core.schema import CATENARY
from ..io.frames import Frames, frames_to_cloud, write_frames
from .catenary import CatenaryParams, CatenaryScene, generate_catenary
from .sick_lms511 import SickLMS511, describe_odometry

__all__ = ["CatenarySurvey", "simulate_catenary_survey", "write_catenary_survey", "scan_seed_for"]


@dataclass
class CatenarySurvey:
    """A simulated survey: raw frames, the eq. 7 cloud, the scene (mesh + truth) and a meta dict."""

    frames: Frames
    cloud: PointCloud
    scene: CatenaryScene
    meta: dict[str, Any]

    def __repr__(self) -> str:
        return f"CatenarySurvey({self.meta['length_m']:g} m, seed={self.meta['seed']}, {self.frames!r}, points={len(self.cloud)})"


def scan_seed_for(seed: int) -> int:
    """The sensor / odometry seed a survey derives from its ``seed``."""
    return int(np.random.SeedSequence([int(seed), 0x5C4]).generate_state(1)[0])


def simulate_catenary_survey(
    length_m: float,
    seed: int,
    speed_mps: float = 1.0,
    params: CatenaryParams | None = None,
    sensor: SickLMS511 | None = None,
    average: int = 0,
    *,
    odometry_noise: Any = None,
) -> CatenarySurvey:
    """Generate ``length_m`` of catenary from ``seed`` and survey it at ``speed_mps``.

    Args:
        length_m: line length (m); the robot scans chainage 0 .. length_m.
        seed: non-negative integer.
        speed_mps: robot speed (m/s); at 25 Hz, 1 m/s gives a frame every 4 cm.
        params: scene parameters (``None`` fields drawn per seed).
        sensor: a :class:`SickLMS511` (default: 25 Hz, 0.1667°, 90°, mounted 0.8 m up).
        average: frame averaging of eq. 7 (0 = off, 1 = previous/next frame, §4.2).
        odometry_noise: see :class:`~lidarinspect.sim.sick_lms511.OdometryNoise`
            (``None`` default noise, ``0`` exact travel).
    """
    if isinstance(average, bool) or not isinstance(average, (int, np.integer)) or average < 0:
        raise ParameterError(f"average must be a whole number of frames >= 0 (0 = off), got {average!r}")
    if sensor is None:
        sensor = SickLMS511()
    if not isinstance(sensor, SickLMS511):
        raise ParameterError(f"sensor must be a SickLMS511, got {type(sensor).__name__}")
    t0 = time.perf_counter()
    scene = generate_catenary(length_m, seed, params)
    t1 = time.perf_counter()
    frames = sensor.scan(scene.mesh, scene.track, speed_mps, scan_seed_for(seed), odometry_noise)
    t2 = time.perf_counter()
    cloud = frames_to_cloud(frames, average, keep_polar=False)
    t3 = time.perf_counter()
    per_frame = np.isfinite(frames.ranges).sum(axis=1)
    labels = cloud.fields["label"]
    counts = np.bincount(labels, minlength=256)
    class_counts = {name: int(counts[i]) for i, name in enumerate(CATENARY.names)}
    class_counts["unlabelled"] = int(counts[255])
    meta: dict[str, Any] = {
        "generator": "lidarinspect.sim catenary survey",
        "seed": int(seed),
        "scan_seed": scan_seed_for(seed),
        "length_m": float(scene.length),
        "speed_mps": float(speed_mps),
        "average": int(average),
        "mount_height": sensor.mount_height,
        "coordinates": "eq. 7: x lateral (left +), y above the sensor (add mount_height for height above rail), "
        "z odometry distance",
        "sensor": sensor.to_dict(),
        "odometry_noise": describe_odometry(odometry_noise),
        "frames": frames.n_frames,
        "beams": frames.n_beams,
        "points": len(cloud),
        "points_per_frame_max": int(per_frame.max()) if per_frame.size else 0,
        "points_per_frame_mean": float(per_frame.mean()) if per_frame.size else 0.0,
        "class_counts": class_counts,
        "faces": len(scene.mesh),
        "seconds": {"generate": t1 - t0, "scan": t2 - t1, "eq7": t3 - t2, "total": t3 - t0},
    }
    cloud.metadata["simulation"] = {
        k: meta[k] for k in ("generator", "seed", "length_m", "speed_mps", "mount_height")
    }
    return CatenarySurvey(frames, cloud, scene, meta)


def _jsonable(value: Any) -> Any:
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, Path):
        return os.fspath(value)
    raise TypeError(f"not JSON-able: {type(value).__name__}")


def write_catenary_survey(
    survey: CatenarySurvey, folder: str | os.PathLike[str], name: str
) -> dict[str, Path]:
    """Write ``<name>.las``, ``<name>.frames.npz`` and ``<name>.params.json`` into ``folder`` (created if missing).

    Returns the three paths by kind (``"las"``, ``"frames"``, ``"params"``).
    """
    from .. import io as lio

    if not isinstance(survey, CatenarySurvey):
        raise ParameterError(f"survey must be a CatenarySurvey, got {type(survey).__name__}")
    if not isinstance(name, str) or not name or name in (".", "..") or any(c in name for c in "/\\\0"):
        raise ParameterError(f"name must be a plain file name without folders, got {name!r}")
    out = Path(folder)
    out.mkdir(parents=True, exist_ok=True)
    paths = {
        "las": out / f"{name}.las",
        "frames": out / f"{name}.frames.npz",
        "params": out / f"{name}.params.json",
    }
    meta = {
        k: v for k, v in survey.meta.items() if k != "seconds"
    }  # timings would make files differ run to run
    doc = {
        "format": "lidarinspect catenary survey",
        "version": 1,
        "files": {k: p.name for k, p in paths.items()},
        "meta": meta,
        "scene": survey.scene.to_dict(),
    }
    text = json.dumps(doc, indent=1, default=_jsonable)
    # all three go to temporary files first and are renamed only when every one is written
    with contextlib.ExitStack() as stack:
        tmp = {k: stack.enter_context(atomic_path(p)) for k, p in paths.items()}
        lio.write(survey.cloud, tmp["las"], format="las")
        write_frames(survey.frames, tmp["frames"], layout="npz")
        tmp["params"].write_text(text, encoding="utf-8")
    return paths
