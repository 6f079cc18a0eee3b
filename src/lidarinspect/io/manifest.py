"""The dataset manifest: ``manifest.json`` in a dataset folder, listing its labelled scenes.

``lidarinspect simulate`` writes it; a user can write one by hand for their own labelled
files. Layout (version 1)::

    {"format": "lidarinspect-dataset", "version": 1,
     "kind": "catenary" | "building" | "custom", "schema": "catenary" | "s3dis" | ...,
     "scenes": [{"id": "cat-0007", "seed": 7, "split": "train", "cloud": "cat-0007.laz",
                 "frames": "cat-0007.frames.npz", "design": ..., "truth": ..., "params": ...,
                 "points": 123456, "length_m": 120.0, "meta": {...}}, ...],
     "generator": {...}}

Required per scene: ``id``, ``cloud`` (a labelled cloud in any readable format, path
relative to the folder) and ``split`` (or a ``seed``, from which :func:`split_for_seed`
derives it). ``frames``, ``design`` and ``truth`` are optional relative paths; ``params``
is a relative path or an inline dict; ``points`` (``null`` = unknown), ``length_m`` and
``rooms`` are optional numbers; unknown keys are kept and written back.

Splits are stable: :func:`split_for_seed` hashes the seed with SHA-256, so a scene's split
depends on its seed alone and train/val/test never share a seed, whatever the run order.

:func:`update_manifest` merges a second run into an existing folder under an advisory
``flock`` on the folder (POSIX), so parallel runs into one folder do not lose scenes.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import math
import os
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from numbers import Integral, Real
from pathlib import Path
from typing import Any

from ..core._atomic import atomic_path
from ..core.errors import ParameterError, ReadError, SchemaMismatch, WriteError
from ..core.pointcloud import PointCloud

__all__ = [
    "FORMAT",
    "VERSION",
    "KINDS",
    "SPLITS",
    "MANIFEST_NAME",
    "SceneEntry",
    "Manifest",
    "split_for_seed",
    "read_manifest",
    "write_manifest",
    "update_manifest",
]

FORMAT = "lidarinspect-dataset"
VERSION = 1
KINDS = ("catenary", "building", "custom")
SPLITS = ("train", "val", "test")
MANIFEST_NAME = "manifest.json"
_FILE_KEYS = ("cloud", "frames", "design", "truth", "params")
_KNOWN = ("id", "seed", "split", "cloud", "frames", "design", "truth", "params", "points",
          "length_m", "rooms", "meta")


def split_for_seed(seed: int, ratios: Sequence[float] = (0.7, 0.15, 0.15)) -> str:
    """The split ('train', 'val' or 'test') of the scene made from ``seed``.

    ``u = int.from_bytes(sha256(str(seed).encode('ascii')).digest()[:8], 'big') / 2**64``
    falls in [0, 1); the split is the first whose cumulative share of ``ratios``
    (normalised to sum 1) exceeds ``u``. Same seed, same split, in every process.
    """
    if isinstance(seed, bool) or not isinstance(seed, Integral):
        raise ParameterError(f"split_for_seed: seed must be an integer, got {seed!r}")
    shares = list(ratios) if isinstance(ratios, Sequence) and not isinstance(ratios, str) else []
    if len(shares) != 3 or any(
        isinstance(r, bool) or not isinstance(r, Real) or not math.isfinite(r) or r < 0
        for r in shares
    ) or sum(shares) <= 0:
        raise ParameterError(
            f"split ratios must be three non-negative numbers (train, val, test), got {ratios!r}"
        )
    digest = hashlib.sha256(str(int(seed)).encode("ascii")).digest()
    u = int.from_bytes(digest[:8], "big") / 2**64
    total, acc = float(sum(shares)), 0.0
    for name, share in zip(SPLITS, shares, strict=True):
        acc += share / total
        if share > 0 and u < acc:
            return name
    return next(n for n, s in zip(reversed(SPLITS), reversed(shares), strict=True) if s > 0)


def _opt_str(name: str, value: Any) -> str | None:
    if value is not None and (not isinstance(value, str) or not value):
        raise ParameterError(f"'{name}' must be a non-empty string (a relative path), got {value!r}")
    return value


def _opt_int(name: str, value: Any) -> int | None:
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, Integral) or value < 0:
        raise ParameterError(f"'{name}' must be a non-negative integer or null, got {value!r}")
    return int(value)


@dataclass
class SceneEntry:
    """One scene of a dataset. Paths are relative to the manifest's folder.

    ``split`` may be left out when ``seed`` is given: it is then :func:`split_for_seed`.
    ``extra`` holds keys this version does not know (kept on a round trip).
    """

    id: str
    cloud: str
    split: str | None = None
    seed: int | None = None
    points: int | None = None
    frames: str | None = None
    design: str | None = None
    truth: str | None = None
    params: str | dict | None = None
    length_m: float | None = None
    rooms: int | None = None
    meta: dict = field(default_factory=dict)
    extra: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not isinstance(self.id, str) or not self.id:
            raise ParameterError(f"scene id must be a non-empty string, got {self.id!r}")
        if isinstance(self.seed, bool) or not (self.seed is None or isinstance(self.seed, Integral)):
            raise ParameterError(f"scene '{self.id}': seed must be an integer or null, got {self.seed!r}")
        self.seed = None if self.seed is None else int(self.seed)
        if self.split is None:
            if self.seed is None:
                raise ParameterError(f"scene '{self.id}': give a 'split' ({', '.join(SPLITS)}) or a 'seed'")
            self.split = split_for_seed(self.seed)
        if self.split not in SPLITS:
            raise ParameterError(f"scene '{self.id}': split must be one of {', '.join(SPLITS)}, got {self.split!r}")
        for key in ("cloud", "frames", "design", "truth"):
            _opt_str(key, getattr(self, key))
        if self.cloud is None:
            raise ParameterError(f"scene '{self.id}': 'cloud' (a labelled point cloud file) is required")
        if not (self.params is None or isinstance(self.params, dict)):
            _opt_str("params", self.params)
        self.points = _opt_int("points", self.points)
        self.rooms = _opt_int("rooms", self.rooms)
        if self.length_m is not None:
            if isinstance(self.length_m, bool) or not isinstance(self.length_m, Real):
                raise ParameterError(f"scene '{self.id}': length_m must be a number, got {self.length_m!r}")
            self.length_m = float(self.length_m)
        if not isinstance(self.meta, dict) or not isinstance(self.extra, dict):
            raise ParameterError(f"scene '{self.id}': meta must be a JSON object")

    def files(self) -> dict[str, str]:
        """Key -> relative path of every file this scene names (cloud, frames, design, truth, params)."""
        return {k: v for k in _FILE_KEYS if isinstance(v := getattr(self, k), str)}

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {"id": self.id, "seed": self.seed, "split": self.split, "cloud": self.cloud}
        for key in ("frames", "design", "truth", "params"):
            if getattr(self, key) is not None:
                out[key] = getattr(self, key)
        out["points"] = self.points
        for key in ("length_m", "rooms"):
            if getattr(self, key) is not None:
                out[key] = getattr(self, key)
        out["meta"] = self.meta
        out.update({k: v for k, v in self.extra.items() if k not in out})
        return out

    @classmethod
    def from_dict(cls, data: Any) -> SceneEntry:
        if not isinstance(data, dict):
            raise ParameterError(f"a scene must be a JSON object, got {type(data).__name__}")
        missing = [k for k in ("id", "cloud") if k not in data]
        if "split" not in data and data.get("seed") is None:
            missing.append("split")
        if missing:
            raise ParameterError(f"missing key(s) {missing}")
        known = {k: data[k] for k in _KNOWN if k in data}
        return cls(**known, extra={k: v for k, v in data.items() if k not in _KNOWN})


@dataclass
class Manifest:
    """A dataset: its kind, class schema, scenes and generator info; ``root`` is its folder."""

    kind: str
    schema: str
    scenes: list[SceneEntry] = field(default_factory=list)
    generator: dict = field(default_factory=dict)
    root: Path | None = field(default=None, compare=False)
    version: int = VERSION
    extra: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ParameterError(f"dataset kind must be one of {', '.join(KINDS)}, got {self.kind!r}")
        if not isinstance(self.schema, str) or not self.schema:
            raise ParameterError(f"dataset schema must be a schema name such as 'catenary', got {self.schema!r}")
        if self.version != VERSION:
            raise ParameterError(f"manifest version {self.version!r} is unknown; this lidarinspect writes {VERSION}")
        if not isinstance(self.generator, dict):
            raise ParameterError(f"'generator' must be a JSON object, got {self.generator!r}")
        self.root = None if self.root is None else Path(self.root)
        scenes, self.scenes = list(self.scenes), []
        for entry in scenes:
            self.add(entry)

    def add(self, entry: SceneEntry) -> SceneEntry:
        """Append a scene; a second scene with the same id is refused (:class:`ParameterError`)."""
        if not isinstance(entry, SceneEntry):
            raise ParameterError(f"Manifest.add needs a SceneEntry, got {type(entry).__name__}")
        if any(s.id == entry.id for s in self.scenes):
            raise ParameterError(
                f"scene id '{entry.id}' is already in the dataset; use another id (seed) or output folder"
            )
        self.scenes.append(entry)
        return entry

    def __len__(self) -> int:
        return len(self.scenes)

    def __iter__(self) -> Iterator[SceneEntry]:
        return iter(self.scenes)

    def get(self, scene_id: str) -> SceneEntry:
        for s in self.scenes:
            if s.id == scene_id:
                return s
        raise ParameterError(f"no scene '{scene_id}' in the dataset")

    def split(self, name: str) -> list[SceneEntry]:
        """The scenes of one split, in manifest order."""
        if name not in SPLITS:
            raise ParameterError(f"split must be one of {', '.join(SPLITS)}, got {name!r}")
        return [s for s in self.scenes if s.split == name]

    def counts(self) -> dict[str, int]:
        return {name: len(self.split(name)) for name in SPLITS}

    def path(self, entry: SceneEntry | str, key: str = "cloud") -> Path:
        """Where the file ``key`` of a scene lies (relative paths resolved against ``root``)."""
        entry = self.get(entry) if isinstance(entry, str) else entry
        rel = getattr(entry, key, None) if key in _FILE_KEYS else None
        if not isinstance(rel, str):
            raise ParameterError(f"scene '{entry.id}' has no '{key}' file")
        return (self.root or Path(".")) / rel

    def missing_files(self) -> list[tuple[str, str, Path]]:
        """(scene id, key, path) of every named file that does not exist."""
        return [(s.id, k, self.path(s, k)) for s in self.scenes for k in s.files() if not self.path(s, k).exists()]

    def read_cloud(self, entry: SceneEntry | str, **options: Any) -> PointCloud:
        """Read a scene's labelled cloud with :func:`lidarinspect.io.read`."""
        from ._registry import read

        return read(self.path(entry), **options)

    def to_dict(self) -> dict[str, Any]:
        out = {"format": FORMAT, "version": self.version, "kind": self.kind, "schema": self.schema,
               "scenes": [s.to_dict() for s in self.scenes], "generator": self.generator}
        out.update({k: v for k, v in self.extra.items() if k not in out})
        return out

    @classmethod
    def from_dict(cls, data: Any, root: str | os.PathLike | None = None, source: Any = None) -> Manifest:
        """Validate a parsed manifest; problems raise :class:`ReadError` naming ``source``."""
        if not isinstance(data, dict):
            raise ReadError(f"a manifest is a JSON object, got {type(data).__name__}", source)
        if data.get("format") != FORMAT:
            raise ReadError(f"not a lidarinspect dataset manifest (needs \"format\": \"{FORMAT}\")", source)
        if data.get("version") != VERSION:
            raise ReadError(
                f"unknown manifest version {data.get('version')!r}; this lidarinspect reads version "
                f"{VERSION} (upgrade lidarinspect for newer datasets)", source)
        missing = [k for k in ("kind", "schema", "scenes") if k not in data]
        if missing:
            raise ReadError(f"manifest is missing key(s) {missing}", source)
        if not isinstance(data["scenes"], list):
            raise ReadError("'scenes' must be a list of scene objects", source)
        scenes = []
        for i, item in enumerate(data["scenes"]):
            try:
                scenes.append(SceneEntry.from_dict(item))
            except (ParameterError, TypeError) as exc:
                sid = item.get("id") if isinstance(item, dict) else None
                detail = exc.detail if isinstance(exc, ParameterError) else str(exc)
                raise ReadError(f"scene {i}{f' ({sid!r})' if sid else ''}: {detail}", source) from None
        top = ("format", "version", "kind", "schema", "scenes", "generator")
        try:
            return cls(data["kind"], data["schema"], scenes, data.get("generator") or {}, root,
                       extra={k: v for k, v in data.items() if k not in top})
        except ParameterError as exc:
            raise ReadError(exc.detail, source) from None


def _manifest_path(path: str | os.PathLike) -> Path:
    p = Path(path)
    return p / MANIFEST_NAME if p.is_dir() else p


def _missing_message(missing: list[tuple[str, str, Path]]) -> str:
    shown = "; ".join(f"scene '{sid}': {key} '{p}' does not exist" for sid, key, p in missing[:5])
    more = f" (and {len(missing) - 5} more)" if len(missing) > 5 else ""
    return shown + more


def read_manifest(path: str | os.PathLike, check_files: bool = True) -> Manifest:
    """Read ``manifest.json`` (or the one in folder ``path``) and check that its scene files exist."""
    mpath = _manifest_path(path)
    if not mpath.is_file():
        raise ReadError(
            "no dataset manifest here; run 'lidarinspect simulate' into this folder or write a "
            f"{MANIFEST_NAME} (format '{FORMAT}')", mpath)
    try:
        data = json.loads(mpath.read_text(encoding="utf-8"))
    except json.JSONDecodeError as exc:
        raise ReadError(f"not valid JSON: {exc.msg} at line {exc.lineno}, column {exc.colno}", mpath) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ReadError(f"cannot read: {exc}", mpath) from None
    manifest = Manifest.from_dict(data, root=mpath.parent, source=mpath)
    if check_files and (missing := manifest.missing_files()):
        raise ReadError(_missing_message(missing), mpath)
    return manifest


def _json_default(value: Any) -> Any:
    if hasattr(value, "tolist"):  # numpy scalars and arrays
        return value.tolist()
    if isinstance(value, os.PathLike):
        return os.fspath(value)
    raise TypeError(f"{type(value).__name__} is not JSON-serialisable")


def write_manifest(manifest: Manifest, folder: str | os.PathLike, check_files: bool = True) -> Path:
    """Write ``folder/manifest.json`` atomically; returns its path.

    With ``check_files`` every scene file must already exist (write the clouds first).
    On success ``manifest.root`` is set to ``folder``.
    """
    folder = Path(folder)
    dest = folder / MANIFEST_NAME
    if check_files:
        rooted = Manifest(manifest.kind, manifest.schema, manifest.scenes, root=folder)
        if missing := rooted.missing_files():
            raise WriteError(_missing_message(missing) + "; write the scene files before the manifest", dest)
    try:
        text = json.dumps(manifest.to_dict(), indent=2, default=_json_default, allow_nan=False) + "\n"
    except (TypeError, ValueError) as exc:
        raise WriteError(f"manifest is not JSON-serialisable: {exc}", dest) from None
    with atomic_path(dest) as tmp:
        tmp.write_text(text, encoding="utf-8")
    manifest.root = folder
    return dest


def existing_ids(folder: str | os.PathLike) -> set[str]:
    """Scene ids already in the manifest of ``folder`` (empty when there is none)."""
    path = Path(folder) / MANIFEST_NAME
    return {e.id for e in read_manifest(path, check_files=False)} if path.is_file() else set()


@contextlib.contextmanager
def _folder_lock(folder: Path) -> Iterator[None]:
    """An exclusive advisory lock on the folder, so parallel runs merge one at a time (POSIX only)."""
    try:
        import fcntl
    except ImportError:  # pragma: no cover - Windows: no locking
        yield
        return
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        yield
        return
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        yield
    finally:
        os.close(fd)


def update_manifest(
    folder: str | os.PathLike,
    entries: Iterable[SceneEntry],
    kind: str,
    schema: str,
    generator: dict | None = None,
    check_files: bool = True,
    replace: bool = False,
) -> Manifest:
    """Add ``entries`` to the manifest in ``folder`` (creating it if absent) and write it back.

    A folder that already holds another kind or schema raises :class:`SchemaMismatch`; a
    scene id already present raises :class:`ParameterError`. Nothing is written then.
    ``generator`` keys update the stored ones (the latest run wins). With ``replace=True``
    an entry whose id is already present replaces the old one instead.
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise WriteError(f"folder {folder} does not exist; create it first", folder / MANIFEST_NAME)
    with _folder_lock(folder):
        if (folder / MANIFEST_NAME).is_file():
            manifest = read_manifest(folder, check_files=check_files)
            if (manifest.kind, manifest.schema) != (kind, schema):
                raise SchemaMismatch(
                    f"the folder holds a '{manifest.kind}' dataset with schema '{manifest.schema}'; "
                    f"cannot add '{kind}' scenes with schema '{schema}' - use another output folder",
                    folder / MANIFEST_NAME)
        else:
            manifest = Manifest(kind, schema, root=folder)
        entries = list(entries)
        if replace:
            new = {e.id for e in entries}
            manifest.scenes = [e for e in manifest.scenes if e.id not in new]
        for entry in entries:
            manifest.add(entry)
        if generator:
            manifest.generator = {**manifest.generator, **generator}
        write_manifest(manifest, folder, check_files=check_files)
    return manifest
