"""Labelled triangle meshes: every triangle carries a class id and an element id.

A scene is one :class:`LabelledMesh`; ``label[f]`` is the class of triangle ``f``
(255 = clutter / not a class of the schema) and ``element[f]`` the physical object it
belongs to (this dropper, that wall), so a ray hit tells both at once.

Shapes:
    vertices: (V, 3) float64
    faces: (F, 3) int64
    label: (F,) uint8
    element: (F,) int32
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .errors import PointCloudError

__all__ = ["LabelledMesh", "triangle_geometry", "sample_triangles"]


@dataclass
class LabelledMesh:
    """Triangles with a class id and an element id per face."""

    vertices: np.ndarray
    faces: np.ndarray
    label: np.ndarray
    element: np.ndarray
    names: dict[int, str] = field(default_factory=dict)  # element id -> description (optional)

    def __post_init__(self) -> None:
        self.vertices = np.asarray(self.vertices, dtype=np.float64).reshape(-1, 3)
        self.faces = np.asarray(self.faces, dtype=np.int64).reshape(-1, 3)
        n = len(self.faces)
        self.label = np.broadcast_to(np.asarray(self.label, dtype=np.uint8), (n,)).copy()
        self.element = np.broadcast_to(np.asarray(self.element, dtype=np.int32), (n,)).copy()
        if n and (self.faces.min() < 0 or self.faces.max() >= len(self.vertices)):
            raise PointCloudError(f"faces index vertices 0..{len(self.vertices) - 1}, got {self.faces.min()}..{self.faces.max()}")

    @classmethod
    def empty(cls) -> LabelledMesh:
        return cls(np.empty((0, 3)), np.empty((0, 3), np.int64), np.empty(0, np.uint8), np.empty(0, np.int32))

    @classmethod
    def merge(cls, meshes: Sequence[LabelledMesh]) -> LabelledMesh:
        """One mesh from many (face indices shifted, labels and element ids kept)."""
        meshes = [m for m in meshes if len(m.faces)]
        if not meshes:
            return cls.empty()
        starts = np.cumsum([0] + [len(m.vertices) for m in meshes[:-1]])
        names: dict[int, str] = {}
        for m in meshes:
            names.update(m.names)
        return cls(
            np.concatenate([m.vertices for m in meshes]),
            np.concatenate([m.faces + s for m, s in zip(meshes, starts, strict=True)]),
            np.concatenate([m.label for m in meshes]),
            np.concatenate([m.element for m in meshes]),
            names,
        )

    def __len__(self) -> int:
        return len(self.faces)

    def __repr__(self) -> str:
        return f"LabelledMesh(faces={len(self.faces)}, vertices={len(self.vertices)}, elements={len(np.unique(self.element))})"

    def transformed(self, rotation: Any = None, translation: Any = None) -> LabelledMesh:
        """A copy with vertices ``v @ rotation.T + translation``."""
        v = self.vertices
        if rotation is not None:
            v = v @ np.asarray(rotation, np.float64).T
        if translation is not None:
            v = v + np.asarray(translation, np.float64)
        return LabelledMesh(v, self.faces, self.label, self.element, dict(self.names))

    def select(self, faces: np.ndarray) -> LabelledMesh:
        """The sub-mesh of the faces where ``faces`` (bool mask or indices) is set (vertices compacted)."""
        f = self.faces[faces]
        used, inverse = np.unique(f, return_inverse=True)
        return LabelledMesh(self.vertices[used], inverse.reshape(-1, 3), self.label[faces], self.element[faces], dict(self.names))

    def without_elements(self, elements: Any) -> LabelledMesh:
        """The mesh with every face of the given element ids removed."""
        return self.select(~np.isin(self.element, np.asarray(list(elements), np.int32)))

    @property
    def bounds(self) -> np.ndarray:
        """(2, 3) min / max corner."""
        if not len(self.vertices):
            return np.zeros((2, 3))
        return np.stack([self.vertices.min(0), self.vertices.max(0)])

    def face_areas(self) -> np.ndarray:
        tri = self.vertices[self.faces]
        return 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)

    def to_trimesh(self) -> Any:
        """A ``trimesh.Trimesh`` with ``label`` / ``element`` as face attributes (trimesh imported lazily)."""
        import trimesh

        m = trimesh.Trimesh(self.vertices, self.faces, process=False)
        m.face_attributes["label"] = self.label
        m.face_attributes["element"] = self.element
        return m

    def save_npz(self, path: Any) -> None:
        np.savez_compressed(path, vertices=self.vertices, faces=self.faces, label=self.label, element=self.element)

    @classmethod
    def load_npz(cls, path: Any) -> LabelledMesh:
        with np.load(path, allow_pickle=False) as z:
            return cls(z["vertices"], z["faces"], z["label"], z["element"])


def triangle_geometry(tri: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Area and unit normal (right-hand rule) of each triangle.

    Shapes:
        tri: (k, 3, 3) → area (k,), normal (k, 3)
    """
    cross = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    area = 0.5 * np.linalg.norm(cross, axis=1)
    return area, cross / np.maximum(2 * area[:, None], 1e-12)


def sample_triangles(tri: np.ndarray, area: np.ndarray, spacing: float, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Area-uniform random points, expected density 1 / spacing² (a triangle of area a gets
    floor(a / spacing² + u) points), and the triangle each lies on.

    Shapes:
        tri: (k, 3, 3); area: (k,) (0 to skip a triangle) → points (n, 3), face (n,) int
    """
    count = np.floor(area / spacing**2 + rng.random(len(area))).astype(np.int64)
    face = np.repeat(np.arange(len(count)), count)
    u, v = rng.random(len(face)), rng.random(len(face))
    flip = u + v > 1
    u[flip], v[flip] = 1 - u[flip], 1 - v[flip]
    v0 = tri[face, 0]
    return v0 + u[:, None] * (tri[face, 1] - v0) + v[:, None] * (tri[face, 2] - v0), face
