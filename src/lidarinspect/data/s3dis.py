"""A real S3DIS tree (``Area_N/<room>/Annotations/*.txt``) seen as a dataset of rooms.

:class:`S3DISFolder` indexes the rooms without parsing them and serves them to
:class:`~lidarinspect.data.blocks.RoomBlocks` like a manifest does: areas become splits
(the usual protocol trains on areas 1, 2, 3, 4, 6 and tests on area 5). Rooms are read
with :func:`lidarinspect.io.s3dis.read_s3dis_room`; with ``cache_dir`` each converted room
is saved as ``<area>__<room>.npz`` and re-used while its annotation files are unchanged
(same names, sizes and modification times), so the text is parsed once.

>>> rooms = S3DISFolder("Stanford3dDataset_v1.2_Aligned_Version", test_area=5, cache_dir="cache")  # doctest: +SKIP
>>> RoomBlocks(rooms, "train")                                                                     # doctest: +SKIP
"""

from __future__ import annotations

import hashlib
import os
import re
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from ..core._atomic import atomic_path
from ..core.errors import ParameterError, ReadError, WriteError
from ..core.pointcloud import PointCloud
from ..io.manifest import Manifest, SceneEntry
from ..io.s3dis import read_s3dis_room

__all__ = ["S3DISFolder"]

_AREA = re.compile(r"^Area_(\d+)$")
_CACHE_VERSION = 1


def _natural(text: str) -> list[Any]:
    return [int(t) if t.isdigit() else t for t in re.split(r"(\d+)", text)]


def _fingerprint(room: Path) -> str:
    """A hash of the names, sizes and mtimes of a room's annotation files."""
    h = hashlib.sha256(f"v{_CACHE_VERSION}".encode())
    for p in sorted((room / "Annotations").glob("*.txt")):
        st = p.stat()
        h.update(f"{p.name}\0{st.st_size}\0{st.st_mtime_ns}\n".encode())
    return h.hexdigest()


class S3DISFolder:
    """The rooms of an S3DIS root (or of one ``Area_N`` folder) with area-based splits.

    Args:
        root: folder holding ``Area_1`` … ``Area_6`` (or one ``Area_N`` folder).
        areas: area numbers to index (default: every area found).
        test_area: rooms of this area form the 'test' split (None: no test split).
        val_area: rooms of this area form the 'val' split (None: no val split).
        cache_dir: folder for converted rooms (.npz); created if missing. None: no cache.
        on_bad_line: 'error' or 'skip' for malformed text lines (see the S3DIS reader).

    Every other indexed area is 'train'.
    """

    kind = "building"
    schema = "s3dis"

    def __init__(
        self, root: str | os.PathLike, areas: Any = None, test_area: int | None = 5,
        val_area: int | None = None, cache_dir: str | os.PathLike | None = None,
        on_bad_line: str = "error",
    ) -> None:
        self.root = Path(root)
        if not self.root.is_dir():
            raise ReadError("no such folder; pass the S3DIS root holding Area_1 ... Area_6", self.root)
        found = {int(m.group(1)): p for p in ([self.root] if _AREA.match(self.root.name) else self.root.iterdir())
                 if p.is_dir() and (m := _AREA.match(p.name))}
        if areas is not None:
            wanted = {int(a) for a in areas}
            if unknown := sorted(wanted - set(found)):
                raise ReadError(f"areas {unknown} not found; this tree has areas {sorted(found)}", self.root)
            found = {a: p for a, p in found.items() if a in wanted}
        if test_area is not None and val_area is not None and test_area == val_area:
            raise ParameterError(f"S3DISFolder: test_area and val_area must differ, both are {test_area}")
        self.test_area, self.val_area = test_area, val_area
        self.cache_dir = None if cache_dir is None else Path(cache_dir)
        self.on_bad_line = on_bad_line
        self._scenes: list[SceneEntry] = []
        for area in sorted(found):
            split = "test" if area == test_area else "val" if area == val_area else "train"
            rooms = sorted((p for p in found[area].iterdir() if (p / "Annotations").is_dir()),
                           key=lambda p: _natural(p.name))
            for room in rooms:
                rel = os.path.relpath(room, self.root)
                self._scenes.append(SceneEntry(
                    f"{found[area].name}/{room.name}", rel, split,
                    meta={"area": found[area].name, "room": room.name}))
        if not self._scenes:
            raise ReadError("no S3DIS rooms found (expected Area_*/<room>/Annotations/)", self.root)

    @property
    def scenes(self) -> list[SceneEntry]:
        return list(self._scenes)

    def split(self, name: str) -> list[SceneEntry]:
        return self.to_manifest().split(name)

    def to_manifest(self) -> Manifest:
        """The rooms as a Manifest (kind 'building', schema 's3dis') rooted at the S3DIS root."""
        return Manifest(self.kind, self.schema, list(self._scenes), {"source": "S3DIS"}, root=self.root)

    def _cache_path(self, entry: SceneEntry) -> Path:
        assert self.cache_dir is not None
        return self.cache_dir / (entry.id.replace("/", "__") + ".npz")

    def read_cloud(self, entry: SceneEntry) -> PointCloud:
        """The room's labelled cloud, from the cache when it is up to date."""
        room = self.root / entry.cloud
        if self.cache_dir is None:
            return read_s3dis_room(room, on_bad_line=self.on_bad_line)
        stamp = _fingerprint(room)
        path = self._cache_path(entry)
        cloud = self._load_cached(path, stamp, room)
        if cloud is None:
            cloud = read_s3dis_room(room, on_bad_line=self.on_bad_line)
            self._save_cached(cloud, path, stamp)
        return cloud

    def _load_cached(self, path: Path, stamp: str, room: Path) -> PointCloud | None:
        if not path.is_file():
            return None
        try:
            with np.load(path) as z:
                if str(z["stamp"]) != stamp:
                    return None
                fields = {k: z[k] for k in ("rgb", "label", "element_id")}
                xyz, offset = z["xyz"], z["offset"]
        except (OSError, KeyError, ValueError, EOFError, zipfile.BadZipFile):
            return None  # a damaged cache entry is rebuilt
        meta = {"area": room.parent.name, "room": room.name}
        return PointCloud(xyz, offset, fields=fields, schema="s3dis", source=str(room), metadata=meta)

    def _save_cached(self, cloud: PointCloud, path: Path, stamp: str) -> None:
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise WriteError(f"cannot create the cache folder: {exc.strerror or exc}", path.parent) from None
        with atomic_path(path) as tmp, open(tmp, "wb") as fh:
            np.savez(fh, xyz=cloud.xyz, offset=cloud.offset, stamp=np.array(stamp),
                     **{k: cloud.fields[k] for k in ("rgb", "label", "element_id")})

    def __len__(self) -> int:
        return len(self._scenes)

    def __repr__(self) -> str:
        counts = self.to_manifest().counts()
        return f"S3DISFolder({str(self.root)!r}, rooms={len(self)}, splits={counts})"
