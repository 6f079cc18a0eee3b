"""LAS / LAZ / COPC reader and writer (laspy + lazrs).

Reading keeps the file's integer coordinates exact: local xyz = X · scale (+ a shift
when the header offset is far from the data), ``cloud.offset`` = header offset. Any
point format 0–10 and LAS 1.0–1.4 are read; every standard and extra-bytes dimension
becomes a field (``gps_time`` → ``timestamp``, red/green/blue → ``rgb`` (uint16),
extra-bytes arrays → (n, k) fields). :func:`iter_las` streams chunks so a 50M-point
LAZ never sits in memory at once.

Writing: labels go losslessly to an extra-bytes ``label`` (uint8) dimension and, when
the cloud has a schema, to ``classification`` through the schema's ASPRS mapping (see
:mod:`lidarinspect.core.schema`). Fields without a standard LAS dimension become
extra-bytes dimensions ((n, k) fields are split into ``name_0 … name_{k-1}`` and
regrouped on read). :func:`read_las` leaves out standard dimensions that are zero
for every point (flags, scan angle, gps_time, …); :func:`iter_las` keeps every
dimension so that all chunks have the same fields. Scale, offset, point format and version of a LAS source are kept
(metadata ``"las"``); new files are LAS 1.4 point format 6/7 with a 1 mm scale. The
schema name is kept in a ``lidarinspect`` VLR; the CRS is written as a WKT VLR.
"""

from __future__ import annotations

import contextlib
import json
import os
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from ..core._atomic import atomic_path
from ..core.errors import ParameterError, ReadError, WriteError
from ..core.pointcloud import PointCloud, auto_offset
from ..core.schema import get_schema
from ._las_checks import check_header, check_layout, check_laz_chunks
from ._source import is_stream, open_binary, source_name

__all__ = ["read_las", "iter_las", "write_las", "write_laz", "LasChunkWriter", "DEFAULT_SCALE"]

DEFAULT_SCALE = 0.001
_VLR_USER = "lidarinspect"
_GROUP_TAG = "lidarinspect group "
_INT32 = np.iinfo(np.int32)

# LAS standard dimension -> our field name (dimensions not listed keep their own name).
_RENAME = {"gps_time": "timestamp"}
_SKIP = {"X", "Y", "Z", "red", "green", "blue"}
# Point formats and what they carry.
_HAS_RGB = {2, 3, 5, 7, 8, 10}
_HAS_TIME = {1, 3, 4, 5, 6, 7, 8, 9, 10}
_HAS_NIR = {8, 10}
# Standard dimensions that read_las leaves out when they are zero for every point.
_DROP_IF_ZERO = (
    "number_of_returns", "scan_direction_flag", "edge_of_flight_line", "synthetic", "key_point", "withheld",
    "overlap", "scanner_channel", "scan_angle_rank", "scan_angle", "user_data", "point_source_id", "timestamp",
    "return_number",
)


def _laspy() -> Any:
    import laspy  # core dependency; imported lazily to keep the CLI start fast

    return laspy


def _errors() -> tuple[type[BaseException], ...]:
    laspy = _laspy()
    errs: list[type[BaseException]] = [laspy.errors.LaspyException]
    try:
        import lazrs

        errs.append(lazrs.LazrsError)
    except (ImportError, AttributeError):
        pass
    return tuple(errs)


def _meta_from_header(header: Any) -> tuple[dict[str, Any], str | None, str | None]:
    meta = {
        "point_format": int(header.point_format.id),
        "version": str(header.version),
        "scales": [float(v) for v in header.scales],
        "offsets": [float(v) for v in header.offsets],
        "point_count": int(header.point_count),
    }
    wkt = None
    schema = None
    for vlr in list(header.vlrs) + list(getattr(header, "evlrs", None) or []):
        if type(vlr).__name__ == "WktCoordinateSystemVlr" and getattr(vlr, "string", ""):
            wkt = vlr.string
        elif getattr(vlr, "user_id", "") == _VLR_USER and getattr(vlr, "record_id", None) == 1:
            try:
                info = json.loads(bytes(vlr.record_data).decode("utf-8"))
                schema = info.get("schema")
            except (ValueError, UnicodeDecodeError, AttributeError):
                schema = None
    return {"las": meta}, wkt, schema


def _base_offset(header: Any) -> np.ndarray:
    """The offset clouds from this file get: the header offset, unless the data lie far from it."""
    hdr = np.asarray(header.offsets, dtype=np.float64)
    mins = np.asarray(header.mins, dtype=np.float64)
    maxs = np.asarray(header.maxs, dtype=np.float64)
    span = np.maximum(np.abs(mins - hdr), np.abs(maxs - hdr))
    if np.all(np.isfinite(span)) and np.all(span < 1.0e4):
        return hdr
    return auto_offset(np.stack([mins, maxs]))


def _record_to_cloud(record: Any, header: Any, offset: np.ndarray, fields: Any, meta: tuple) -> PointCloud:
    scales = np.asarray(header.scales, dtype=np.float64)
    shift = np.asarray(header.offsets, dtype=np.float64) - offset
    xyz = np.empty((len(record), 3), dtype=np.float64)
    for i, dim in enumerate("XYZ"):
        xyz[:, i] = np.asarray(record[dim], dtype=np.float64) * scales[i]
        if shift[i]:
            xyz[:, i] += shift[i]
    out: dict[str, np.ndarray] = {}
    names = list(record.point_format.dimension_names)
    want = None if fields is None else set(fields)
    groups: dict[str, dict[int, np.ndarray]] = {}
    extra = {d.name: d for d in record.point_format.dimensions if not d.is_standard}
    for name in names:
        if name in _SKIP:
            continue
        key = _RENAME.get(name, name)
        if want is not None and key not in want:
            continue
        arr = np.asarray(record[name])
        desc = getattr(extra.get(name), "description", "") or ""
        if desc.startswith(_GROUP_TAG):
            parts = desc[len(_GROUP_TAG) :].split()
            if len(parts) == 2 and parts[1].isdigit():
                groups.setdefault(parts[0], {})[int(parts[1])] = arr
                continue
        if desc == "lidarinspect bool":
            arr = arr.astype(bool)
        if key == "intensity" and "intensity_float" in names:
            continue
        if name == "intensity_float":
            key = "intensity"
        out[key] = arr.astype(np.float32) if key == "intensity" else arr
    for gname, cols in groups.items():
        out[gname] = np.stack([cols[i] for i in sorted(cols)], axis=1)
    if {"red", "green", "blue"} <= set(names) and (want is None or "rgb" in want):
        out["rgb"] = np.stack([np.asarray(record[c]) for c in ("red", "green", "blue")], axis=1).astype(np.uint16)
    md, wkt, schema = meta
    schema_obj = None
    if schema:
        try:
            schema_obj = get_schema(schema)
        except ParameterError:
            schema_obj = None
    return PointCloud(xyz, offset, fields=out, schema=schema_obj, crs_wkt=wkt, metadata=md)


def _file_size(source: Any) -> int | None:
    if is_stream(source):
        return None
    import os

    return os.path.getsize(source)


def _open(fh: Any, name: str) -> Any:
    laspy = _laspy()
    head = fh.read(4)
    if head != b"LASF":
        raise ReadError(f"not a LAS/LAZ file: expected magic 'LASF', found {head!r}", name)
    rest = fh.read(375 - 4)
    fh.seek(-4 - len(rest), 1)
    check_layout(head + rest, fh, name)
    check_laz_chunks(head + rest, fh, name)
    try:
        return laspy.open(fh, mode="r", closefd=False)
    except _errors() as exc:
        raise ReadError(f"bad LAS header: {exc}", name) from None


def read_las(source: Any, fields: list[str] | None = None, asprs_schema: str | None = None) -> PointCloud:
    """Read a whole LAS/LAZ/COPC file (path or binary stream).

    Args:
        fields: names of fields to load (default: all) — saves memory on big files.
        asprs_schema: if the file has no ``label`` dimension, derive ``label`` from
            ``classification`` by inverting this schema's ASPRS mapping.
    """
    (cloud,) = list(iter_las(source, chunk_size=None, fields=fields, asprs_schema=asprs_schema))
    if fields is None:  # standard dimensions that are all zero carry nothing: the writer restores them
        empty = [k for k in _DROP_IF_ZERO if k in cloud.fields and not np.any(cloud.fields[k])]
        cloud = cloud.drop(empty)
    if len(cloud) and np.abs(cloud.xyz).max() >= 1.0e4:  # header bounds were off: re-centre on the data
        cloud = cloud.rebase(auto_offset(cloud.points))
    return cloud


def iter_las(
    source: Any, chunk_size: int | None = 1_000_000, fields: list[str] | None = None, asprs_schema: str | None = None
) -> Iterator[PointCloud]:
    """Yield the file in chunks of ``chunk_size`` points (None: one chunk), all with the same offset."""
    name = source_name(source)
    size = _file_size(source)
    schema = get_schema(asprs_schema) if asprs_schema else None
    with open_binary(source) as fh:
        reader = _open(fh, name)
        with reader:
            header = reader.header
            check_header(header, name, size)
            meta = _meta_from_header(header)
            offset = _base_offset(header)
            total = int(header.point_count)
            step = total if chunk_size is None else int(chunk_size)
            try:
                if total == 0:
                    record = reader.read_points(0)
                    yield _finish(_record_to_cloud(record, header, offset, fields, meta), schema, name)
                    return
                done = 0
                while done < total:
                    record = reader.read_points(min(step, total - done))
                    if len(record) == 0:
                        raise ReadError(f"truncated: header says {total} points, file holds {done}", name)
                    done += len(record)
                    yield _finish(_record_to_cloud(record, header, offset, fields, meta), schema, name)
            except _errors() as exc:
                raise ReadError(f"corrupt point data: {exc}", name) from None
            except (ValueError, EOFError, OSError) as exc:
                raise ReadError(f"corrupt or truncated point data ({exc})", name) from None
            except BaseException as exc:  # lazrs turns a Rust panic into pyo3's PanicException (a BaseException)
                if type(exc).__name__ != "PanicException":
                    raise
                raise ReadError(f"corrupt compressed point data (the LAZ decoder gave up: {exc})", name) from None


def _finish(cloud: PointCloud, schema: Any, name: str) -> PointCloud:
    cloud.source = name
    if schema is not None and "label" not in cloud.fields and "classification" in cloud.fields:
        cloud = cloud.with_fields(label=schema.from_asprs(cloud.fields["classification"])).with_schema(schema)
    return cloud


# ----------------------------------------------------------------------------------- writing
def _choose_format(cloud: PointCloud, codes_max: int) -> tuple[int, str]:
    las_meta = cloud.metadata.get("las", {}) if isinstance(cloud.metadata.get("las"), dict) else {}
    fmt = int(las_meta.get("point_format", 6))
    if fmt not in range(11):
        fmt = 6
    if "rgb" in cloud.fields and fmt not in _HAS_RGB:
        fmt = {0: 2, 1: 3, 4: 5, 6: 7, 9: 10}.get(fmt, 7)
    if "timestamp" in cloud.fields and fmt not in _HAS_TIME:
        fmt = {0: 1, 2: 3}.get(fmt, fmt)
    if (codes_max > 31 or "nir" in cloud.fields) and fmt < 6:
        fmt = {0: 6, 1: 6, 2: 7, 3: 7, 4: 9, 5: 10}[fmt]
    if "nir" in cloud.fields and fmt not in _HAS_NIR:
        fmt = {7: 8, 9: 10, 6: 8}.get(fmt, 8)
    version = str(las_meta.get("version", "1.4"))
    if fmt >= 6:
        version = "1.4"
    elif version not in ("1.2", "1.3", "1.4") or (fmt >= 4 and version == "1.2"):
        version = "1.3" if fmt >= 4 else "1.2"
    return fmt, version


def _extra_type(arr: np.ndarray) -> np.dtype:
    if arr.dtype == bool:
        return np.dtype(np.uint8)
    if arr.dtype == np.float16:
        return np.dtype(np.float32)
    return arr.dtype


def _intensity(values: np.ndarray) -> tuple[np.ndarray, bool]:
    """LAS uint16 intensity and whether a lossless float copy is needed."""
    v = np.asarray(values, dtype=np.float64)
    fin = np.isfinite(v)
    lossless = bool(np.all(fin)) and bool(np.all(v == np.round(v))) and (v.size == 0 or (v.min() >= 0 and v.max() <= 65535))
    if lossless:
        return v.astype(np.uint16), False
    hi = np.nanmax(np.abs(v[fin])) if fin.any() else 0.0
    scaled = np.where(fin, np.abs(v), 0.0) * (65535.0 / hi if hi > 0 else 0.0)
    return np.clip(np.round(scaled), 0, 65535).astype(np.uint16), True


def _classification(cloud: PointCloud) -> np.ndarray | None:
    label = cloud.fields.get("label")
    classification = cloud.fields.get("classification")
    if label is not None and cloud.schema is not None:
        classification = cloud.schema.to_asprs(label)
    elif label is not None and classification is None:
        classification = label
    return classification


def _extras(cloud: PointCloud, std: set[str]) -> list[tuple[str, np.ndarray, str]]:
    """The extra-bytes dimensions of ``cloud``: (name, values, description)."""
    extras: list[tuple[str, np.ndarray, str]] = []
    for key, arr in cloud.fields.items():
        if key in ("rgb", "classification", "intensity", "timestamp"):
            continue
        dim = {"timestamp": "gps_time"}.get(key, key)
        if dim in std and arr.ndim == 1:
            continue
        if arr.ndim == 2:
            for i in range(arr.shape[1]):
                extras.append((f"{key}_{i}", arr[:, i], f"{_GROUP_TAG}{key} {i}"))
        else:
            extras.append((key, arr, "lidarinspect bool" if arr.dtype == bool else ""))
    if "timestamp" in cloud.fields and "gps_time" not in std:
        extras.append(("timestamp", cloud.fields["timestamp"], ""))
    if "intensity" in cloud.fields and _intensity(cloud.fields["intensity"])[1]:
        extras.append(("intensity_float", cloud.fields["intensity"].astype(np.float32), ""))
    return extras


def _header(cloud: PointCloud, scale: float | list[float] | None, codes_max: int | None = None) -> Any:
    """The LAS header for ``cloud`` and later chunks like it; ``codes_max``: the largest
    classification code any chunk will hold (default: this cloud's)."""
    laspy = _laspy()
    if codes_max is None:
        classification = _classification(cloud)
        codes_max = int(classification.max()) if classification is not None and len(classification) else 0
    fmt, version = _choose_format(cloud, codes_max)
    header = laspy.LasHeader(point_format=fmt, version=version)
    las_meta = cloud.metadata.get("las", {}) if isinstance(cloud.metadata.get("las"), dict) else {}
    if scale is not None:
        scales = np.broadcast_to(np.asarray(scale, dtype=np.float64), (3,)).copy()
    elif "scales" in las_meta:
        scales = np.asarray(las_meta["scales"], dtype=np.float64)
    else:
        scales = np.full(3, DEFAULT_SCALE)
    if scales.shape != (3,) or np.any(scales <= 0) or not np.all(np.isfinite(scales)):
        raise ParameterError(f"LAS scale must be positive, got {scale!r}")
    offsets = cloud.offset.copy()
    if "offsets" in las_meta and len(cloud):  # keep the source's offset when the data still fit int32
        src = np.asarray(las_meta["offsets"], dtype=np.float64)
        with np.errstate(invalid="ignore"):
            span = np.nanmax(np.abs(cloud.xyz + (cloud.offset - src)), axis=0) / scales
        if src.shape == (3,) and np.all(span < _INT32.max):
            offsets = src
    header.scales = scales
    header.offsets = offsets
    std = set(header.point_format.dimension_names)
    extras = _extras(cloud, std)
    for key, _arr, _d in extras:
        if len(key) > 32:
            raise WriteError(f"field name '{key}' is longer than the 32 characters LAS extra bytes allow; rename it")
    if extras:
        header.add_extra_dims([laspy.ExtraBytesParams(n, _extra_type(a), d) for n, a, d in extras])
    if cloud.crs_wkt:
        header.vlrs.append(laspy.vlrs.known.WktCoordinateSystemVlr(cloud.crs_wkt))
        if fmt >= 6:
            header.global_encoding.wkt = True
    if cloud.schema is not None:
        data = json.dumps({"schema": cloud.schema.name}).encode("utf-8")
        header.vlrs.append(laspy.VLR(user_id=_VLR_USER, record_id=1, description="lidarinspect metadata", record_data=data))
    return header


def _record(cloud: PointCloud, header: Any) -> Any:
    """The point record of ``cloud`` under ``header`` (see :func:`_header`)."""
    laspy = _laspy()
    scales, offsets = np.asarray(header.scales, dtype=np.float64), np.asarray(header.offsets, dtype=np.float64)
    fmt = header.point_format.id
    std = set(header.point_format.standard_dimension_names)
    classification = _classification(cloud)
    codes_max = int(classification.max()) if classification is not None and len(classification) else 0
    extras = _extras(cloud, std)
    have = list(header.point_format.extra_dimension_names)
    if [k for k, _a, _d in extras] != have:
        raise WriteError(f"a chunk's fields {[k for k, _a, _d in extras]} differ from the first chunk's {have}")
    inten = _intensity(cloud.fields["intensity"])[0] if "intensity" in cloud.fields else None
    n = len(cloud)
    record = laspy.ScaleAwarePointRecord.zeros(n, header=header)
    shift = cloud.offset - offsets
    for i, dim in enumerate("XYZ"):
        q = np.round((cloud.xyz[:, i] + shift[i]) / scales[i])
        if n and (not np.all(np.isfinite(q)) or q.min() < _INT32.min or q.max() > _INT32.max):
            if not np.all(np.isfinite(cloud.xyz[:, i])):
                raise WriteError("coordinates contain NaN/inf, which LAS cannot store; drop them first (--drop-nonfinite)")
            raise WriteError(
                f"{dim} extent does not fit LAS int32 at scale {scales[i]:g}; pass a larger scale (e.g. scale=0.01)"
            )
        record[dim] = q.astype(np.int32)
    if classification is not None:
        if fmt < 6 and codes_max > 31:
            raise WriteError(f"classification codes up to {codes_max} need point format 6+")
        record["classification"] = classification
    if inten is not None:
        record["intensity"] = inten
    if "timestamp" in cloud.fields and "gps_time" in std:
        record["gps_time"] = cloud.fields["timestamp"]
    if "rgb" in cloud.fields:
        rgb = cloud.fields["rgb"]
        rgb16 = rgb.astype(np.uint16) * 257 if rgb.dtype == np.uint8 else rgb
        for i, c in enumerate(("red", "green", "blue")):
            record[c] = rgb16[:, i]
    for key, arr in cloud.fields.items():
        if key in ("rgb", "classification", "intensity", "timestamp") or arr.ndim != 1:
            continue
        if key in std:
            info = np.iinfo(np.asarray(record[key]).dtype) if np.asarray(record[key]).dtype.kind in "iu" else None
            if info is not None and len(arr) and (arr.min() < info.min or arr.max() > info.max):
                raise WriteError(f"field '{key}' values {arr.min()}..{arr.max()} do not fit LAS dimension '{key}'")
            record[key] = arr
    for key, arr, _d in extras:
        record[key] = arr.astype(_extra_type(arr))
    return record




def _build(cloud: PointCloud, scale: float | list[float] | None) -> tuple[Any, Any]:
    header = _header(cloud, scale)
    return header, _record(cloud, header)


def write_las(cloud: PointCloud, dest: Any, compress: bool = False, scale: float | list[float] | None = None) -> None:
    """Write a LAS file (``compress=True``: LAZ) to a path or binary stream."""
    laspy = _laspy()
    header, record = _build(cloud, scale)
    try:
        if is_stream(dest):
            with laspy.open(dest, mode="w", header=header, do_compress=compress, closefd=False) as writer:
                writer.write_points(record)
        else:
            with laspy.open(dest, mode="w", header=header, do_compress=compress) as writer:
                writer.write_points(record)
    except _errors() as exc:
        raise WriteError(f"laspy could not write: {exc}", source_name(dest)) from None


def write_laz(cloud: PointCloud, dest: Any, scale: float | list[float] | None = None) -> None:
    """Write a LAZ file (LASzip compressed through lazrs)."""
    write_las(cloud, dest, compress=True, scale=scale)


class LasChunkWriter:
    """Write a LAS / LAZ file chunk by chunk, so a survey of any size never sits in memory.

    The first chunk fixes the header (point format, scales, offsets, extra dimensions); every
    later chunk must have the same fields. The file is written under a temporary name and
    renamed on :meth:`close`; an exception inside ``with`` removes it, leaving no partial file.

    >>> with LasChunkWriter("out.laz", compress=True, codes_max=18) as w:   # doctest: +SKIP
    ...     for chunk in chunks:
    ...         w.write(chunk)
    """

    def __init__(self, dest: str | os.PathLike, compress: bool = False, scale: float | list[float] | None = None,
                 codes_max: int | None = None) -> None:
        self.dest = Path(dest)
        self.compress, self.scale, self.codes_max = compress, scale, codes_max
        self.count = 0
        self._stack = contextlib.ExitStack()
        self._tmp: Path = self._stack.enter_context(atomic_path(self.dest))
        self._writer: Any = None
        self._header: Any = None

    def write(self, chunk: PointCloud) -> None:
        if self._header is None:
            self._header = _header(chunk, self.scale, self.codes_max)
            try:
                self._writer = self._stack.enter_context(
                    _laspy().open(self._tmp, mode="w", header=self._header, do_compress=self.compress))
            except _errors() as exc:
                raise WriteError(f"laspy could not write: {exc}", self.dest) from None
        record = _record(chunk, self._header)  # quantised against the header's offsets
        try:
            self._writer.write_points(record)
        except _errors() as exc:
            raise WriteError(f"laspy could not write: {exc}", self.dest) from None
        self.count += len(chunk)

    def close(self) -> Path:
        """Finish the file and rename it onto ``dest``."""
        if self._header is None:
            raise WriteError("no chunk was written; an empty survey has no header to write", self.dest)
        self._stack.close()
        return self.dest

    def abort(self, exc: BaseException | None = None) -> None:
        """Drop the partial file."""
        err = exc or WriteError("writing was aborted", self.dest)
        self._stack.__exit__(type(err), err, err.__traceback__)

    def __enter__(self) -> LasChunkWriter:
        return self

    def __exit__(self, et: Any, ev: Any, tb: Any) -> None:
        if et is None:
            self.close()
        else:
            self._stack.__exit__(et, ev, tb)
