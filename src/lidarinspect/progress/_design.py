"""The design model every source becomes: a labelled mesh plus an elements table.

A :class:`DesignModel` is what a mesh file, a URDF / SDF scene or an IFC model turns into:
one :class:`~lidarinspect.core.mesh.LabelledMesh` (face ``label`` = S3DIS class id, face
``element`` = element id) in metres, and one row per element (id, class, name, kind, source
type, area). :func:`class_from_name` maps a free-text name ("Wall-03", "office_chair_2") to
an S3DIS class by keyword, as mesh and URDF sources carry only names.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..core.mesh import LabelledMesh
from ..core.schema import IGNORE, S3DIS

__all__ = ["DesignModel", "class_from_name", "UNITS", "unit_scale"]

#: Keywords (lower case, matched as whole words or word prefixes) → S3DIS class name. First match wins.
_KEYWORDS: tuple[tuple[str, str], ...] = (
    ("ceiling", "ceiling"), ("roof", "ceiling"), ("floor", "floor"), ("slab", "floor"), ("ground", "floor"),
    ("wall", "wall"), ("partition", "wall"), ("beam", "beam"), ("girder", "beam"), ("joist", "beam"),
    ("column", "column"), ("pillar", "column"), ("post", "column"), ("window", "window"), ("glazing", "window"),
    ("door", "door"), ("table", "table"), ("desk", "table"), ("chair", "chair"), ("seat", "chair"),
    ("stool", "chair"), ("sofa", "sofa"), ("couch", "sofa"), ("bookcase", "bookcase"), ("shelf", "bookcase"),
    ("shelves", "bookcase"), ("cabinet", "bookcase"), ("board", "board"), ("whiteboard", "board"),
    ("clutter", "clutter"), ("box", "clutter"), ("bin", "clutter"),
)

#: Length units → metres per unit.
UNITS = {"m": 1.0, "metre": 1.0, "meter": 1.0, "meters": 1.0, "metres": 1.0, "cm": 0.01, "mm": 0.001,
         "millimeter": 0.001, "millimetre": 0.001, "millimeters": 0.001, "in": 0.0254, "inch": 0.0254,
         "inches": 0.0254, "ft": 0.3048, "foot": 0.3048, "feet": 0.3048}


def unit_scale(units: str) -> float:
    """Metres per ``units`` (``'mm'`` → 0.001); ParameterError for an unknown unit."""
    from ..core.errors import ParameterError

    key = str(units).strip().lower()
    if key not in UNITS:
        raise ParameterError(f"unknown length unit {units!r}; use one of m, cm, mm, in, ft")
    return UNITS[key]


def class_from_name(name: str) -> int:
    """The S3DIS class id a name suggests (``'Wall_03'`` → 2), or 255 (IGNORE) when none does."""
    words = [w for w in re.split(r"[^a-z]+", re.sub(r"([a-z])([A-Z])", r"\1 \2", str(name)).lower()) if w]
    for key, cls in _KEYWORDS:
        if any(w == key or (w.startswith(key) and len(key) >= 4) for w in words):
            return S3DIS.id_of(cls)
    return IGNORE


@dataclass
class DesignModel:
    """A design in metres: labelled mesh + elements table + what could not be mapped.

    ``elements``: one dict per element id in ``mesh.element`` with keys ``id``, ``class``
    (S3DIS id, 255 = unmapped), ``class_name``, ``name``, ``kind`` (the source's type, e.g.
    ``'IfcWall'``, ``'link'``, ``'mesh'``) and ``area`` (m²). ``unmapped``: source type or
    name → number of elements that got no class (they keep label 255 and are reported).
    """

    mesh: LabelledMesh
    elements: list[dict[str, Any]]
    source: str
    units: str = "m"
    unmapped: dict[str, int] = field(default_factory=dict)
    metadata: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        areas = np.bincount(self.mesh.element, weights=self.mesh.face_areas(),
                            minlength=max([e["id"] for e in self.elements], default=-1) + 1) if len(self.mesh) else None
        for e in self.elements:
            e.setdefault("class_name", S3DIS.name_of(e["class"]) if e["class"] != IGNORE else "unmapped")
            if "area" not in e and areas is not None:
                e["area"] = round(float(areas[e["id"]]), 6)

    def __repr__(self) -> str:
        return (f"DesignModel(source={self.source!r}, elements={len(self.elements)}, faces={len(self.mesh)}, "
                f"unmapped={sum(self.unmapped.values())})")

    def element_table(self) -> dict[int, dict[str, Any]]:
        return {int(e["id"]): e for e in self.elements}
