"""Design models from IFC files (IFC2X3, IFC4, IFC4X3), read with ifcopenshell.

Every ``IfcElement`` with a body representation becomes one element (ids 0..n-1 in file
order), triangulated in world coordinates by ``ifcopenshell.geom.iterator``. IfcOpenShell 0.8+
returns SI metres whatever the project's length unit, so no scaling is applied here; the
project unit is recorded in ``metadata`` (``units``, ``scale`` = metres per project unit).

Class mapping (S3DIS): walls and curtain walls -> wall; slabs -> floor (``ROOF`` slabs, slabs
in an IfcRoof and slabs named "ceiling" -> ceiling); roofs -> ceiling; coverings ``CEILING`` /
``FLOORING`` -> ceiling / floor; beams, columns, windows, doors -> their class; furniture ->
the furniture class its name suggests, else clutter; proxies -> the class their name
suggests. Anything else (members, plates, railings, stairs ...) stays 255 and is counted in
``unmapped`` by IFC type, unless it is a part of an aggregate that maps (the plates of a
curtain wall are wall). Openings and virtual elements are not elements.

Shapes:
    mesh.vertices: (V, 3) float64 metres
    mesh.faces: (F, 3) int64
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

from ..core.errors import MissingDependency, ReadError
from ..core.mesh import LabelledMesh
from ..core.schema import IGNORE, S3DIS
from ._design import DesignModel, class_from_name

__all__ = ["read_ifc_design", "ifc_class"]

#: IFC class -> S3DIS class name, checked with ``is_a`` in this order (subclasses first).
_BY_TYPE: tuple[tuple[str, str], ...] = (
    ("IfcCurtainWall", "wall"), ("IfcWall", "wall"), ("IfcRoof", "ceiling"), ("IfcBeam", "beam"),
    ("IfcColumn", "column"), ("IfcWindow", "window"), ("IfcDoor", "door"),
)
_FURNITURE = ("IfcFurnishingElement", "IfcFurniture", "IfcSystemFurnitureElement")
_FURNITURE_CLASSES = frozenset(S3DIS.id_of(c) for c in ("table", "chair", "sofa", "bookcase", "board"))
_NOT_ELEMENTS = ("IfcFeatureElement", "IfcVirtualElement")


def _is(entity: Any, *classes: str) -> bool:
    """``is_a`` for any of ``classes`` (a class the schema lacks, e.g. IfcFurniture in IFC2X3, is False)."""
    return any(entity.is_a(c) for c in classes)


def ifc_class(element: Any) -> int:
    """The S3DIS class id of an IFC element (see the module docstring), or 255."""
    import ifcopenshell.util.element as ue

    name = str(getattr(element, "Name", None) or "")
    predefined = (ue.get_predefined_type(element) or "").upper()
    if _is(element, "IfcSlab"):
        parent = ue.get_aggregate(element)
        roof = predefined == "ROOF" or (parent is not None and _is(parent, "IfcRoof"))
        return S3DIS.id_of("ceiling" if roof or "ceiling" in name.lower() else "floor")
    if _is(element, "IfcCovering"):
        return {"CEILING": S3DIS.id_of("ceiling"), "FLOORING": S3DIS.id_of("floor")}.get(predefined, IGNORE)
    for ifc, cls in _BY_TYPE:
        if _is(element, ifc):
            return S3DIS.id_of(cls)
    if _is(element, *_FURNITURE):
        type_obj = ue.get_type(element)
        for text in (name, getattr(element, "ObjectType", None), getattr(type_obj, "Name", None)):
            cid = class_from_name(str(text or ""))
            if cid in _FURNITURE_CLASSES:
                return cid
        return S3DIS.id_of("clutter")
    if _is(element, "IfcBuildingElementProxy"):
        return class_from_name(name or str(getattr(element, "ObjectType", None) or ""))
    parent = ue.get_aggregate(element)
    if parent is not None and _is(parent, "IfcElement"):
        return ifc_class(parent)
    return IGNORE


def _import() -> Any:
    try:
        import ifcopenshell
        import ifcopenshell.geom
        import ifcopenshell.util.element
        import ifcopenshell.util.unit
    except ImportError:
        raise MissingDependency("ifcopenshell", "progress", "reading IFC designs") from None
    return ifcopenshell


def _open(ifcopenshell: Any, path: Path) -> Any:
    if not path.is_file():
        raise ReadError("IFC file not found", path)
    try:
        with open(path, "rb") as fh:
            head = fh.read(64)
            fh.seek(max(0, path.stat().st_size - 4096))
            tail = fh.read()
    except OSError as exc:
        raise ReadError(f"cannot read IFC file ({exc.strerror})", path) from None
    if head.lstrip().startswith(b"ISO-10303-21") and b"END-ISO-10303-21" not in tail:
        raise ReadError("truncated IFC file (no END-ISO-10303-21; at the end)", path)
    try:
        return ifcopenshell.open(str(path))
    except ifcopenshell.Error as exc:
        raise ReadError(f"not a readable IFC file ({exc})", path) from None
    except (OSError, ValueError, RuntimeError) as exc:
        raise ReadError(f"cannot read IFC file ({exc})", path) from None


def _shapes(ifcopenshell: Any, model: Any, elements: list[Any], path: Path) -> dict[int, tuple[np.ndarray, np.ndarray]]:
    """Step id -> ((V, 3) world vertices in metres, (F, 3) faces) for elements with geometry."""
    settings = ifcopenshell.geom.settings()
    settings.set("use-world-coords", True)
    out: dict[int, tuple[np.ndarray, np.ndarray]] = {}
    if not elements:
        return out
    try:
        it = ifcopenshell.geom.iterator(settings, model, max(1, min(os.cpu_count() or 1, 8)), include=elements)
        if not it.initialize():
            return out
        while True:
            shape = it.get()
            v = np.asarray(shape.geometry.verts, np.float64).reshape(-1, 3)
            f = np.asarray(shape.geometry.faces, np.int64).reshape(-1, 3)
            if len(f) and np.isfinite(v).all():
                out[int(shape.id)] = (v, f)
            if not it.next():
                break
    except (RuntimeError, ValueError) as exc:
        raise ReadError(f"IFC geometry could not be built ({exc})", path) from None
    return out


def read_ifc_design(path: str | os.PathLike[str]) -> DesignModel:
    """A :class:`DesignModel` (metres) from an IFC file, one element per ``IfcElement`` with geometry.

    Element rows carry ``global_id``, ``ifc_type``, ``name`` (the IFC Name) and ``kind`` (the
    IFC type). ``metadata``: ``schema``, ``units`` / ``scale`` (project length unit, metres per
    unit), ``no_geometry`` (elements skipped for lack of geometry).
    """
    p = Path(path)
    ifcopenshell = _import()
    model = _open(ifcopenshell, p)
    try:
        candidates = [e for e in model.by_type("IfcElement") if not _is(e, *_NOT_ELEMENTS)]
        scale = float(ifcopenshell.util.unit.calculate_unit_scale(model))
    except RuntimeError as exc:
        raise ReadError(f"not a usable IFC model ({exc})", p) from None
    candidates.sort(key=lambda e: e.id())
    shapes = _shapes(ifcopenshell, model, candidates, p)

    meshes: list[LabelledMesh] = []
    elements: list[dict[str, Any]] = []
    unmapped: dict[str, int] = {}
    for ent in candidates:
        if ent.id() not in shapes:
            continue
        eid, cls, ifc_type = len(elements), ifc_class(ent), ent.is_a()
        if cls == IGNORE:
            unmapped[ifc_type] = unmapped.get(ifc_type, 0) + 1
        name = str(ent.Name) if ent.Name else ""
        v, f = shapes[ent.id()]
        meshes.append(LabelledMesh(v, f, cls, eid, {eid: name or ent.GlobalId}))
        elements.append({"id": eid, "class": cls, "name": name, "kind": ifc_type, "ifc_type": ifc_type,
                         "global_id": str(ent.GlobalId), "step_id": int(ent.id())})
    unit_name = {1.0: "m", 0.001: "mm", 0.01: "cm", 0.0254: "in", 0.3048: "ft"}.get(round(scale, 6), f"{scale:g} m")
    meta = {"schema": model.schema, "units": unit_name, "scale": scale,
            "no_geometry": len(candidates) - len(elements)}
    return DesignModel(LabelledMesh.merge(meshes), elements, str(p), units=unit_name,
                       unmapped=unmapped, metadata=meta)
