"""The extension → reader/writer table and the dispatching :func:`read`, :func:`write`, :func:`read_chunks`.

Reader modules are imported lazily, so ``import lidarinspect.io`` stays fast and a
missing optional package only matters when its format is used.

Reader contract: ``reader(source, **options) -> PointCloud`` where ``source`` is a
path (or a binary stream when ``Format.streams``). Writer contract:
``writer(cloud, dest, **options) -> None``; ``dest`` is a temporary path (renamed
onto the real one on success) or a writable binary stream.
"""

from __future__ import annotations

import importlib
import inspect
import os
import struct
import zlib
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..core._atomic import atomic_path
from ..core.errors import (
    LidarInspectError,
    NonFiniteError,
    ParameterError,
    ReadError,
    UnsupportedFormat,
    WriteError,
)
from ..core.pointcloud import PointCloud
from ..core.schema import ClassSchema, get_schema
from ._source import is_stream, peek, source_name

__all__ = ["Format", "FORMATS", "read", "write", "read_chunks", "detect_format", "get_format"]


@dataclass(frozen=True)
class Format:
    """One file format: the extensions it claims, its magic bytes and where its code lives."""

    name: str
    extensions: tuple[str, ...]
    module: str
    reader: str | None
    writer: str | None
    chunk_reader: str | None = None
    magic: tuple[bytes, ...] = ()
    streams: bool = True
    fresh_path: bool = False  # the writer must be given a path that does not exist yet
    description: str = ""

    def _fn(self, attr: str | None) -> Callable[..., Any]:
        if attr is None:
            raise UnsupportedFormat(f"format '{self.name}' cannot be {'written' if attr is self.writer else 'read'}")
        module = importlib.import_module(self.module, package=__package__)
        return getattr(module, attr)


FORMATS: dict[str, Format] = {
    f.name: f
    for f in [
        Format("las", (".las",), ".las", "read_las", "write_las", "iter_las", (b"LASF",), description="ASPRS LAS 1.0-1.4"),
        Format("laz", (".laz", ".copc.laz"), ".las", "read_las", "write_laz", "iter_las", description="LAZ / COPC (lazrs)"),
        Format("ply", (".ply",), ".ply", "read_ply", "write_ply", magic=(b"ply\n", b"ply\r\n"), description="PLY ascii / binary"),
        Format("pcd", (".pcd",), ".pcd", "read_pcd", "write_pcd", magic=(b"# .PCD", b"VERSION", b"FIELDS"), description="PCL PCD ascii / binary / binary_compressed"),
        Format("e57", (".e57",), ".e57", "read_e57", "write_e57", magic=(b"ASTM-E57",), streams=False, description="ASTM E57 (pye57, optional)"),
        Format("npy", (".npy",), ".npy", "read_npy", "write_npy", "iter_npy", (b"\x93NUMPY",), description="NumPy structured or (n, k) array"),
        Format("npz", (".npz",), ".npy", "read_npz", "write_npz", magic=(b"PK\x03\x04",), description="NumPy archive of named arrays"),
        Format("text", (".txt", ".xyz", ".csv", ".pts", ".asc"), ".text", "read_text", "write_text", description="delimited text (x y z ...), S3DIS room.txt"),
        Format("frames", (".frames.csv", ".frames.npz"), ".frames", "read_frames", "write_frames", description="2D LiDAR frames (frame, angle, range, distance), seed 000 eq. 5-7"),
        Format("sick", (".lmd", ".cola", ".sick"), ".sick", "read_sick", "write_sick", magic=(b"\x02sRA", b"\x02sSN", b"sRA LMDscandata", b"sSN LMDscandata"), description="SICK LMS5xx LMDscandata CoLa A telegrams"),
        Format("rosbag1", (".bag",), ".bag", "read_bag", "write_bag", magic=(b"#ROSBAG V2.0",), streams=False, fresh_path=True, description="ROS 1 bag (PointCloud2, LaserScan)"),
        Format("rosbag2", (".db3", ".mcap"), ".bag", "read_bag", "write_bag2", streams=False, fresh_path=True, description="ROS 2 bag folder (sqlite3 / mcap)"),
        Format("s3dis", (), ".s3dis", "read_s3dis_room", None, streams=False, description="S3DIS room folder with Annotations/"),
    ]
}

_BY_EXT: list[tuple[str, Format]] = sorted(
    ((ext, f) for f in FORMATS.values() for ext in f.extensions), key=lambda item: -len(item[0])
)

# Errors from numpy, struct, zlib and the like while parsing a damaged file become ReadError.
_PARSE_ERRORS = (ValueError, KeyError, IndexError, TypeError, struct.error, EOFError, zlib.error, UnicodeDecodeError, OverflowError, MemoryError, OSError)


def get_format(name: str) -> Format:
    try:
        return FORMATS[name]
    except KeyError:
        raise UnsupportedFormat(f"unknown format '{name}'; known: {', '.join(FORMATS)}") from None


def _supported() -> str:
    return ", ".join(ext for ext, _ in sorted(_BY_EXT))


def detect_format(source: Any, format: str | None = None) -> Format:
    """The :class:`Format` for a path or stream: explicit name, folder layout, extension, then magic bytes."""
    name = source_name(source)
    if not is_stream(source) and not Path(source).exists():
        raise ReadError("no such file or folder; check the path", name)
    if format is not None:
        return get_format(format)
    if not is_stream(source):
        path = Path(source)
        if path.is_dir():
            if (path / "metadata.yaml").is_file():
                return FORMATS["rosbag2"]
            if (path / "Annotations").is_dir():
                return FORMATS["s3dis"]
            raise UnsupportedFormat("folder is neither a ROS 2 bag (metadata.yaml) nor an S3DIS room (Annotations/)", path)
    lower = name.lower()
    for ext, fmt in _BY_EXT:
        if lower.endswith(ext):
            return fmt
    head = peek(source, 64)
    for fmt in FORMATS.values():
        if any(head.startswith(m) for m in fmt.magic):
            return fmt
    raise UnsupportedFormat(f"unknown file type (extension or content); supported: {_supported()}", name)


def _check_options(fn: Callable[..., Any], options: dict[str, Any], fmt: Format, what: str) -> None:
    params = inspect.signature(fn).parameters
    if any(p.kind is p.VAR_KEYWORD for p in params.values()):
        return
    unknown = sorted(set(options) - set(params))
    if unknown:
        allowed = [p for p in params if p not in ("source", "cloud", "dest")]
        raise ParameterError(f"{fmt.name} {what} has no option(s) {unknown}; it accepts {allowed}")


def _finish(cloud: PointCloud, name: str, nonfinite: str, schema: str | ClassSchema | None) -> PointCloud:
    if nonfinite not in ("error", "drop", "keep"):
        raise ParameterError(f"nonfinite must be 'error', 'drop' or 'keep', got {nonfinite!r}")
    if cloud.source is None:
        cloud.source = name
    if nonfinite != "keep" and len(cloud):
        finite = np.isfinite(cloud.xyz).all(axis=1)
        if not finite.all():
            if nonfinite == "error":
                bad = int((~finite).sum())
                raise NonFiniteError(
                    f"{bad} of {len(cloud)} points have NaN/inf coordinates; "
                    "drop them with nonfinite='drop' (CLI: --drop-nonfinite)",
                    name,
                )
            cloud = cloud[finite]
    if schema is not None:
        cloud = cloud.with_schema(get_schema(schema))
    return cloud


def _call_reader(fn: Callable[..., Any], source: Any, options: dict[str, Any], name: str) -> Any:
    try:
        return fn(source, **options)
    except LidarInspectError:
        raise
    except _PARSE_ERRORS as exc:
        raise ReadError(f"cannot parse ({type(exc).__name__}: {exc})", name) from exc


def read(
    source: Any,
    format: str | None = None,
    *,
    schema: str | ClassSchema | None = None,
    nonfinite: str = "error",
    **options: Any,
) -> PointCloud:
    """Read a point cloud from a path, folder or binary stream.

    Args:
        source: path (str / PathLike), folder (ROS 2 bag, S3DIS room) or binary stream.
        format: format name (see :data:`FORMATS`); detected from the extension/content if None.
        schema: class schema the ``label`` field refers to; labels are validated against it.
        nonfinite: ``'error'`` (default) raises :class:`NonFiniteError` on NaN/inf
            coordinates, ``'drop'`` removes those points, ``'keep'`` keeps them.
        **options: reader-specific options (e.g. ``topic=`` for bags).
    """
    fmt = detect_format(source, format)
    name = source_name(source)
    if is_stream(source) and not fmt.streams:
        raise UnsupportedFormat(f"{fmt.name} cannot be read from a stream; pass a path", name)
    fn = fmt._fn(fmt.reader)
    _check_options(fn, options, fmt, "reader")
    cloud = _call_reader(fn, source, options, name)
    return _finish(cloud, name, nonfinite, schema)


def read_chunks(
    source: Any,
    chunk_size: int = 1_000_000,
    format: str | None = None,
    *,
    schema: str | ClassSchema | None = None,
    nonfinite: str = "error",
    **options: Any,
) -> Iterator[PointCloud]:
    """Yield the cloud in chunks of at most ``chunk_size`` points, in file order.

    LAS/LAZ and NPY stream from disk so the whole file never sits in memory; other
    formats are read whole and then sliced. Every chunk has the same offset.
    """
    if chunk_size < 1:
        raise ParameterError(f"chunk_size must be ≥ 1, got {chunk_size}")
    fmt = detect_format(source, format)
    name = source_name(source)
    if fmt.chunk_reader is None:
        cloud = read(source, fmt.name, schema=schema, nonfinite=nonfinite, **options)
        for start in range(0, max(len(cloud), 1), chunk_size):
            yield cloud[start : start + chunk_size]
        return
    fn = fmt._fn(fmt.chunk_reader)
    _check_options(fn, {**options, "chunk_size": chunk_size}, fmt, "chunk reader")
    it = _call_reader(fn, source, {**options, "chunk_size": chunk_size}, name)
    while True:
        try:
            chunk = next(it)
        except StopIteration:
            return
        except LidarInspectError:
            raise
        except _PARSE_ERRORS as exc:
            raise ReadError(f"cannot parse ({type(exc).__name__}: {exc})", name) from exc
        yield _finish(chunk, name, nonfinite, schema)


def write(cloud: PointCloud, dest: Any, format: str | None = None, **options: Any) -> Any:
    """Write ``cloud`` to a path (atomically: temporary file, then rename) or a binary stream.

    The format comes from ``format`` or the extension of ``dest``. Returns ``dest``.
    """
    if not isinstance(cloud, PointCloud):
        raise ParameterError(f"write() needs a PointCloud, got {type(cloud).__name__}")
    if format is not None:
        fmt = get_format(format)
    else:
        lower = source_name(dest).lower()
        match = next((f for ext, f in _BY_EXT if lower.endswith(ext)), None)
        if match is None:
            raise UnsupportedFormat(f"cannot tell the output format from the extension; use one of {_supported()}", source_name(dest))
        fmt = match
    fn = fmt._fn(fmt.writer)
    _check_options(fn, options, fmt, "writer")
    if is_stream(dest):
        if not fmt.streams:
            raise UnsupportedFormat(f"{fmt.name} cannot be written to a stream; pass a path", source_name(dest))
        _call_writer(fn, cloud, dest, options, source_name(dest))
        return dest
    with atomic_path(dest, fresh=fmt.fresh_path) as tmp:
        _call_writer(fn, cloud, tmp, options, os.fspath(dest))
    return dest


def _call_writer(fn: Callable[..., Any], cloud: PointCloud, dest: Any, options: dict[str, Any], name: str) -> None:
    try:
        fn(cloud, dest, **options)
    except LidarInspectError:
        raise
    except OSError:
        raise
    except (ValueError, TypeError, OverflowError, struct.error) as exc:
        raise WriteError(f"cannot write ({type(exc).__name__}: {exc})", name) from exc
