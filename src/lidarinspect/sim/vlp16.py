"""A ray-cast Velodyne VLP-16 ("Puck") on a ground robot.

Sensor model, after the Velodyne data sheet (Puck VLP-16, 63-9229 Rev F: 16 channels,
100 m range, "range accuracy up to ±3 cm (typical)", vertical field of view +15° to
-15°, 0.1°–0.4° azimuth resolution at 5–20 Hz) and the VLP-16 User Manual (63-9243
Rev D, Table 9-1: laser ids 0–15 fire in the order -15°, 1°, -13°, 3°, … 13°, -1°,
15°; one firing sequence takes 55.296 µs, lasers fire 2.304 µs apart):

* 16 rings at -15°…+15°, 2° apart. ``ring`` numbers them bottom-up (ring 0 = -15°), as the
  ROS ``velodyne_pointcloud`` driver does; the firing order sets each point's time offset.
* One revolution per scan, ``360 / azimuth_step_deg`` firing columns, clockwise seen from
  above (azimuth decreasing in the sensor's x-forward / y-left / z-up frame), starting
  straight ahead. The data sheet ties the step to the rate (0.2° at 10 Hz); here both are
  free within 0.1–0.4° and 5–20 Hz.
* Range noise: Gaussian with ``range_sigma`` = 0.015 m (the ±3 cm typical accuracy read as
  ±2σ). Returns nearer than ``min_range`` (0.9 m: the VLP-16 returns nothing closer, see
  ros-drivers/velodyne issue #60) or, after noise, beyond ``max_range`` are dropped, and each
  return is lost with probability ``dropout``.
* ``intensity``: calibrated reflectivity as the sensor reports it for diffuse targets
  (0–100): 100 · class reflectivity · cos(incidence), rounded, with 2 % noise.
* Motion during one revolution is ignored (each scan is cast from one pose, i.e. ideally
  de-skewed); beams start at the sensor origin (the manual's ≤ 11 mm vertical offsets are
  left out), so every return lies exactly on its ring's elevation cone.

Robot poses are (x, y, yaw) of the base on the floor (z = 0); the sensor sits at
``mount_xyz`` on the base, tilted by ``mount_rpy_deg`` (roll, pitch, yaw).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from ..core.errors import ParameterError
from ..core.pointcloud import PointCloud
from .mesh import LabelledMesh
from .raycast import Raycaster

__all__ = ["VLP16", "LASER_ELEVATIONS_DEG", "REFLECTIVITY", "rotation_rpy", "pose_matrices", "to_world"]

#: Elevation of laser id 0..15 (firing order), degrees; VLP-16 User Manual Table 9-1.
LASER_ELEVATIONS_DEG = (-15, 1, -13, 3, -11, 5, -9, 7, -7, 9, -5, 11, -3, 13, -1, 15)
_FIRING_US = 2.304  # µs between two lasers of one firing sequence
_BATCH_RAYS = 2_000_000

#: Diffuse reflectivity per S3DIS class (ceiling … clutter); others 0.5.
REFLECTIVITY = np.full(256, 0.5)
REFLECTIVITY[:13] = [0.80, 0.35, 0.65, 0.45, 0.45, 0.15, 0.50, 0.40, 0.30, 0.25, 0.45, 0.85, 0.55]


def rotation_rpy(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """3×3 rotation R = Rz(yaw) · Ry(pitch) · Rx(roll), angles in radians."""
    cr, sr, cp, sp, cy, sy = np.cos(roll), np.sin(roll), np.cos(pitch), np.sin(pitch), np.cos(yaw), np.sin(yaw)
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return rz @ ry @ rx


def pose_matrices(poses: np.ndarray) -> np.ndarray:
    """(S, 4, 4) base-to-world transforms of planar poses (S, 3) = (x, y, yaw)."""
    p = np.asarray(poses, np.float64).reshape(-1, 3)
    c, s = np.cos(p[:, 2]), np.sin(p[:, 2])
    m = np.zeros((len(p), 4, 4))
    m[:, 0, 0], m[:, 0, 1], m[:, 1, 0], m[:, 1, 1] = c, -s, s, c
    m[:, 2, 2] = m[:, 3, 3] = 1.0
    m[:, 0, 3], m[:, 1, 3] = p[:, 0], p[:, 1]
    return m


@dataclass(frozen=True)
class VLP16:
    """Velodyne VLP-16 parameters and its vectorised ray-cast :meth:`scan` (see the module doc)."""

    azimuth_step_deg: float = 0.2
    rate_hz: float = 10.0
    max_range: float = 100.0
    min_range: float = 0.9
    range_sigma: float = 0.015
    dropout: float = 0.0
    mount_xyz: tuple[float, float, float] = (0.0, 0.0, 0.8)  # Summit-XL deck (~0.6 m) + a short mast
    mount_rpy_deg: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        if not 0.1 <= self.azimuth_step_deg <= 0.4:
            raise ParameterError(f"azimuth_step_deg must lie in 0.1..0.4 (VLP-16 data sheet), got {self.azimuth_step_deg}")
        if not 5.0 <= self.rate_hz <= 20.0:
            raise ParameterError(f"rate_hz must lie in 5..20 Hz (VLP-16 data sheet), got {self.rate_hz}")
        if not 0.0 <= self.min_range < self.max_range <= 1000.0:
            raise ParameterError(f"need 0 <= min_range < max_range <= 1000 m, got {self.min_range}, {self.max_range}")
        if self.range_sigma < 0 or not 0.0 <= self.dropout < 1.0:
            raise ParameterError("range_sigma must be >= 0 and dropout in [0, 1)")
        if len(self.mount_xyz) != 3 or len(self.mount_rpy_deg) != 3:
            raise ParameterError("mount_xyz and mount_rpy_deg take three numbers each")

    # -- geometry ---------------------------------------------------------------------------
    @property
    def columns(self) -> int:
        """Firing columns per revolution."""
        return int(round(360.0 / self.azimuth_step_deg))

    @property
    def rays_per_scan(self) -> int:
        return 16 * self.columns

    @property
    def mount_height(self) -> float:
        """Height of the sensor origin above the floor, m."""
        return float(self.mount_xyz[2])

    @property
    def elevations_deg(self) -> np.ndarray:
        """Ring elevations bottom-up (ring 0 … 15): -15° … +15°, 2° apart."""
        return np.sort(np.asarray(LASER_ELEVATIONS_DEG, np.float64))

    def sensor_to_base(self) -> np.ndarray:
        """4×4 transform from the sensor frame to the robot base frame."""
        m = np.eye(4)
        m[:3, :3] = rotation_rpy(*np.radians(self.mount_rpy_deg))
        m[:3, 3] = self.mount_xyz
        return m

    def rays(self) -> dict[str, np.ndarray]:
        """Unit directions (N, 3) in the sensor frame with ring (N,), laser id and time offset (s) of each ray."""
        n = self.columns
        laser = np.tile(np.arange(16), n)
        col = np.repeat(np.arange(n), 16)
        el = np.radians(np.asarray(LASER_ELEVATIONS_DEG, np.float64))[laser]
        az = -np.radians(self.azimuth_step_deg) * col
        dirs = np.stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)], axis=1)
        ring = ((np.asarray(LASER_ELEVATIONS_DEG)[laser] + 15) // 2).astype(np.uint16)
        dt = col / (n * self.rate_hz) + laser * _FIRING_US * 1e-6
        return {"dirs": dirs, "ring": ring, "laser": laser, "dt": dt}

    def world_rays(self, poses: Any) -> tuple[np.ndarray, np.ndarray]:
        """Origins and unit directions, building frame, of every ray of one revolution per robot
        pose, in :meth:`scan`'s order (pose-major, then :meth:`rays`).

        Shapes:
            poses: (S, 3) = (x, y, yaw) → origins, directions: (S · rays_per_scan, 3)
        """
        world = pose_matrices(np.asarray(poses, np.float64).reshape(-1, 3)) @ self.sensor_to_base()
        return _world_rays(world, self.rays()["dirs"])

    # -- scanning ---------------------------------------------------------------------------
    def scan(
        self,
        mesh: LabelledMesh | Raycaster | Any,
        poses: Any,
        *,
        times: Any = None,
        merge: bool = False,
        seed: int | np.random.Generator = 0,
        backend: str = "embree",
    ) -> list[PointCloud] | PointCloud:
        """Scan ``mesh`` (a LabelledMesh, Raycaster or BuildingScene) from robot ``poses`` (S, 3) = (x, y, yaw).

        One revolution per pose.
        ``times`` (S,): start time of each revolution (default ``k / rate_hz``). Returns one
        cloud per scan in the *sensor* frame (metadata: ``pose``, ``sensor_to_base``) or, with
        ``merge=True``, one cloud of all scans in the building frame at the true poses. Fields:
        ``ring`` (uint16), ``timestamp`` (s), ``intensity``, ``label`` (S3DIS class), ``element_id``
        (from the hit face) and ``scan`` (int32, index into ``poses``). All rays of up to
        ~2 M per batch are cast at once.
        """
        rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng([int(seed), 0x1F16])
        p = np.asarray(poses, np.float64).reshape(-1, 3)
        t0 = np.arange(len(p)) / self.rate_hz if times is None else np.asarray(times, np.float64).reshape(-1)
        if len(t0) != len(p) or not np.all(np.isfinite(p)):
            raise ParameterError(f"poses must be finite (S, 3) with S matching times; got {p.shape} and {len(t0)} times")
        if not isinstance(mesh, (Raycaster, LabelledMesh)):
            mesh = getattr(mesh, "mesh", mesh)  # a BuildingScene / BuildingDesign
        if not isinstance(mesh, (Raycaster, LabelledMesh)):
            raise ParameterError(f"scan needs a LabelledMesh, Raycaster or scene, got {type(mesh).__name__}")
        caster = mesh if isinstance(mesh, Raycaster) else Raycaster(mesh, backend)
        tri = caster.mesh.vertices[caster.mesh.faces]
        normals = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        normals /= np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-12)
        r = self.rays()
        mount = self.sensor_to_base()
        world = pose_matrices(p) @ mount  # (S, 4, 4) sensor -> building
        per = max(1, _BATCH_RAYS // len(r["dirs"]))
        out: list[PointCloud] = []
        for s0 in range(0, len(p), per):
            m = world[s0 : s0 + per]
            o, d = _world_rays(m, r["dirs"])
            hits = caster.cast(o, d)
            dist = hits.distance
            with np.errstate(invalid="ignore"):
                rng_m = dist + rng.normal(0.0, self.range_sigma, len(dist)) if self.range_sigma else dist.copy()
            keep = hits.hit & (dist >= self.min_range) & (rng_m >= self.min_range) & (rng_m <= self.max_range)
            if self.dropout:
                keep &= rng.random(len(dist)) >= self.dropout
            cosi = np.abs(np.einsum("ij,ij->i", normals[np.maximum(hits.face, 0)], d))
            refl = REFLECTIVITY[hits.label] * cosi * (1.0 + 0.02 * rng.standard_normal(len(dist)))
            inten = np.clip(np.round(100.0 * refl), 0, 100).astype(np.float32)
            for k in range(len(m)):
                sl = slice(k * len(r["dirs"]), (k + 1) * len(r["dirs"]))
                kk = keep[sl]
                sid = s0 + k
                xyz = r["dirs"][kk] * rng_m[sl][kk][:, None]
                fields = {
                    "ring": r["ring"][kk], "timestamp": t0[sid] + r["dt"][kk], "intensity": inten[sl][kk],
                    "label": hits.label[sl][kk], "element_id": hits.element[sl][kk],
                    "scan": np.full(int(kk.sum()), sid, np.int32),
                }
                meta = {"sensor": "VLP-16", "frame": "sensor", "scan": sid, "pose": p[sid].tolist(),
                        "time": float(t0[sid]), "sensor_to_base": mount.tolist()}
                out.append(PointCloud(xyz, fields=fields, schema="s3dis", metadata=meta))
        if not merge:
            return out
        return to_world(out, p, mount, self.to_dict())

    def to_dict(self) -> dict[str, Any]:
        return {"model": "VLP-16", **{k: (list(v) if isinstance(v, tuple) else v) for k, v in asdict(self).items()}}


def _world_rays(world: np.ndarray, dirs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rays of sensor frames ``world`` (S, 4, 4) with sensor-frame ``dirs`` (N, 3): (S·N, 3) each."""
    d = np.einsum("sij,nj->sni", world[:, :3, :3], dirs).reshape(-1, 3)
    return np.repeat(world[:, :3, 3], len(dirs), axis=0), d


def to_world(scans: list[PointCloud], poses: np.ndarray, mount: np.ndarray, sensor: dict | None = None) -> PointCloud:
    """Sensor-frame scans to one building-frame cloud with one pose (x, y, yaw) per scan."""
    p = np.asarray(poses, np.float64).reshape(-1, 3)
    if len(scans) != len(p):
        raise ParameterError(f"{len(scans)} scans but {len(p)} poses")
    if not scans:
        raise ParameterError("no scans to merge")
    world = pose_matrices(p) @ np.asarray(mount, np.float64)
    merged = PointCloud.concat([c.rebase(np.zeros(3)) for c in scans])
    xyz = np.empty_like(merged.xyz)
    start = 0
    for c, m in zip(scans, world, strict=True):
        n = len(c)
        xyz[start : start + n] = merged.xyz[start : start + n] @ m[:3, :3].T + m[:3, 3]
        start += n
    meta = {"sensor": sensor or {}, "frame": "building", "poses": p.tolist()}
    return PointCloud(xyz, fields=merged.fields, schema="s3dis", metadata=meta)
