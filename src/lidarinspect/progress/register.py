"""Registration of a scan to its design: FPFH + RANSAC global alignment, then point-to-plane ICP.

:func:`register` returns the rigid transform that maps scan coordinates into design
coordinates, with Open3D's fitness (share of scan points with a design point within the
final ICP distance) and inlier RMSE. The coarse step runs ``tries`` RANSAC searches with
different seeds and keeps the one whose refined fitness is best, so a near-symmetric
building does not settle on a mirrored room. When the best fitness stays below
``min_fitness``, :class:`~lidarinspect.core.errors.RegistrationError` is raised — a wrong
transform is never returned silently.

Open3D (``pip install open3d-cpu``) is imported lazily.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from ..core.errors import MissingDependency, ParameterError, RegistrationError
from ._coarse import manhattan_candidates

__all__ = ["Registration", "register", "rigid_transform", "transform_error", "structure_mask", "STRUCTURE"]

# what a site does not move: the last ICP level matches these (see register's fine_design)
STRUCTURE = ("ceiling", "floor", "wall", "beam", "column")


@dataclass
class Registration:
    """The result of :func:`register`. ``transform`` (4, 4) maps scan → design coordinates."""

    transform: np.ndarray
    fitness: float
    inlier_rmse: float
    coarse_fitness: float
    method: str = "fpfh-ransac+icp-point-to-plane"
    candidates: list[dict[str, float]] = field(default_factory=list)
    seconds: float = 0.0

    def apply(self, xyz: np.ndarray) -> np.ndarray:
        """Shapes: xyz (n, 3) → (n, 3)."""
        return np.asarray(xyz, np.float64) @ self.transform[:3, :3].T + self.transform[:3, 3]

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["transform"] = [[round(float(v), 9) for v in row] for row in self.transform]
        rot, shift = transform_error(self.transform, np.eye(4))
        d["rotation_deg"], d["translation_m"] = rot, shift
        return d


def rigid_transform(yaw_deg: float = 0.0, translation: Any = (0.0, 0.0, 0.0), roll_deg: float = 0.0,
                    pitch_deg: float = 0.0) -> np.ndarray:
    """A (4, 4) rigid transform: rotation R = Rz(yaw) Ry(pitch) Rx(roll), then ``translation``."""
    r, p, y = np.radians([roll_deg, pitch_deg, yaw_deg])
    rx = np.array([[1, 0, 0], [0, np.cos(r), -np.sin(r)], [0, np.sin(r), np.cos(r)]])
    ry = np.array([[np.cos(p), 0, np.sin(p)], [0, 1, 0], [-np.sin(p), 0, np.cos(p)]])
    rz = np.array([[np.cos(y), -np.sin(y), 0], [np.sin(y), np.cos(y), 0], [0, 0, 1]])
    t = np.eye(4)
    t[:3, :3] = rz @ ry @ rx
    t[:3, 3] = np.asarray(translation, np.float64).reshape(3)
    return t


def transform_error(estimate: np.ndarray, truth: np.ndarray) -> tuple[float, float]:
    """(rotation angle in degrees, translation distance in metres) between two (4, 4) transforms."""
    d = np.linalg.inv(truth) @ estimate
    cos = np.clip((np.trace(d[:3, :3]) - 1) / 2, -1.0, 1.0)
    return float(np.degrees(np.arccos(cos))), float(np.linalg.norm(d[:3, 3]))


def _o3d() -> Any:
    try:
        import open3d as o3d
    except ImportError:
        raise MissingDependency("open3d-cpu", "progress", "registering a scan to its design") from None
    o3d.utility.set_verbosity_level(o3d.utility.VerbosityLevel.Error)  # no RANSAC chatter on stdout
    return o3d


def _facing(p: np.ndarray, n: np.ndarray, sensors: np.ndarray) -> np.ndarray:
    """Indices of the points whose normal points towards their nearest sensor."""
    from scipy.spatial import cKDTree

    _, j = cKDTree(sensors).query(p)
    return np.flatnonzero(np.einsum("ij,ij->i", sensors[j] - p, n) > 0)


def _cloud(o3d: Any, xyz: np.ndarray, voxel: float, normal_radius: float | None, normals: np.ndarray | None = None) -> Any:
    pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(xyz))
    if normals is not None:  # signed face normals, averaged per voxel
        pc.normals = o3d.utility.Vector3dVector(normals)
        pc = pc.voxel_down_sample(voxel)
        pc.normalize_normals()
        return pc
    pc = pc.voxel_down_sample(voxel)
    if normal_radius is not None:  # point-to-plane ICP needs the target's normals only
        pc.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=normal_radius, max_nn=30))
    return pc


def register(
    scan_xyz: np.ndarray, design_xyz: np.ndarray, *, voxel: float = 0.1, fine_voxel: float = 0.03,
    min_fitness: float = 0.5, tries: int = 2, seed: int = 0, init: np.ndarray | None = None,
    manhattan: bool = True, ambiguity: float = 0.005, design_normals: np.ndarray | None = None,
    sensors: np.ndarray | None = None, fine_design: np.ndarray | None = None,
) -> Registration:
    """Align ``scan_xyz`` to ``design_xyz`` (both absolute metres).

    ``voxel``: the coarse step's voxel (FPFH radius 5 voxels, RANSAC distance 1.5 voxels);
    ``fine_voxel``: the last ICP level's voxel (its correspondence distance is 2.5 of them).
    Every RANSAC start is refined at max(fine_voxel, voxel / 2) and scored there; the best goes on to
    ``fine_voxel``, with any other pose scoring within ``ambiguity`` of it (a near-square room turned
    by 180° fits a coarse level almost as well), and the fine level's fitness decides between them.
    ``init`` (4, 4): a rough pose instead of the global search (skips FPFH / RANSAC).
    ``manhattan``: also try the gravity-aligned wall-direction poses of :mod:`._coarse`
    (z up, as a ground robot's map is). ``ambiguity``: when a pose more than 1° / 0.2 m away
    from the best fits within this much fitness of it at the fine level too, the scan matches
    the design in several ways (a symmetric shell) and RegistrationError asks for a rough
    initial pose.
    ``design_normals`` (the reference's outward face normals) with ``sensors`` (the survey's
    sensor positions, scan coordinates): ICP then only matches design points whose face looks
    towards the nearest sensor under the candidate pose — the inside face of a wall, not its
    outside face one wall thickness away, which would fit the scan just as well.
    ``fine_design`` (m,) bool: the design points the last ICP level matches (e.g. the structure:
    walls, floors, columns — not furniture, which may be missing or moved and then pulls a small
    building's fit off by tenths of a degree); the global search and the candidates' scores use
    every design point (furniture breaks a symmetric shell's ambiguity).

    Shapes:
        scan_xyz: (n, 3) float; design_xyz: (m, 3) float
    """
    import time

    t0 = time.perf_counter()
    scan_xyz = _check(scan_xyz, "scan_xyz")
    design_xyz = _check(design_xyz, "design_xyz")
    if not (0 < fine_voxel <= voxel):
        raise ParameterError(f"need 0 < fine_voxel <= voxel, got fine_voxel={fine_voxel}, voxel={voxel}")
    o3d = _o3d()
    reg = o3d.pipelines.registration
    centre = design_xyz.mean(0)  # work near the origin: no float cancellation in big survey coordinates
    src_c = _cloud(o3d, scan_xyz - centre, voxel, 2 * voxel)
    nrm = None if design_normals is None else _check(design_normals, "design_normals")
    if nrm is not None and len(nrm) != len(design_xyz):
        raise ParameterError(f"design_normals has {len(nrm)} rows for {len(design_xyz)} design points")
    dst_c = _cloud(o3d, design_xyz - centre, voxel, 2 * voxel, nrm)
    mid = max(fine_voxel, voxel / 2)
    pyramid = {v: (_cloud(o3d, scan_xyz - centre, v, None), _cloud(o3d, design_xyz - centre, v, 3 * v, nrm))
               for v in sorted({mid, fine_voxel}, reverse=True)}
    final = pyramid[fine_voxel]
    if fine_design is not None:
        keep = np.asarray(fine_design, bool).reshape(-1)
        if len(keep) != len(design_xyz) or keep.sum() < 10:
            raise ParameterError(f"fine_design must be {len(design_xyz)} booleans selecting >= 10 design points")
        final = (final[0], _cloud(o3d, design_xyz[keep] - centre, fine_voxel, 3 * fine_voxel,
                                  None if nrm is None else nrm[keep]))
    sen = None if sensors is None or nrm is None else _check(sensors, "sensors", 1) - centre
    shift = np.eye(4)
    shift[:3, 3] = centre
    starts: list[tuple[np.ndarray, float]] = []
    if init is not None:
        t_init = np.asarray(init, np.float64).reshape(4, 4)
        starts.append((np.linalg.inv(shift) @ t_init @ shift, float("nan")))
    else:
        param = o3d.geometry.KDTreeSearchParamHybrid(radius=5 * voxel, max_nn=100)
        f_src = reg.compute_fpfh_feature(src_c, param)
        f_dst = reg.compute_fpfh_feature(dst_c, param)
        checkers = [reg.CorrespondenceCheckerBasedOnEdgeLength(0.9), reg.CorrespondenceCheckerBasedOnDistance(1.5 * voxel)]
        for k in range(max(1, int(tries))):
            o3d.utility.random.seed(int(seed) * 1000 + k)
            res = reg.registration_ransac_based_on_feature_matching(
                src_c, dst_c, f_src, f_dst, True, 1.5 * voxel, reg.TransformationEstimationPointToPoint(False), 3,
                checkers, reg.RANSACConvergenceCriteria(100000, 0.999))
            starts.append((np.asarray(res.transformation), float(res.fitness)))
        if manhattan:
            for t_m in manhattan_candidates(np.asarray(src_c.points), np.asarray(src_c.normals),
                                            np.asarray(dst_c.points), np.asarray(dst_c.normals), voxel):
                starts.append((t_m, float("nan")))

    def icp(t: np.ndarray, v: float, dist: float, last: bool = False) -> tuple[np.ndarray, float, float]:
        s, d = final if last else pyramid[v]
        if sen is not None:
            d = d.select_by_index(_facing(np.asarray(d.points), np.asarray(d.normals), sen @ t[:3, :3].T + t[:3, 3]))
        res = reg.registration_icp(s, d, dist, t, reg.TransformationEstimationPointToPlane(),
                                   reg.ICPConvergenceCriteria(max_iteration=60))
        return np.asarray(res.transformation), float(res.fitness), float(res.inlier_rmse)

    best: tuple[float, float, np.ndarray, float] | None = None
    candidates: list[dict[str, float]] = []
    refined: list[tuple[np.ndarray, float]] = []
    for t_start, coarse in starts:  # refine every start at the coarse levels, keep the best
        t, _, _ = icp(t_start, mid, 1.5 * voxel)
        t, fit, rmse = icp(t, mid, 3 * mid)
        candidates.append({"coarse_fitness": coarse, "fitness": fit, "inlier_rmse": rmse})
        refined.append((t, coarse))
        if best is None or fit > best[0] + 1e-9 or (abs(fit - best[0]) <= 1e-9 and rmse < best[1]):
            best = (fit, rmse, t, coarse)

    def finish(t: np.ndarray) -> tuple[np.ndarray, float, float]:
        t, fit, rmse = icp(t, fine_voxel, 2.5 * fine_voxel, last=True)
        if fine_design is not None:  # the fitness stays measured against every (facing) design point
            s_f, d_f = pyramid[fine_voxel]
            if sen is not None:
                d_f = d_f.select_by_index(_facing(np.asarray(d_f.points), np.asarray(d_f.normals), sen @ t[:3, :3].T + t[:3, 3]))
            ev = reg.evaluate_registration(s_f, d_f, 2.5 * fine_voxel, t)
            fit, rmse = float(ev.fitness), float(ev.inlier_rmse)
        return t, fit, rmse

    def apart(a: np.ndarray, b: np.ndarray) -> bool:
        return bool(np.max(np.array(transform_error(a, b)) / [1.0, 0.2]) > 1)

    rivals = [t_c for c, (t_c, _) in zip(candidates, refined, strict=True)
              if c["fitness"] >= best[0] - ambiguity and apart(t_c, best[2])]
    finals = [finish(t_c) for t_c in [best[2], *rivals]]  # near ties at the coarse levels: the fine level decides
    top = max(range(len(finals)), key=lambda i: (finals[i][1], -finals[i][2]))
    tied = [f for f in finals if f[1] >= finals[top][1] - ambiguity and apart(f[0], finals[top][0])]
    if tied and init is None:
        raise RegistrationError(
            f"registration is ambiguous: {len(tied) + 1} different poses fit the design equally well (fitness "
            f"{finals[top][1]:.3f} vs {max(f[1] for f in tied):.3f}); the built part looks symmetric. Give a rough "
            "initial pose (--init x,y,z,yaw_deg) or use --no-register if the scan is in design coordinates")
    t, fit, rmse = finals[top]
    best = (fit, rmse, t, best[3])
    fit, rmse, t, coarse = best
    if not fit >= min_fitness:
        raise RegistrationError(
            f"registration did not converge: best fitness {fit:.3f} < {min_fitness} (share of scan points within "
            f"{2.5 * fine_voxel:.3f} m of the design after ICP). Check that scan and design show the same building "
            "and units, try a larger voxel, pass a rough initial pose, or use --no-register if the scan is "
            "already in design coordinates")
    full = shift @ t @ np.linalg.inv(shift)
    return Registration(full, fit, rmse, coarse, candidates=candidates, seconds=time.perf_counter() - t0)


def structure_mask(labels: Any) -> np.ndarray | None:
    """Design points of the :data:`STRUCTURE` classes (S3DIS labels), or None when fewer than 1,000
    of them (a design without structure: match everything).

    Shapes:
        labels: (m,) int → (m,) bool
    """
    from ..core.schema import S3DIS

    ids = [S3DIS.id_of(n) for n in STRUCTURE]
    keep = np.isin(np.asarray(labels).reshape(-1), ids)
    return keep if keep.sum() >= 1000 else None


def _check(xyz: Any, name: str, min_rows: int = 10) -> np.ndarray:
    a = np.asarray(xyz, np.float64)
    if a.ndim != 2 or a.shape[1] != 3 or len(a) < min_rows or not np.all(np.isfinite(a)):
        raise ParameterError(f"{name} must be an (n, 3) finite array with n >= {min_rows}, got shape {a.shape}")
    return a
