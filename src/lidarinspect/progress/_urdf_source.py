"""Design models from robot / simulation scenes: URDF and SDF (1.4 - 1.9).

Every link with at least one visual becomes one element, its visuals (mesh files, boxes,
cylinders, spheres, ...) placed in world coordinates. URDF link poses are the chain of joint
origins from the root link (every joint at zero position); SDF link poses are the chain of
``<pose>`` s of the enclosing models. Poses and primitive sizes are metres (as both formats
define); ``units`` is the unit of the referenced mesh files (default: what the mesh file
declares, else metres). ``package://pkg/rest`` and ``model://name/rest`` URIs are looked up in
the scene file's folder and its parents (``pkg/rest``, then ``rest`` next to the file), then in
``ROS_PACKAGE_PATH`` / ``GZ_SIM_RESOURCE_PATH`` / ``GAZEBO_MODEL_PATH``.

Shapes:
    transforms: (4, 4) float64 homogeneous
    vertices: (V, 3) float64
    faces: (F, 3) int64
"""

from __future__ import annotations

import os
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any
from urllib.parse import unquote, urlparse

import numpy as np
from scipy.spatial.transform import Rotation

from ..core.errors import ReadError
from ..core.mesh import LabelledMesh
from ..core.schema import IGNORE
from ._design import DesignModel, class_from_name, unit_scale
from ._mesh_source import _file_unit_scale, load_mesh_parts, primitive_mesh

__all__ = ["read_urdf_design", "read_sdf_design"]

_ENV_PATHS = ("ROS_PACKAGE_PATH", "GZ_SIM_RESOURCE_PATH", "IGN_GAZEBO_RESOURCE_PATH", "GAZEBO_MODEL_PATH", "SDF_PATH")


def _parse(path: Path) -> ET.Element:
    if not path.is_file():
        raise ReadError("file not found", path)
    try:
        from defusedxml.ElementTree import parse  # type: ignore[import-not-found]
    except ImportError:
        parse = ET.parse
    try:
        return parse(str(path)).getroot()
    except ET.ParseError as exc:
        raise ReadError(f"malformed XML ({exc})", path) from None
    except (OSError, ValueError) as exc:  # defusedxml's refusals are ValueErrors
        raise ReadError(f"cannot read XML ({exc})", path) from None


def _floats(text: str | None, n: int | tuple[int, ...], what: str, path: Path, default: Any = None) -> np.ndarray:
    if text is None or not text.strip():
        if default is None:
            raise ReadError(f"{what}: value missing", path)
        return np.asarray(default, np.float64)
    try:
        v = np.array([float(t) for t in text.split()], np.float64)
    except ValueError:
        raise ReadError(f"{what}: {text.strip()!r} is not a list of numbers", path) from None
    if len(v) not in ((n,) if isinstance(n, int) else n) or not np.isfinite(v).all():
        raise ReadError(f"{what}: expected {n} finite numbers, got {text.strip()!r}", path)
    return v


def _rpy(r: float, p: float, y: float) -> np.ndarray:
    """(3, 3) rotation Rz(yaw) @ Ry(pitch) @ Rx(roll) (URDF / SDF convention)."""
    return Rotation.from_euler("xyz", [r, p, y]).as_matrix()


def _matrix(xyz: np.ndarray, rot: np.ndarray) -> np.ndarray:
    m = np.eye(4)
    m[:3, :3], m[:3, 3] = rot, xyz
    return m


def _urdf_origin(el: ET.Element | None, path: Path, what: str) -> np.ndarray:
    if el is None:
        return np.eye(4)
    xyz = _floats(el.get("xyz"), 3, f"{what} origin xyz", path, (0, 0, 0))
    return _matrix(xyz, _rpy(*_floats(el.get("rpy"), 3, f"{what} origin rpy", path, (0, 0, 0))))


def _sdf_pose(el: ET.Element | None, path: Path, what: str) -> np.ndarray:
    """(4, 4) from ``<pose>x y z roll pitch yaw</pose>`` (also ``degrees`` and ``quat_xyzw``)."""
    pose = el.find("pose") if el is not None else None
    if pose is None:
        return np.eye(4)
    rel = (pose.get("relative_to") or "").strip()
    if rel and rel != "__model__":
        raise ReadError(f"{what}: pose relative_to={rel!r} is not supported (only poses relative to the parent)", path)
    v = _floats(pose.text, (6, 7), f"{what} pose", path, (0, 0, 0, 0, 0, 0))
    if len(v) == 7 or pose.get("rotation_format") == "quat_xyzw":
        if len(v) != 7 or not np.linalg.norm(v[3:]):
            raise ReadError(f"{what}: quat_xyzw pose needs x y z and a non-zero quaternion x y z w", path)
        return _matrix(v[:3], Rotation.from_quat(v[3:]).as_matrix())
    ang = np.radians(v[3:]) if pose.get("degrees", "").strip().lower() in ("true", "1") else v[3:]
    return _matrix(v[:3], _rpy(*ang))


class _Scene:
    """State of one read: the scene file, mesh units and a cache of loaded mesh files."""

    def __init__(self, path: Path, units: str | None) -> None:
        self.path, self.units = path, units
        self.scale = unit_scale(units) if units is not None else None
        self.cache: dict[Path, tuple[np.ndarray, np.ndarray]] = {}
        self.meshes: list[str] = []

    def resolve(self, uri: str) -> Path:
        uri = uri.strip()
        base = self.path.parent
        parsed = urlparse(uri)
        if parsed.scheme in ("package", "model"):
            rest = unquote(parsed.path).lstrip("/")
            tried = [d / parsed.netloc / rest for d in (base, *base.parents)] + [base / rest]
            for var in _ENV_PATHS:
                tried += [Path(d) / parsed.netloc / rest for d in os.environ.get(var, "").split(os.pathsep) if d]
        elif parsed.scheme == "file":
            tried = [Path(unquote(parsed.netloc + parsed.path))]
        elif parsed.scheme and len(parsed.scheme) > 1:
            raise ReadError(f"mesh URI {uri!r}: only package://, model://, file:// and paths are supported", self.path)
        else:
            tried = [base / uri]
        for cand in tried:
            if cand.is_file():
                return cand
        raise ReadError(f"mesh file {uri!r} not found (looked for {tried[0]}"
                        f"{f' and {len(tried) - 1} more places' if len(tried) > 1 else ''})", self.path)

    def mesh(self, uri: str, scale: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        file = self.resolve(uri)
        if file not in self.cache:
            parts, file_units = load_mesh_parts(file)
            s = self.scale if self.scale is not None else (_file_unit_scale(file_units) if file_units else 1.0)
            starts = np.cumsum([0] + [len(p.vertices) for p in parts[:-1]])
            self.cache[file] = (np.concatenate([p.vertices for p in parts]) * s,
                                np.concatenate([p.faces + o for p, o in zip(parts, starts, strict=True)]))
            self.meshes.append(str(file))
        v, f = self.cache[file]
        return v * scale, f


_PRIMITIVES = {"box": ("size",), "plane": ("size", "normal"), "cylinder": ("radius", "length"),
               "capsule": ("radius", "length"), "sphere": ("radius",)}
_LENGTHS = {"size": (2, 3), "normal": 3}


def _geometry(geom: ET.Element | None, scene: _Scene, what: str, sdf: bool) -> tuple[np.ndarray, np.ndarray] | None:
    """Local (V, 3) vertices and (F, 3) faces of a ``<geometry>``; None for ``<empty/>``."""
    shape = next(iter(geom), None) if geom is not None else None
    if shape is None:
        raise ReadError(f"{what}: no <geometry> shape", scene.path)
    if shape.tag == "empty":
        return None
    if shape.tag == "mesh":
        uri = shape.findtext("uri") if sdf else shape.get("filename")
        if not uri or not uri.strip():
            raise ReadError(f"{what}: mesh without {'<uri>' if sdf else 'filename'}", scene.path)
        sc = _floats(shape.findtext("scale") if sdf else shape.get("scale"), (1, 3), f"{what} mesh scale", scene.path, (1, 1, 1))
        return scene.mesh(uri, np.broadcast_to(sc, (3,)))
    if shape.tag not in _PRIMITIVES or (shape.tag == "plane" and not sdf):
        raise ReadError(f"{what}: unsupported geometry <{shape.tag}>", scene.path)
    dims: dict[str, Any] = {}
    for key in _PRIMITIVES[shape.tag]:
        text = shape.findtext(key) if sdf else shape.get(key)
        default = (0, 0, 1) if key == "normal" else None
        v = _floats(text, _LENGTHS.get(key, 1), f"{what} {shape.tag} {key}", scene.path, default)
        dims[key] = v if key in _LENGTHS else float(v[0])
    if shape.tag == "box" and len(dims["size"]) != 3:
        raise ReadError(f"{what}: box size needs 3 numbers", scene.path)
    return primitive_mesh(shape.tag, **dims)


def _visuals(link: ET.Element, world: np.ndarray, scene: _Scene, what: str, sdf: bool) -> tuple[list[tuple[np.ndarray, np.ndarray]], list[str]]:
    out, names = [], []
    for i, vis in enumerate(link.findall("visual")):
        label = f"{what} visual {vis.get('name') or i}"
        local = _sdf_pose(vis, scene.path, label) if sdf else _urdf_origin(vis.find("origin"), scene.path, label)
        geom = _geometry(vis.find("geometry"), scene, label, sdf)
        if geom is not None:
            t = world @ local
            out.append((geom[0] @ t[:3, :3].T + t[:3, 3], geom[1]))
            names.append(vis.get("name") or "")
    return out, names


def _design(scene: _Scene, links: list[tuple[str, list[str], list, dict[str, Any]]], kind: str, skipped: int) -> DesignModel:
    meshes, elements, unmapped = [], [], {}
    for name, hints, parts, extra in links:
        eid = len(elements)
        cls = next((c for c in map(class_from_name, [name, *hints]) if c != IGNORE), IGNORE)
        if cls == IGNORE:
            unmapped[name] = unmapped.get(name, 0) + 1
        meshes += [LabelledMesh(v, f, cls, eid, {eid: name}) for v, f in parts]
        elements.append({"id": eid, "class": cls, "name": name, "kind": kind, **extra})
    meta = {"units": scene.units or "m", "scale": scene.scale if scene.scale is not None else 1.0,
            "mesh_files": scene.meshes, "no_geometry": skipped}
    return DesignModel(LabelledMesh.merge(meshes), elements, str(scene.path), units=scene.units or "m",
                       unmapped=unmapped, metadata=meta)


def read_urdf_design(path: str | os.PathLike[str], *, units: str | None = None) -> DesignModel:
    """A :class:`DesignModel` (metres) from a URDF file: one element per link with visuals.

    ``units``: length unit of the referenced mesh files. Links without visuals are skipped
    and counted in ``metadata['no_geometry']``.
    """
    p = Path(path)
    scene = _Scene(p, units)
    root = _parse(p)
    if root.tag != "robot":
        raise ReadError(f"not a URDF file (root element <{root.tag}>, expected <robot>)", p)
    links = {el.get("name"): el for el in root.findall("link")}
    parent_of: dict[str, tuple[str, np.ndarray]] = {}
    for j in root.findall("joint"):
        jn = j.get("name") or "?"
        par, chi = j.find("parent"), j.find("child")
        pn, cn = (par.get("link") if par is not None else None), (chi.get("link") if chi is not None else None)
        if pn not in links or cn not in links:
            raise ReadError(f"joint {jn!r} links {pn!r} -> {cn!r}, which are not both links of the robot", p)
        if cn in parent_of:
            raise ReadError(f"link {cn!r} is the child of two joints", p)
        parent_of[cn] = (pn, _urdf_origin(j.find("origin"), p, f"joint {jn!r}"))
    poses: dict[str, np.ndarray] = {}

    def pose(name: str, seen: tuple[str, ...] = ()) -> np.ndarray:
        """World pose of a link: its joint chain from the root, every joint at zero position."""
        if name in seen:
            raise ReadError(f"joints form a loop through link {name!r}", p)
        if name not in poses:
            par = parent_of.get(name)
            poses[name] = np.eye(4) if par is None else pose(par[0], (*seen, name)) @ par[1]
        return poses[name]

    out, skipped = [], 0
    for name, el in links.items():
        parts, hints = _visuals(el, pose(str(name)), scene, f"link {name!r}", sdf=False)
        if parts:
            out.append((str(name), hints, parts, {"link": str(name)}))
        else:
            skipped += 1
    return _design(scene, out, "urdf-link", skipped)


def read_sdf_design(path: str | os.PathLike[str], *, units: str | None = None) -> DesignModel:
    """A :class:`DesignModel` (metres) from an SDF world or model (nested models allowed).

    Element names are scoped (``'model::link'``); a link's class comes from its name, then its
    visuals' names, then the enclosing models' names. ``<include>`` s are not expanded (counted
    in ``metadata['includes']``).
    """
    p = Path(path)
    scene = _Scene(p, units)
    root = _parse(p)
    if root.tag != "sdf":
        raise ReadError(f"not an SDF file (root element <{root.tag}>, expected <sdf>)", p)
    out: list[tuple[str, list[str], list, dict[str, Any]]] = []
    counts = {"skipped": 0, "includes": 0}

    def model(el: ET.Element, parent: np.ndarray, scope: list[str]) -> None:
        names = [*scope, el.get("name") or "model"]
        t = parent @ _sdf_pose(el, p, f"model {'::'.join(names)!r}")
        counts["includes"] += len(el.findall("include"))
        for link in el.findall("link"):
            full = "::".join([*names, link.get("name") or "link"])
            parts, hints = _visuals(link, t @ _sdf_pose(link, p, f"link {full!r}"), scene, f"link {full!r}", sdf=True)
            if parts:
                out.append((full, [*hints, *reversed(names)], parts, {"link": link.get("name"), "model": "::".join(names)}))
            else:
                counts["skipped"] += 1
        for sub in el.findall("model"):
            model(sub, t, names)

    for container in [root, *root.findall("world")]:
        counts["includes"] += len(container.findall("include"))
        for m in container.findall("model"):
            model(m, np.eye(4), [])
    design = _design(scene, out, "sdf-link", counts["skipped"])
    design.metadata.update(includes=counts["includes"], sdf_version=root.get("version"))
    return design
