"""Reference clouds from a design: mesh files, URDF / SDF scenes, IFC models or labelled clouds.

:func:`load_reference` turns any design source into a :class:`Reference`: a labelled point
cloud (fields ``label`` = S3DIS class, ``element_id``, ``normal``) sampled area-uniformly from
the design's surfaces at ``spacing`` (one point per spacing², so point counts are areas), and
the elements table. Sources, by extension:

=====================================  ==========================================================
``.stl .obj .off .glb .gltf``, mesh PLY  trimesh; one element per scene node, class from its name
``.urdf``, ``.sdf .world``             links with mesh / box / cylinder / sphere visuals and poses
``.ifc``                               ifcopenshell; IfcWall, IfcSlab, IfcDoor, … → S3DIS classes
any point-cloud format (``.npy``, LAS)  a labelled cloud (the seed's ``.npy``); ``element_id``
                                       kept, or connected components per class as elements; a
                                       ``<stem>.elements.json`` beside it (the simulator's
                                       ``design.las``) gives names and kinds
=====================================  ==========================================================
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..core.errors import MissingField, ParameterError, ReadError
from ..core.mesh import LabelledMesh, sample_triangles, triangle_geometry
from ..core.pointcloud import PointCloud
from ..core.schema import IGNORE, S3DIS
from ._clusters import voxel_components
from ._design import DesignModel
from ._mesh_source import MESH_SUFFIXES, read_mesh_design

__all__ = ["Reference", "load_reference", "sample_mesh", "reference_from_design", "save_reference"]

@dataclass
class Reference:
    """A labelled reference cloud and its elements.

    ``cloud`` fields: ``label`` (uint8 S3DIS id), ``element_id`` (int32), ``normal`` ((n, 3)
    float32, when known). ``elements``: element id → row (``class``, ``class_name``, ``name``,
    ``kind``, ``area`` m², ``points``). ``spacing``: sampling spacing in metres (None when the
    reference came as a cloud of unknown density).
    """

    cloud: PointCloud
    elements: dict[int, dict[str, Any]]
    source: str
    spacing: float | None = None
    unmapped: dict[str, int] = field(default_factory=dict)

    def __repr__(self) -> str:
        return f"Reference(source={self.source!r}, points={len(self.cloud)}, elements={len(self.elements)})"


def _outward(tri: np.ndarray, area: np.ndarray, normal: np.ndarray, element: np.ndarray) -> np.ndarray:
    """Face normals with every element's winding made outward: an element whose faces enclose a negative
    volume (a mirrored or inside-out export) has all its normals flipped. Open surfaces (a single plane)
    enclose about none and keep theirs."""
    _, el = np.unique(element, return_inverse=True)
    w = np.bincount(el, weights=area)
    c = np.stack([np.bincount(el, weights=area * tri[:, :, k].mean(1)) for k in range(3)], 1) / np.maximum(w, 1e-12)[:, None]
    v = tri - c[el][:, None, :]
    vol = np.bincount(el, weights=np.einsum("ij,ij->i", v[:, 0], np.cross(v[:, 1], v[:, 2])) / 6.0)
    ext = np.zeros((len(w), 3))  # half extents around the centroid
    np.maximum.at(ext, el, np.abs(v).max(1))
    inside_out = vol < -1e-3 * w * np.linalg.norm(ext, axis=1)
    return np.where(inside_out[el][:, None], -normal, normal)


def sample_mesh(mesh: LabelledMesh, spacing: float = 0.02, seed: int = 0) -> PointCloud:
    """Area-uniform samples on every face (expected density 1 / spacing²), each with its face's class,
    element and normal (outward: see :func:`_outward`).

    Shapes:
        return: n points; fields label (n,) uint8, element_id (n,) int32, normal (n, 3) float32
    """
    if not (isinstance(spacing, (int, float)) and spacing > 0):
        raise ParameterError(f"spacing must be a positive number of metres, got {spacing!r}")
    rng = np.random.default_rng([int(seed), 0x5A3])
    tri = mesh.vertices[mesh.faces]
    area, normal = triangle_geometry(tri)
    normal = _outward(tri, area, normal, mesh.element)
    pts, face = sample_triangles(tri, area, spacing, rng)
    fields = {"label": mesh.label[face], "element_id": mesh.element[face], "normal": normal[face].astype(np.float32)}
    return PointCloud.from_absolute(pts, fields=fields, schema="s3dis", metadata={"source": "design", "spacing": spacing})


def reference_from_design(model: DesignModel, spacing: float = 0.02, seed: int = 0) -> Reference:
    """Sample a :class:`DesignModel` into a :class:`Reference`."""
    cloud = sample_mesh(model.mesh, spacing, seed)
    counts = np.bincount(cloud.fields["element_id"], minlength=max(model.element_table(), default=-1) + 1)
    elements = {}
    for e in model.elements:
        elements[int(e["id"])] = {**e, "points": int(counts[e["id"]]) if e["id"] < len(counts) else 0}
    return Reference(cloud, elements, model.source, float(spacing), dict(model.unmapped))


def _read_design_model(path: Path, units: str | None, default_class: str | int | None) -> DesignModel | None:
    suffix = path.suffix.lower()
    if suffix in MESH_SUFFIXES and (suffix != ".ply" or _ply_has_faces(path)):  # a PLY may be a point cloud
        return read_mesh_design(path, units=units, default_class=default_class)
    if suffix == ".urdf":
        from ._urdf_source import read_urdf_design

        return read_urdf_design(path, units=units)
    if suffix in (".sdf", ".world"):
        from ._urdf_source import read_sdf_design

        return read_sdf_design(path, units=units)
    if suffix == ".ifc":
        from ._ifc_source import read_ifc_design

        return read_ifc_design(path)
    return None


def _ply_has_faces(path: Path) -> bool:
    try:
        with open(path, "rb") as fh:
            head = fh.read(4096)
    except OSError as exc:
        raise ReadError(f"cannot open: {exc.strerror}", path) from None
    end = head.find(b"end_header")
    for line in head[: end if end >= 0 else len(head)].splitlines():
        parts = line.split()
        if len(parts) == 3 and parts[0] == b"element" and parts[1] == b"face":
            return parts[2] != b"0"
    return False


def load_reference(
    path: Any, *, spacing: float = 0.02, units: str | None = None, default_class: str | int | None = None,
    seed: int = 0, element_voxel: float = 0.1,
) -> Reference:
    """Load any design source as a :class:`Reference` (see the module doc).

    ``spacing``: sampling spacing for mesh / URDF / SDF / IFC sources (metres). ``units``:
    the mesh files' length unit when the file does not say (``'mm'`` for most SolidWorks
    exports). ``element_voxel``: for a labelled cloud without ``element_id``, points of one
    class whose ``element_voxel`` voxels touch form one element.
    """
    path = Path(path)
    if not path.exists():
        raise ReadError("no such file or folder; check the path", path)
    model = _read_design_model(path, units, default_class)
    if model is not None:
        if not len(model.mesh):
            raise ReadError("the design has no surfaces to sample (no element with geometry)", path)
        return reference_from_design(model, spacing, seed)
    from ..io import read

    cloud = read(path)
    return reference_from_cloud(cloud, path, element_voxel)


def reference_from_cloud(cloud: PointCloud, path: Any = None, element_voxel: float = 0.1) -> Reference:
    """A labelled cloud as a reference: ``element_id`` kept or made from connected components."""
    if cloud.label is None:
        raise MissingField("a reference cloud needs per-point class labels (a 'label' or 'classification' "
                           "field); sample a mesh / IFC design instead, or label the cloud first", path)
    label = np.asarray(cloud.label, np.uint8)
    if "element_id" in cloud.fields:
        eid = np.asarray(cloud.fields["element_id"], np.int64)
    else:
        eid = np.full(len(cloud), -1, np.int64)
        nxt = 0
        for c in np.unique(label):
            m = np.flatnonzero(label == c)
            comp = voxel_components(cloud.xyz[m], element_voxel)
            eid[m] = comp + nxt
            nxt += int(comp.max()) + 1 if len(comp) else 0
    if len(eid) and eid.min() < 0:
        raise ReadError("element_id holds negative values; element ids must be >= 0", path)
    table = _elements_json(path)
    fields = {"label": label, "element_id": eid.astype(np.int32)}
    if "normal" in cloud.fields:
        fields["normal"] = np.asarray(cloud.fields["normal"], np.float32)
    ref = PointCloud(cloud.xyz, cloud.offset, fields=fields, schema="s3dis", metadata={"source": str(path)})
    counts = np.bincount(eid, minlength=int(eid.max()) + 1 if len(eid) else 0)
    elements: dict[int, dict[str, Any]] = {}
    for i in np.flatnonzero(counts):
        lab = np.bincount(label[eid == i]).argmax()
        row = dict(table.get(int(i), {}))
        row.setdefault("class", int(lab))
        row.setdefault("name", f"{S3DIS.name_of(int(lab)) if lab != IGNORE else 'unlabelled'} {int(i)}")
        row.setdefault("kind", "cloud")
        row["class_name"] = S3DIS.name_of(int(row["class"])) if int(row["class"]) != IGNORE else "unmapped"
        elements[int(i)] = {"id": int(i), **row, "points": int(counts[i])}
    spacing = cloud.metadata.get("spacing") if isinstance(cloud.metadata, dict) else None
    return Reference(ref, elements, str(path) if path is not None else "cloud",
                     float(spacing) if isinstance(spacing, (int, float)) else None)


def _elements_json(path: Any) -> dict[int, dict[str, Any]]:
    """Rows of ``<stem>.elements.json`` beside a design cloud (the simulator writes one), by id."""
    if path is None:
        return {}
    p = Path(path)
    side = p.with_name(p.name.split(".")[0] + ".elements.json")
    if not side.is_file():
        return {}
    try:
        data = json.loads(side.read_text())
        rows = data["elements"]
        return {int(r["id"]): {k: v for k, v in r.items() if k != "id"} for r in rows}
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise ReadError(f"cannot read the elements table: {exc}", side) from None


def save_reference(ref: Reference, dest: Any) -> None:
    """Write the reference cloud (any writable format; ``.npy`` is the seed's) and its elements table
    as ``<stem>.elements.json`` beside it."""
    from ..core._atomic import atomic_path
    from ..io import write

    dest = Path(dest)
    write(ref.cloud, dest)
    side = dest.with_name(dest.name.split(".")[0] + ".elements.json")
    with atomic_path(side) as tmp:
        tmp.write_text(json.dumps({"source": ref.source, "spacing": ref.spacing, "schema": "s3dis",
                                   "unmapped": ref.unmapped, "elements": list(ref.elements.values())}, indent=1))
