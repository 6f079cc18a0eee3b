"""Which design surfaces the robot could have seen: field of view, range, line of sight, and rays.

A design point that has no scan point near it is only evidence of absence if the scanner
looked there. :func:`observable` decides that per point from the sensor positions of the
survey (:func:`load_trajectory`): some position within ``max_range`` sees the point inside
the vertical field of view (VLP-16: ±15°), and the straight line between them crosses no
occupied voxel of the *scan* (what was built and seen blocks the view; what is missing does
not). Given the design's outward normals, only positions in front of a surface count (the
outer face of a corner column, in line of sight through a missing window, faces away from
every position inside: no ray can land on it). The occupancy grid is dilated by one voxel
so the gaps between far laser rings do not let rays leak through walls; the first ``skip``
metres next to the point are not tested (its own surface).

The dilation makes that test cautious: a surface just behind or beside a built one (a chair
behind a chair, furniture against a wall, the floor under a seat) stays "not observable".
Where each scan point's sensor position is known (:func:`point_frames`: a ``scan`` / ``frame``
index field, or timestamps against the trajectory's times), :func:`seen_through` adds the
direct evidence the laser gives: a ray that crossed a design surface's plane close to a point
and hit something well behind it looked through that point.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from ..core.errors import ParameterError, ReadError

__all__ = ["load_trajectory", "trajectory_times", "point_frames", "observable", "seen_through"]


def load_trajectory(path: Any, origin: Any = None) -> np.ndarray:
    """Sensor positions (m, 3), absolute, from a trajectory file.

    * ``.npz`` as the simulator writes (``<scan>.poses.npz``): base poses ``true`` or
      ``odometry`` (m, 3) = x, y, yaw, ``sensor_to_base`` (4, 4) and ``origin`` (3,); or a
      ``positions`` (m, 3) array;
    * ``.npy`` / ``.csv`` / ``.txt``: an (m, 3) array of sensor x, y, z (extra columns ignored).
    """
    p = Path(path)
    if not p.is_file():
        raise ReadError("no such trajectory file; check the path", p)
    try:
        if p.suffix.lower() == ".npz":
            with np.load(p, allow_pickle=False) as z:
                if "positions" in z.files:
                    pos = np.asarray(z["positions"], np.float64)[:, :3]
                else:
                    key = "true" if "true" in z.files else "odometry"
                    if key not in z.files:
                        raise ReadError("holds neither 'positions' nor base poses 'true' / 'odometry'", p)
                    pose = np.asarray(z[key], np.float64)
                    s2b = np.asarray(z["sensor_to_base"], np.float64) if "sensor_to_base" in z.files else np.eye(4)
                    c, s = np.cos(pose[:, 2]), np.sin(pose[:, 2])
                    lx, ly, lz = s2b[:3, 3]
                    pos = np.stack([pose[:, 0] + c * lx - s * ly, pose[:, 1] + s * lx + c * ly,
                                    np.full(len(pose), lz)], axis=1)
                    if "origin" in z.files:
                        pos = pos + np.asarray(z["origin"], np.float64).reshape(3)
        elif p.suffix.lower() == ".npy":
            pos = np.asarray(np.load(p, allow_pickle=False), np.float64)
        else:
            pos = np.loadtxt(p, delimiter="," if p.suffix.lower() == ".csv" else None, ndmin=2)
    except (OSError, ValueError, KeyError, IndexError) as exc:
        raise ReadError(f"cannot read the trajectory: {exc}", p) from None
    if origin is not None:
        pos = pos + np.asarray(origin, np.float64).reshape(3)
    if pos.ndim != 2 or pos.shape[1] < 3 or not len(pos) or not np.all(np.isfinite(pos[:, :3])):
        raise ReadError(f"a trajectory needs rows of finite x, y, z; got shape {pos.shape}", p)
    return np.ascontiguousarray(pos[:, :3])


def trajectory_times(path: Any) -> np.ndarray | None:
    """The time of each row of :func:`load_trajectory` (an ``.npz`` array ``t``), or None."""
    p = Path(path)
    if p.suffix.lower() != ".npz" or not p.is_file():
        return None
    try:
        with np.load(p, allow_pickle=False) as z:
            return np.asarray(z["t"], np.float64).reshape(-1) if "t" in z.files else None
    except (OSError, ValueError) as exc:
        raise ReadError(f"cannot read the trajectory: {exc}", p) from None


def point_frames(fields: dict[str, Any], n_sensors: int, times: np.ndarray | None = None) -> np.ndarray | None:
    """The trajectory row each scan point was measured from, or None when that is not known.

    From an integer field ``scan`` or ``frame`` that indexes the trajectory (every value in
    [0, ``n_sensors``)), else from a ``timestamp`` / ``gps_time`` field and the trajectory's
    ``times`` (the last row at or before each point's time; points before the first row: -1).
    """
    for name in ("scan", "frame"):
        v = fields.get(name)
        if v is not None and np.issubdtype(np.asarray(v).dtype, np.integer) and len(v):
            v = np.asarray(v, np.int64)
            if v.min() >= 0 and v.max() < n_sensors:
                return v
    if times is None or len(times) != n_sensors or n_sensors < 1:
        return None
    for name in ("timestamp", "gps_time"):
        v = fields.get(name)
        if v is not None and len(v):
            t = np.asarray(v, np.float64).reshape(-1)
            if not np.all(np.diff(times) >= 0) or not np.all(np.isfinite(t)):
                return None
            return np.searchsorted(times, t, side="right").astype(np.int64) - 1
    return None


def _grid(occupied: np.ndarray, lo: np.ndarray, hi: np.ndarray, voxel: float, dilate: bool) -> np.ndarray:
    from scipy.ndimage import binary_dilation

    shape = np.ceil((hi - lo) / voxel).astype(np.int64) + 1
    if np.prod(shape) > 4e8:
        raise ParameterError(f"the occupancy grid would have {int(np.prod(shape)):,} voxels; raise the voxel size")
    grid = np.zeros(shape, bool)
    k = np.floor((occupied - lo) / voxel).astype(np.int64)
    k = k[np.all((k >= 0) & (k < shape), axis=1)]
    grid[k[:, 0], k[:, 1], k[:, 2]] = True
    return binary_dilation(grid, np.ones((3, 3, 3), bool)) if dilate else grid


def observable(
    points: np.ndarray, sensors: np.ndarray, occupied: np.ndarray, *, fov_deg: tuple[float, float] = (-15.0, 15.0),
    max_range: float = 100.0, voxel: float = 0.1, skip: float = 0.3, per_point: int = 16, chunk: int = 2048,
    dilate: bool = True, normals: np.ndarray | None = None,
) -> np.ndarray:
    """Whether each point is seen from some sensor position (see the module doc).

    ``per_point``: the nearest sensor positions with the point in their field of view that
    are tested for line of sight. ``normals``: the points' outward surface normals; a
    position counts only in front of the surface (a wall's outer face is not seen from
    inside the building, however clear the line through a window); a zero row: from both sides.

    Shapes:
        points: (n, 3) float; sensors: (m, 3) float; occupied: (k, 3) float (scan points)
        return: (n,) bool
    """
    pts = np.asarray(points, np.float64).reshape(-1, 3)
    sen = np.asarray(sensors, np.float64).reshape(-1, 3)
    occ = np.asarray(occupied, np.float64).reshape(-1, 3)
    nrm = None if normals is None else np.asarray(normals, np.float64).reshape(-1, 3)
    if nrm is not None and len(nrm) != len(pts):
        raise ParameterError(f"normals has {len(nrm)} rows for {len(pts)} points")
    if not len(pts):
        return np.zeros(0, bool)
    if not len(sen):
        raise ParameterError("observable() needs at least one sensor position")
    lo = np.minimum.reduce([pts.min(0), sen.min(0), occ.min(0) if len(occ) else pts.min(0)]) - 2 * voxel
    hi = np.maximum.reduce([pts.max(0), sen.max(0), occ.max(0) if len(occ) else pts.max(0)]) + 2 * voxel
    grid = _grid(occ, lo, hi, voxel, dilate)
    lo_t, hi_t = np.tan(np.radians(fov_deg[0])), np.tan(np.radians(fov_deg[1]))
    out = np.zeros(len(pts), bool)
    for a in range(0, len(pts), chunk):
        p = pts[a : a + chunk]
        d = p[:, None, :] - sen[None, :, :]  # sensor → point
        horiz = np.hypot(d[..., 0], d[..., 1])
        dist = np.linalg.norm(d, axis=2)
        slope = d[..., 2] / np.maximum(horiz, 1e-9)
        ok = (slope >= lo_t) & (slope <= hi_t) & (dist <= max_range) & (dist > skip)
        if nrm is not None:  # the sensor in front of the surface: (sensor - point) . normal > 0
            n = nrm[a : a + chunk]
            ok &= (np.einsum("nmc,nc->nm", d, n) < 0) | ~n.any(axis=1)[:, None]
        cost = np.where(ok, dist, np.inf)
        k = min(per_point, len(sen))
        pick = np.argsort(cost, axis=1)[:, :k]  # nearest sensors that have the point in view first
        seen = np.zeros(len(p), bool)
        for r0 in range(0, k, 4):  # rounds of 4 sensors; points already seen drop out
            todo = np.flatnonzero(~seen)
            rows = np.repeat(todo, min(4, k - r0))
            cols = pick[todo, r0 : r0 + 4].reshape(-1)
            valid = np.isfinite(cost[rows, cols])
            rows, cols = rows[valid], cols[valid]
            if not len(rows):
                break
            free = _free(p[rows], -d[rows, cols], dist[rows, cols], grid, lo, voxel, skip)
            np.logical_or.at(seen, rows, free)
        out[a : a + chunk] = seen
    return out


def _free(p: np.ndarray, v: np.ndarray, length: np.ndarray, grid: np.ndarray, lo: np.ndarray, voxel: float,
          skip: float) -> np.ndarray:
    """Whether each segment p → p + v (length ``length``) crosses no occupied voxel after ``skip`` metres."""
    u = v / length[:, None]
    step = voxel
    n_steps = int(np.ceil((length.max() - skip) / step))
    free = np.ones(len(p), bool)
    top = np.array(grid.shape) - 1
    for s0 in range(0, n_steps, 32):  # march in slabs of 32 steps to bound memory
        live = np.flatnonzero(free & (length - step > skip + step * s0))
        if not len(live):
            break
        t = skip + step * np.arange(s0, min(s0 + 32, n_steps))
        inside = t[None, :] < length[live, None] - step
        q = p[live][:, None, :] + u[live][:, None, :] * t[None, :, None]
        idx = np.clip(((q - lo) / voxel).astype(np.int64), 0, top)
        hit = grid[idx[..., 0], idx[..., 1], idx[..., 2]] & inside
        free[live[hit.any(axis=1)]] = False
    return free



def seen_through(
    points: np.ndarray, normals: np.ndarray, sensors: np.ndarray, scan_xyz: np.ndarray, frame: np.ndarray, *,
    radius: float = 0.05, margin: float = 0.1, k: int = 8, max_range: float = 100.0,
) -> np.ndarray:
    """Whether some laser ray of the scan crossed each point's tangent plane within ``radius``
    of it and ended at least ``margin`` behind that plane: the scanner looked through the
    point, so no surface stands there. A ray that ends *on* the plane (the surface is built)
    or in front of it (something occludes it) is no such evidence, nor is a ray grazing it.

    ``frame``: for each scan point, the row of ``sensors`` it was measured from (-1: unknown).

    Shapes:
        points, normals: (n, 3) float; sensors: (m, 3) float; scan_xyz: (s, 3) float; frame: (s,) int
        return: (n,) bool
    """
    from scipy.spatial import cKDTree

    pts = np.asarray(points, np.float64).reshape(-1, 3)
    nrm = np.asarray(normals, np.float64).reshape(-1, 3)
    sen = np.asarray(sensors, np.float64).reshape(-1, 3)
    xyz = np.asarray(scan_xyz, np.float64).reshape(-1, 3)
    fr = np.asarray(frame, np.int64).reshape(-1)
    if len(fr) != len(xyz) or len(nrm) != len(pts):
        raise ParameterError(f"frame has {len(fr)} values for {len(xyz)} scan points, normals {len(nrm)} for {len(pts)} points")
    out = np.zeros(len(pts), bool)
    order = np.argsort(fr, kind="stable")
    ids, starts = np.unique(fr[order], return_index=True)
    ends = np.append(starts[1:], len(order))
    for f, a, b in zip(ids.tolist(), starts.tolist(), ends.tolist(), strict=True):
        if not 0 <= f < len(sen):
            continue
        o = sen[f]
        rays = xyz[order[a:b]] - o
        length = np.linalg.norm(rays, axis=1)
        rays, length = rays[length > 1e-6], length[length > 1e-6]
        todo = np.flatnonzero(~out)
        if not len(todo) or not len(rays):
            continue
        w = pts[todo] - o
        dp = np.linalg.norm(w, axis=1)
        el = np.arcsin(np.clip(rays[:, 2] / length, -1, 1))
        el_p = np.arcsin(np.clip(w[:, 2] / np.maximum(dp, 1e-9), -1, 1))
        slack = 2 * radius / np.maximum(dp, 1e-9)  # no ray of this frame comes near points outside its elevations
        near = ((dp > margin) & (dp <= min(max_range, float(length.max()) - margin))
                & (el_p >= el.min() - slack) & (el_p <= el.max() + slack))
        todo, w, dp = todo[near], w[near], dp[near]
        if not len(todo):
            continue
        u = rays / length[:, None]
        kk = min(k, len(rays))
        ang, j = cKDTree(u).query(w / dp[:, None], k=kk)
        ang, j = ang.reshape(len(todo), kk), j.reshape(len(todo), kk)
        cand = ang * dp[:, None] <= 2 * radius
        n = nrm[todo][:, None, :]
        cos = np.einsum("nkc,nkc->nk", np.broadcast_to(n, (len(todo), kk, 3)), u[j])
        with np.errstate(divide="ignore", invalid="ignore"):
            t = np.einsum("nc,nc->n", nrm[todo], w)[:, None] / cos  # ray parameter where it crosses the plane
            cross = o + u[j] * t[..., None] - pts[todo][:, None, :]
            hit = (cand & (t > 0) & (np.linalg.norm(cross, axis=2) <= radius)
                   & ((length[j] - t) * np.abs(cos) >= margin))
        out[todo[hit.any(axis=1)]] = True
    return out
