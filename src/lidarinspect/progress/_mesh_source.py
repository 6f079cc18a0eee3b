"""Design models from mesh files: STL, OBJ, PLY, OFF, glTF / GLB (read with trimesh).

A scene file (glTF / GLB, an OBJ with ``o`` objects or ``g`` groups) becomes one element per
geometry node, with the node's world transform applied; a single mesh is one element. The
element's class comes from its node / geometry name (:func:`class_from_name`), else from
``default_class``, else it stays unmapped (255).

:func:`load_mesh_parts` is shared with the URDF / SDF readers, which load the meshes their
links reference.

Shapes:
    MeshPart.vertices: (V, 3) float64, world coordinates in the file's units
    MeshPart.faces: (F, 3) int64
"""

from __future__ import annotations

import os
import struct
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..core.errors import (
    MissingDependency,
    ParameterError,
    ReadError,
    SchemaMismatch,
    UnsupportedFormat,
)
from ..core.mesh import LabelledMesh
from ..core.schema import IGNORE, S3DIS
from ._design import DesignModel, class_from_name, unit_scale

__all__ = ["read_mesh_design", "load_mesh_parts", "primitive_mesh", "MeshPart", "MESH_SUFFIXES"]

#: File suffixes this reader handles.
MESH_SUFFIXES = (".stl", ".obj", ".ply", ".off", ".gltf", ".glb")

#: What trimesh's loaders raise on a bad file (no broad ``except Exception``).
_LOAD_ERRORS = (ValueError, KeyError, IndexError, TypeError, AttributeError, OSError, EOFError,
                struct.error, zipfile.BadZipFile, NotImplementedError, AssertionError, ImportError)


@dataclass
class MeshPart:
    """One geometry node of a mesh file, transformed to world coordinates (file units).

    Shapes:
        vertices: (V, 3) float64
        faces: (F, 3) int64
    """

    name: str
    vertices: np.ndarray
    faces: np.ndarray


def _trimesh() -> Any:
    try:
        import trimesh
    except ImportError:
        raise MissingDependency("trimesh", "sim", "reading mesh designs") from None
    return trimesh


def _load_scene(path: Path) -> Any:
    trimesh = _trimesh()
    kwargs: dict[str, Any] = {}
    if path.suffix.lower() == ".obj":
        kwargs = {"split_objects": True, "split_groups": True}
    try:
        return trimesh.load_scene(str(path), **kwargs)
    except _LOAD_ERRORS as exc:
        msg = str(exc).strip() or type(exc).__name__
        raise ReadError(f"not a readable {path.suffix.lstrip('.').upper() or 'mesh'} file ({msg})", path) from None


def load_mesh_parts(path: str | os.PathLike[str]) -> tuple[list[MeshPart], str | None]:
    """The triangle meshes of a mesh file, one per geometry node, and the units trimesh reports.

    Each part has its node's world transform applied. Point clouds and paths in the file are
    ignored. Raises :class:`ReadError` for a missing, unreadable or triangle-less file.
    """
    p = Path(path)
    if not p.is_file():
        raise ReadError("mesh file not found", p)
    trimesh = _trimesh()
    scene = _load_scene(p)
    order = {name: i for i, name in enumerate(scene.geometry)}
    try:
        nodes = sorted(scene.graph.nodes_geometry,
                       key=lambda n: (order.get(scene.graph[n][1], len(order)), str(n)))
        parts = []
        for node in nodes:
            transform, geom_name = scene.graph[node]
            geom = scene.geometry.get(geom_name)
            if not isinstance(geom, trimesh.Trimesh) or not len(geom.faces):
                continue
            v = np.asarray(geom.vertices, np.float64)
            v = v @ np.asarray(transform[:3, :3], np.float64).T + np.asarray(transform[:3, 3], np.float64)
            name = str(node) if str(node) != p.name else (str(geom_name) if geom_name != p.name else p.stem)
            parts.append(MeshPart(name, v, np.asarray(geom.faces, np.int64)))
    except _LOAD_ERRORS as exc:
        raise ReadError(f"inconsistent scene graph ({exc})", p) from None
    if not parts:
        raise ReadError("contains no triangles (empty mesh, or only points / lines)", p)
    for part in parts:
        if not np.isfinite(part.vertices).all():
            raise ReadError(f"non-finite vertex coordinates in {part.name!r}", p)
    units = getattr(scene, "units", None)
    return parts, (str(units) if units else None)


def primitive_mesh(shape: str, size: Any = None, radius: float = 0.0, length: float = 0.0,
                   normal: Any = (0.0, 0.0, 1.0)) -> tuple[np.ndarray, np.ndarray]:
    """Triangles of a primitive centred on the origin (URDF / SDF conventions, z = axis).

    ``shape``: ``'box'`` (``size`` = 3 extents), ``'plane'`` (``size`` = 2 extents, facing
    ``normal``), ``'cylinder'`` / ``'capsule'`` (``radius``, ``length`` of the straight part),
    ``'sphere'`` (``radius``). Raises ValueError for any other shape.

    Shapes:
        vertices: (V, 3) float64
        faces: (F, 3) int64
    """
    if shape in ("box", "plane"):
        ext = np.asarray(size, np.float64)
        ext = np.append(ext, 0.0) if shape == "plane" else ext
        corners = (np.array([[i >> 2 & 1, i >> 1 & 1, i & 1] for i in range(8)], np.float64) - 0.5) * ext
        if shape == "box":
            return corners, np.array([[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
                                      [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]], np.int64)
        n = np.asarray(normal, np.float64) / (np.linalg.norm(normal) or 1.0)
        axis, c = np.cross([0.0, 0.0, 1.0], n), float(n[2])
        k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
        rot = np.eye(3) + k + k @ k / (1 + c) if c > -1 + 1e-12 else np.diag([1.0, -1.0, -1.0])
        return corners[[0, 4, 6, 2]] @ rot.T, np.array([[0, 1, 2], [0, 2, 3]], np.int64)
    creation = _trimesh().creation
    if shape == "cylinder":
        m = creation.cylinder(radius=radius, height=length, sections=32)
    elif shape == "capsule":
        m = creation.capsule(height=length, radius=radius, count=[16, 16])
    elif shape == "sphere":
        m = creation.icosphere(subdivisions=2, radius=radius)
    else:
        raise ValueError(f"unknown primitive {shape!r}")
    return np.asarray(m.vertices, np.float64), np.asarray(m.faces, np.int64)


def _file_unit_scale(units: str) -> float:
    """Metres per unit for a unit name trimesh reports ('meters', 'millimeters', 'inches' ...)."""
    try:
        return unit_scale(units)
    except ParameterError:
        pass
    trimesh = _trimesh()
    try:
        return float(trimesh.units.unit_conversion(units, "meters"))
    except (ValueError, KeyError, AttributeError):
        return 1.0


def _resolve_default(default_class: str | int | None) -> int:
    if default_class is None:
        return IGNORE
    if isinstance(default_class, (int, np.integer)):
        cid = int(default_class)
        if cid != IGNORE and not 0 <= cid < len(S3DIS.classes):
            raise ParameterError(f"default_class {cid} is not an S3DIS class id (0..{len(S3DIS.classes) - 1})")
        return cid
    try:
        return S3DIS.id_of(str(default_class).strip().lower())
    except SchemaMismatch:
        raise ParameterError(f"default_class {default_class!r} is not an S3DIS class name "
                             f"({', '.join(S3DIS.names)})") from None


def read_mesh_design(path: str | os.PathLike[str], *, units: str | None = None,
                     default_class: str | int | None = None) -> DesignModel:
    """A :class:`DesignModel` (metres) from an STL, OBJ, PLY, OFF, glTF or GLB file.

    ``units``: the file's length unit (``'mm'``, ``'cm'``, ``'in'`` ...); by default the unit
    the file declares (glTF is metres), else metres. ``default_class``: S3DIS class name or id
    for elements whose name suggests no class; without it they stay unmapped (255) and are
    counted in ``unmapped`` by name. ``metadata`` records ``units``, ``scale`` (metres per
    unit) and ``units_from`` (``'argument'``, ``'file'`` or ``'default'``).

    Shapes:
        result.mesh.vertices: (V, 3) float64 metres
        result.mesh.faces: (F, 3) int64
    """
    p = Path(path)
    if p.suffix.lower() not in MESH_SUFFIXES:
        raise UnsupportedFormat(f"not a mesh file ({', '.join(MESH_SUFFIXES)})", p)
    fallback = _resolve_default(default_class)
    parts, file_units = load_mesh_parts(p)
    if units is not None:
        scale, unit_name, units_from = unit_scale(units), str(units), "argument"
    elif file_units:
        scale, unit_name, units_from = _file_unit_scale(file_units), file_units, "file"
    else:
        scale, unit_name, units_from = 1.0, "m", "default"

    meshes: list[LabelledMesh] = []
    elements: list[dict[str, Any]] = []
    unmapped: dict[str, int] = {}
    for i, part in enumerate(parts):
        cls = class_from_name(part.name)
        if cls == IGNORE:
            cls = fallback
        if cls == IGNORE:
            unmapped[part.name] = unmapped.get(part.name, 0) + 1
        meshes.append(LabelledMesh(part.vertices * scale, part.faces, cls, i, {i: part.name}))
        elements.append({"id": i, "class": cls, "name": part.name, "kind": "mesh"})
    mesh = LabelledMesh.merge(meshes)
    meta = {"units": unit_name, "scale": scale, "units_from": units_from, "format": p.suffix.lower().lstrip(".")}
    return DesignModel(mesh, elements, str(p), units=unit_name, unmapped=unmapped, metadata=meta)
