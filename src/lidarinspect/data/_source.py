"""Where scenes come from (a manifest, a dataset folder, an S3DIS tree) and what a scene holds in memory.

A *scene source* is anything with ``kind``, ``schema``, ``scenes``, ``split(name)`` and
``read_cloud(entry)``: :class:`~lidarinspect.io.manifest.Manifest` and
:class:`~lidarinspect.data.s3dis.S3DISFolder` both are. :func:`as_source` turns a path into one.

Shapes:
    Scene.xyz: (n, 3) float64 local; Scene.offset: (3,) float64; Scene.label: (n,) uint8;
    Scene.fields[name]: (n,) or (n, k).
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

import numpy as np

from ..core.errors import MissingField, ParameterError, ReadError
from ..core.pointcloud import PointCloud
from ..core.schema import get_schema
from ..io.manifest import MANIFEST_NAME, SceneEntry, read_manifest

__all__ = ["SceneSource", "Scene", "as_source", "load_scene", "field_percentile"]


@runtime_checkable
class SceneSource(Protocol):
    """What the datasets need of a collection of labelled scenes."""

    kind: str
    schema: str

    @property
    def scenes(self) -> list[SceneEntry]: ...

    def split(self, name: str) -> list[SceneEntry]: ...

    def read_cloud(self, entry: SceneEntry) -> PointCloud: ...


def as_source(obj: Any) -> SceneSource:
    """A scene source from a Manifest / S3DISFolder (returned as is), a manifest path or a folder.

    A folder with ``manifest.json`` is read as a dataset; a folder with ``Area_*``
    sub-folders (or an ``Area_N`` folder) is indexed as S3DIS with the default test area 5.
    """
    if isinstance(obj, SceneSource):
        return obj
    if not isinstance(obj, (str, os.PathLike)):
        raise ParameterError(
            f"expected a Manifest, an S3DISFolder or a dataset path, got {type(obj).__name__}"
        )
    path = Path(obj)
    if path.is_file() or (path / MANIFEST_NAME).is_file():
        return read_manifest(path)
    if path.is_dir() and (path.name.startswith("Area_") or any(path.glob("Area_*"))):
        from .s3dis import S3DISFolder

        return S3DISFolder(path)
    raise ReadError(
        f"neither a dataset folder (with {MANIFEST_NAME}) nor an S3DIS tree (Area_*/<room>/Annotations/)",
        path,
    )


@dataclass
class Scene:
    """The arrays of one scene that a dataset needs, plus its bounds."""

    id: str
    xyz: np.ndarray
    offset: np.ndarray
    label: np.ndarray
    fields: dict[str, np.ndarray] = field(default_factory=dict)
    lo: np.ndarray = field(default_factory=lambda: np.zeros(3))
    hi: np.ndarray = field(default_factory=lambda: np.zeros(3))
    extra: dict[str, Any] = field(default_factory=dict)

    def __len__(self) -> int:
        return int(self.xyz.shape[0])


def load_scene(
    source: SceneSource, entry: SceneEntry, need: tuple[str, ...], optional: tuple[str, ...] = ()
) -> Scene:
    """Read a scene's cloud and keep xyz, label and the fields in ``need`` (+ ``optional`` if present).

    Labels are checked against the dataset's schema when that schema is registered. Clouds
    with NaN/inf coordinates are refused by the reader (``NonFiniteError``), so every index
    refers to the cloud as stored.
    """
    cloud = source.read_cloud(entry)
    where = cloud.source or entry.cloud
    missing = [n for n in ("label", *need) if n not in cloud.fields]
    if missing:
        have = ", ".join(sorted(cloud.fields)) or "no fields"
        raise MissingField(
            f"scene '{entry.id}' needs field(s) {missing} but its cloud has {have}", where
        )
    try:
        schema = get_schema(source.schema)
    except ParameterError:
        schema = None
    label = cloud.fields["label"]
    if schema is not None:
        schema.validate_labels(label, where)
    if len(cloud) == 0:
        raise ReadError(f"scene '{entry.id}' has no points", where)
    keep = {n: cloud.fields[n] for n in (*need, *optional) if n in cloud.fields}
    return Scene(
        entry.id,
        cloud.xyz,
        cloud.offset.copy(),
        label,
        keep,
        cloud.xyz.min(axis=0),
        cloud.xyz.max(axis=0),
    )


def field_percentile(source: Any, split: str, name: str, q: float = 99.0, max_scenes: int = 8) -> float | None:
    """The ``q``-th percentile of field ``name`` over up to ``max_scenes`` scenes of ``split`` spread
    evenly through it (None if the split has no scenes or they lack the field): the scale a
    model trained on that field expects, recorded in its contract."""
    src = as_source(source)
    entries = src.split(split)
    if not entries:
        return None
    pick = np.unique(np.linspace(0, len(entries) - 1, min(max_scenes, len(entries))).round().astype(int))
    values = []
    for i in pick:
        cloud = src.read_cloud(entries[i])
        if name not in cloud.fields:
            return None
        values.append(np.asarray(cloud.fields[name], np.float64).ravel())
    return float(np.percentile(np.concatenate(values), q))
