"""One call from a seed to a simulated construction-progress survey (seed 001, ConstructEye).

:func:`simulate_building_survey` generates the design (:mod:`.building`), builds the
requested stage, drives the robot through it (:mod:`.robot_path`) with a VLP-16
(:mod:`.vlp16`) and returns

* ``scan``: the as-built map, merged in the building frame (true or drifting odometry
  poses), schema ``s3dis``, fields label, element_id, ring, intensity, timestamp, scan;
* ``design``: the reference cloud "made from the CAD design", sampled uniformly from the
  surfaces of *every* element of the full design (:func:`sample_design`), fields label,
  element_id and normal;
* ``truth``: element id → {class, class_name, kind, name, group, built, fraction, state};
* ``poses``: scan times, true and odometry poses (x, y, yaw), sensor-to-base transform;
* ``meta``: seed, stage, sensor, drift, counts, timings.

:func:`write_building_survey` writes ``<name>.las`` (as-built scan), ``design.las`` (the
design cloud, shared by every stage of one building in the folder) with
``design.elements.json`` (the elements table), ``design.glb`` (the design as a mesh, one node
per element: every surface, also those hidden at this stage, for :mod:`lidarinspect.progress`),
``<name>.truth.json`` and ``<name>.poses.npz``.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..core._atomic import atomic_path
from ..core.errors import ParameterError, ReadError, WriteError
from ..core.mesh import sample_triangles, triangle_geometry
from ..core.pointcloud import PointCloud
from ..core.schema import S3DIS
from ..io.las import write_las
from .building import (
    BuildingDesign,
    BuildingParams,
    BuildingScene,
    build_stage,
    generate_building,
    stage_value,
)
from .robot_path import OdometryDrift, merge_scans, odometry_poses, plan_path
from .vlp16 import VLP16

__all__ = ["BuildingSurvey", "simulate_building_survey", "write_building_survey", "sample_design", "design_fingerprint",
           "write_design_glb", "truth_completion"]

_EPS = 0.005  # m: how far off a surface the air test looks


@dataclass
class BuildingSurvey:
    """The result of :func:`simulate_building_survey` (see the module doc)."""

    scan: PointCloud
    design: PointCloud
    truth: dict[int, dict[str, Any]]
    poses: dict[str, np.ndarray]
    meta: dict[str, Any]
    building: BuildingDesign
    as_built: BuildingScene


def design_fingerprint(design: BuildingDesign) -> str:
    """A short hash of the design's geometry and classes (same seed + params → same hash)."""
    h = hashlib.sha256()
    for e in design.elements:
        h.update(np.asarray([e.id, e.label], np.int64).tobytes())
        h.update(np.round(e.boxes, 6).tobytes())
    return h.hexdigest()[:16]


def sample_design(design: BuildingDesign, spacing: float = 0.02, seed: int = 0, surfaces: str = "exposed") -> PointCloud:
    """Points sampled uniformly (density 1/spacing², 1 per 4 cm² by default) on every element's faces.

    ``surfaces='exposed'`` keeps a point only where the surface faces the building's air: a
    step of 5 mm along the outward normal lands inside a room cell (up to the ceiling) and
    in no solid. That drops faces no scanner can see — the touching faces of wall and column,
    wall top and beam, a table leg and the floor, slab undersides and the outside faces of
    the exterior walls. ``'all'`` keeps every face. Fields: label, element_id, normal (float32).
    """
    if not spacing > 0:
        raise ParameterError(f"spacing must be > 0, got {spacing}")
    if surfaces not in ("exposed", "all"):
        raise ParameterError(f"surfaces must be 'exposed' or 'all', got {surfaces!r}")
    rng = np.random.default_rng([int(seed), 0xDE5])
    mesh = design.mesh
    tri, src = _split(mesh.vertices[mesh.faces], 0.25)
    area, normal = triangle_geometry(tri)
    if surfaces == "exposed":  # whole faces that face no air or lie inside a solid get no points
        area = np.where(_maybe_exposed(design, tri, normal), area, 0.0)
    pts, face = sample_triangles(tri, area, spacing, rng)
    nrm = normal[face]
    if surfaces == "exposed":
        probe = pts + _EPS * nrm
        lo, hi = _air(design)
        air = np.all((probe > lo) & (probe < hi), axis=1)
        count = np.bincount(face, minlength=len(area))  # points per face, grouped in face order
        keep = air & ~_in_solids(probe, count, tri, normal, design.solids)
        pts, nrm, face = pts[keep], nrm[keep], face[keep]
    fields = {"label": mesh.label[src[face]], "element_id": mesh.element[src[face]], "normal": nrm.astype(np.float32)}
    return PointCloud(pts, fields=fields, schema="s3dis",
                      metadata={"source": "design", "spacing": spacing, "surfaces": surfaces})


def truth_completion(z: np.ndarray, element_id: np.ndarray, truth: dict[int, dict[str, Any]]) -> dict[int, float]:
    """The true built share of each element's design points: the points below (built fraction × the
    element's height) — walls rise in courses from the bottom — so it is area-weighted when the points
    are area-uniform. What :mod:`lidarinspect.progress` estimates, for benchmarks and tests.

    Shapes:
        z, element_id: (n,) heights and element ids of the design (reference) points
    """
    out = {}
    for i, t in truth.items():
        zz = z[element_id == i]
        f = t["fraction"]
        out[i] = float(np.mean(zz <= zz.min() + f * (zz.max() - zz.min()) + 1e-6)) if 0 < f < 1 and len(zz) else float(f)
    return out


def write_design_glb(design: BuildingDesign, path: Any) -> None:
    """The design as a GLB scene (metres): one node per element named ``"<kind> #<id> <name>"``, so a
    mesh reader gets each element's class from its name and its id from ``#<id>`` — the seed's
    CAD → mesh route to a reference cloud. Written to a temporary name, then renamed."""
    import trimesh

    scene = trimesh.Scene()
    for e in design.elements:
        m = e.mesh
        name = f"{e.kind} #{e.id} {e.name}"
        scene.add_geometry(trimesh.Trimesh(m.vertices, m.faces, process=False), node_name=name, geom_name=name)
    with atomic_path(path) as tmp:
        tmp.write_bytes(scene.export(file_type="glb"))


def _split(tri: np.ndarray, max_area: float) -> tuple[np.ndarray, np.ndarray]:
    """Halve triangles (k, 3, 3) at their longest edge until none is larger than ``max_area``.

    Returns the triangles and the index of the input triangle each comes from; small
    triangles keep the solid tests of :func:`_in_solids` local.
    """
    src = np.arange(len(tri))
    while True:
        area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
        big = area > max_area
        if not big.any():
            return tri, src
        t = tri[big]
        edges = np.stack([np.linalg.norm(t[:, (k + 1) % 3] - t[:, k], axis=1) for k in range(3)], axis=1)
        k = np.argmax(edges, axis=1)  # edge k runs from vertex k to k+1; vertex k+2 is opposite
        a = t[np.arange(len(t)), k]
        b = t[np.arange(len(t)), (k + 1) % 3]
        c = t[np.arange(len(t)), (k + 2) % 3]
        m = 0.5 * (a + b)
        halves = np.concatenate([np.stack([a, m, c], axis=1), np.stack([m, b, c], axis=1)])
        tri = np.concatenate([tri[~big], halves])
        src = np.concatenate([src[~big], src[big], src[big]])


def _air(design: BuildingDesign) -> tuple[np.ndarray, np.ndarray]:
    """The building's air: inside the outer wall centre lines, floor to ceiling."""
    xs, ys = design.dims["x_lines"], design.dims["y_lines"]
    return np.array([xs[0], ys[0], 0.0]), np.array([xs[-1], ys[-1], design.dims["storey_height"]])


def _maybe_exposed(design: BuildingDesign, tri: np.ndarray, normal: np.ndarray) -> np.ndarray:
    """Faces whose probe plane meets the air and does not lie inside one solid box."""
    moved = tri + _EPS * normal[:, None, :]
    flo, fhi = moved.min(axis=1), moved.max(axis=1)
    lo, hi = _air(design)
    out = np.all(fhi > lo, axis=1) & np.all(flo < hi, axis=1)
    solids = design.solids
    for s0 in range(0, len(solids), 128):
        b = solids[s0 : s0 + 128]
        buried = np.all(flo[:, None] >= b[None, :, 0], axis=2) & np.all(fhi[:, None] <= b[None, :, 1], axis=2)
        out &= ~buried.any(axis=1)
    return out


def _in_solids(probe: np.ndarray, count: np.ndarray, tri: np.ndarray, normal: np.ndarray, solids: np.ndarray) -> np.ndarray:
    """Whether each probe (grouped by face, ``count`` per face) lies strictly inside a solid box.

    A box only tests the points of the faces whose probe plane (face bounds moved by _EPS
    along the normal) meets it, so the work stays near the contacts.
    """
    inside = np.zeros(len(probe), bool)
    ends = np.cumsum(count)
    starts = ends - count
    moved = tri + _EPS * normal[:, None, :]
    flo, fhi = moved.min(axis=1), moved.max(axis=1)
    for lo, hi in solids:
        f = np.flatnonzero(np.all(flo < hi, axis=1) & np.all(fhi > lo, axis=1) & (count > 0))
        if not len(f):
            continue
        n = count[f]
        pid = np.repeat(starts[f] - (np.cumsum(n) - n), n) + np.arange(int(n.sum()))
        q = probe[pid]
        inside[pid[np.all((q > lo) & (q < hi), axis=1)]] = True
    return inside


def _drift(drift: bool | OdometryDrift | None) -> OdometryDrift | None:
    if drift is None or drift is False:
        return None
    if drift is True:
        return OdometryDrift()
    if isinstance(drift, OdometryDrift):
        return drift
    raise ParameterError(f"drift must be a bool or OdometryDrift, got {type(drift).__name__}")


def simulate_building_survey(
    seed: int,
    stage: float | str = 0.6,
    rooms: int = 3,
    sensor: VLP16 | None = None,
    drift: bool | OdometryDrift = False,
    *,
    params: BuildingParams | None = None,
    layout: str | tuple[int, int] = "auto",
    speed: float = 0.7,
    keyframe_every: int = 5,
    design_spacing: float = 0.02,
    origin: Any = None,
    backend: str = "embree",
) -> BuildingSurvey:
    """Simulate a robot survey of building ``seed`` at ``stage`` (see the module doc).

    ``keyframe_every``: keep one revolution in k (at 10 Hz and 0.7 m/s, k = 5 keeps one scan
    per 0.35 m, as a SLAM front end keeps key frames). ``origin`` (3,): offset added to both
    clouds (e.g. survey coordinates), the building frame stays the local frame.
    """
    timing: dict[str, float] = {}
    t0 = time.perf_counter()
    s = stage_value(stage)
    sensor = sensor if sensor is not None else VLP16()
    if not isinstance(sensor, VLP16):
        raise ParameterError(f"sensor must be a VLP16, got {type(sensor).__name__}")
    dd = _drift(drift)
    off = np.zeros(3) if origin is None else np.asarray(origin, np.float64).reshape(-1)
    if off.shape != (3,) or not np.all(np.isfinite(off)):
        raise ParameterError(f"origin must be three finite numbers, got {origin!r}")
    design = generate_building(seed, rooms, params, layout)
    scene, state = build_stage(design, s)
    timing["building_s"] = time.perf_counter() - t0
    t1 = time.perf_counter()
    full = plan_path(design, speed, sensor.rate_hz)
    path = full.every(keyframe_every)
    scans = sensor.scan(scene.mesh, path.poses, times=path.t, seed=int(seed), backend=backend)
    timing["scan_s"] = time.perf_counter() - t1
    odo = odometry_poses(path.poses, dd, int(seed)) if dd else path.poses.copy()
    scan = merge_scans(scans, path.poses, dd, seed=int(seed))
    scan = PointCloud(scan.xyz, off, fields=scan.fields, schema="s3dis",
                      metadata={"source": "as-built scan", "stage": s, "pose_source": scan.metadata["pose_source"]})
    t2 = time.perf_counter()
    ref = sample_design(design, design_spacing, int(seed))
    ref = PointCloud(ref.xyz, off, fields=ref.fields, schema="s3dis", metadata=ref.metadata)
    timing["design_s"] = time.perf_counter() - t2
    timing["total_s"] = time.perf_counter() - t0
    truth = {}
    for e in design.elements:
        f = state[e.id]["fraction"]
        truth[e.id] = {"class": e.label, "class_name": S3DIS.name_of(e.label), "kind": e.kind, "name": e.name,
                       "group": e.group, "built": bool(state[e.id]["built"]), "fraction": float(f),
                       "state": "complete" if f >= 1 else ("partial" if f > 0 else "missing")}
    poses = {"t": path.t, "true": path.poses, "odometry": odo, "sensor_to_base": sensor.sensor_to_base(),
             "origin": off}
    meta = {
        "seed": int(seed), "stage": s, "rooms": int(rooms), "layout": list(design.layout), "sensor": sensor.to_dict(),
        "drift": dd.to_dict() if dd else None, "speed": speed, "keyframe_every": int(keyframe_every),
        "path_length_m": full.length, "scans": len(path.t),
        "design_spacing": design_spacing, "fingerprint": design_fingerprint(design),
        "points": {"scan": len(scan), "design": len(ref)},
        "scan_per_class": S3DIS.histogram(scan.label), "design_per_class": S3DIS.histogram(ref.label),
        "timing": timing, "dims": {k: v for k, v in design.dims.items() if k != "room_route"},
    }
    return BuildingSurvey(scan, ref, truth, poses, meta, design, scene)


def write_building_survey(survey: BuildingSurvey, folder: Any, name: str, design_name: str = "design") -> dict[str, Path]:
    """Write the survey's files into ``folder`` (see the module doc); returns their paths.

    ``design.las`` / ``design.elements.json`` are shared by every stage of one building: an
    existing pair from another building (other fingerprint) is refused with WriteError —
    use another folder or ``design_name``. All files are written to temporaries first and
    renamed together, so a failure leaves no partial survey.
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise WriteError(f"folder {folder} does not exist; create it first", folder)
    if not name or any(c in name for c in "/\\") or name.startswith("."):
        raise ParameterError(f"name must be a plain file stem, got {name!r}")
    paths = {
        "scan": folder / f"{name}.las", "design": folder / f"{design_name}.las",
        "elements": folder / f"{design_name}.elements.json", "design_mesh": folder / f"{design_name}.glb",
        "truth": folder / f"{name}.truth.json",
        "poses": folder / f"{name}.poses.npz",
    }
    fp = survey.meta["fingerprint"]
    if paths["elements"].exists():
        try:
            old = json.loads(paths["elements"].read_text()).get("fingerprint")
        except (OSError, ValueError, AttributeError) as exc:
            raise ReadError(f"cannot read the existing elements table: {exc}", paths["elements"]) from None
        if old != fp:
            raise WriteError(f"holds the design of another building (fingerprint {old}, this one {fp}); "
                             "write to another folder or pass design_name", paths["elements"])
    elements = {"fingerprint": fp, "seed": survey.meta["seed"], "schema": "s3dis", "dims": survey.meta["dims"],
                "elements": survey.building.table()}
    truth = {"seed": survey.meta["seed"], "stage": survey.meta["stage"], "fingerprint": fp, "schema": "s3dis",
             "design_file": paths["design"].name, "scan_file": paths["scan"].name,
             "elements": [{"id": k, **v} for k, v in survey.truth.items()]}
    with contextlib.ExitStack() as stack:
        tmp = {k: stack.enter_context(atomic_path(p)) for k, p in paths.items()}
        write_las(survey.scan, tmp["scan"])
        write_las(survey.design, tmp["design"])
        tmp["elements"].write_text(json.dumps(elements, indent=1))
        write_design_glb(survey.building, tmp["design_mesh"])
        tmp["truth"].write_text(json.dumps(truth, indent=1))
        with open(tmp["poses"], "wb") as fh:
            np.savez(fh, **{k: np.asarray(v) for k, v in survey.poses.items()})
    return paths
