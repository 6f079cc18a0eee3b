"""Segment survey files of any size: stream chunks, cut tiles along the track, label, stitch.

A catenary survey is read in chunks; points are grouped into tiles of ``tile_windows`` aligned
frame windows (a window never straddles two tiles, see :mod:`lidarinspect.preprocess.tiling`)
and every complete tile is labelled as soon as the stream has passed it, so memory holds a
couple of tiles plus one byte per point. The labels are then written back in the input's
point order with a second streaming pass (LAS / LAZ chunk by chunk; other formats whole).
Buildings are cut into x-y tiles of whole blocks of the scene's grid, spilled to disk and
labelled one tile at a time (:mod:`lidarinspect.segment._xy_tiles`).

>>> summary = segment_file("survey.laz", "labelled.laz")      # doctest: +SKIP
>>> summary["classes"][0]["name"], summary["points_per_second"]  # doctest: +SKIP
"""

from __future__ import annotations

import itertools
import json
import os
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from .. import io
from ..core._atomic import atomic_path
from ..core.errors import ParameterError
from ..core.metrics import ConfusionMatrix
from ..core.pointcloud import PointCloud
from ..core.schema import IGNORE, ClassSchema
from ..io.las import LasChunkWriter
from ..preprocess.tiling import frame_spacing
from ._plan import check_intensity_scale
from ._samples import window_tile_key
from ._xy_tiles import label_xy_tiles
from .engine import Segmenter, guess_scene

__all__ = ["segment_file", "label_stream", "summary_of", "LocalTiles"]

_CHUNKED_OUT = (".las", ".laz")


class _Labels:
    """A growable uint8 array of one label per input point, and how far it is final: every point
    before :attr:`final` has its label (a writer in another thread may wait for that)."""

    def __init__(self) -> None:
        self.data = np.full(1 << 16, IGNORE, dtype=np.uint8)
        self.final = 0
        self.closed = False
        self.changed = threading.Condition()

    def put(self, index: np.ndarray, labels: np.ndarray) -> None:
        need = int(index.max()) + 1 if len(index) else 0
        with self.changed:
            if need > len(self.data):
                grown = np.full(max(need, 2 * len(self.data)), IGNORE, dtype=np.uint8)
                grown[: len(self.data)] = self.data
                self.data = grown
            self.data[index] = labels

    def finish(self, upto: int, closed: bool = False) -> None:
        """Every point before ``upto`` is labelled (``closed``: labelling has ended, or failed)."""
        with self.changed:
            self.final, self.closed = max(self.final, upto), self.closed or closed
            self.changed.notify_all()

    def wait(self, start: int, stop: int) -> np.ndarray | None:
        """The labels of points ``start:stop`` once final (None: labelling ended before)."""
        with self.changed:
            self.changed.wait_for(lambda: self.final >= stop or self.closed)
            return self.data[start:stop].copy() if self.final >= stop else None


def _keep(cloud: PointCloud, names: set[str]) -> dict[str, np.ndarray]:
    return {k: v for k, v in cloud.fields.items() if k in names}


class LocalTiles:
    """Runs each tile at once in this process (the default engine)."""

    name = "local"
    #: frame windows per tile along the track (engines with workers take smaller tiles, to share them out)
    tile_windows = 64

    def __init__(self, seg: Segmenter) -> None:
        self.seg = seg

    def submit(self, key: int, cloud: PointCloud) -> Any:
        pred = self.seg.predict(cloud)
        return pred.labels, pred.samples, pred.seconds

    def result(self, key: int, handle: Any) -> tuple[np.ndarray, int, dict[str, float]]:
        return handle


def label_stream(chunks: Any, seg: Segmenter, scene: str, tile_windows: int = 64,
                 on_points: Callable[[int], None] | None = None, engine: Any = None,
                 labels: _Labels | None = None) -> tuple[np.ndarray, dict[str, float], int]:
    """Labels (one per point, input order) of a catenary survey given as an iterable of chunks.

    Returns (labels (n,) uint8, seconds by stage, samples). The labels do not depend on the
    chunk size, the tile order or the engine: tiles, windows and samples are functions of the
    frames alone. ``engine``: :class:`LocalTiles` (default) or a Dask engine
    (:mod:`lidarinspect.segment.dask_engine`), whose ``submit`` may return a future.
    ``labels``: where the labels go, with how far they are final as tiles come back (a writer
    thread may follow it); always closed on return, also on failure.
    """
    ckpt, _backend, plan = seg.load(scene)
    if plan.kind != "windows":
        raise ParameterError(f"label_stream cuts frame windows; the model '{ckpt.model_name}' wants {plan.kind}")
    if tile_windows < 1:
        raise ParameterError(f"tile_windows must be >= 1, got {tile_windows}")
    engine = engine or LocalTiles(seg)
    need = {*plan.features, "frame"} - {"xyz", "room_xyz"}
    labels = labels if labels is not None else _Labels()
    try:
        return _label_tiles(chunks, seg, plan, tile_windows, on_points, engine, labels, need)
    finally:
        labels.finish(0, closed=True)


def _label_tiles(chunks: Any, seg: Segmenter, plan: Any, tile_windows: int, on_points: Any, engine: Any,
                 labels: _Labels, need: set[str]) -> tuple[np.ndarray, dict[str, float], int]:
    tiles: dict[int, list[tuple[np.ndarray, PointCloud]]] = {}
    pending: list[tuple[int, np.ndarray, Any]] = []
    seconds = {"prepare": 0.0, "model": 0.0, "fuse": 0.0}
    samples, start, last_key, monotone = 0, 0, None, True

    def collect(key: int, index: np.ndarray, handle: Any) -> None:
        nonlocal samples
        lab, count, secs = engine.result(key, handle)
        labels.put(index, lab)
        samples += count
        for k, v in secs.items():
            seconds[k] += v
        # final: every point before the first one of a tile not yet back, or not yet read
        waiting = [int(p[1].min()) for p in pending if len(p[1])]
        waiting += [int(part[0].min()) for parts in tiles.values() for part in parts if len(part[0])]
        labels.finish(min([start, *waiting]))

    def run(key: int) -> None:
        parts = tiles.pop(key)
        index = np.concatenate([p[0] for p in parts])
        cloud = PointCloud.concat([p[1] for p in parts]) if len(parts) > 1 else parts[0][1]
        pending.append((key, index, engine.submit(key, cloud)))
        while pending and (engine.name == "local" or len(pending) > 2 * getattr(engine, "workers", 1)):
            collect(*pending.pop(0))

    for chunk in chunks:
        n = len(chunk)
        if n == 0:
            continue
        small = PointCloud(chunk.xyz, chunk.offset, fields=_keep(chunk, need))
        frames = seg._frames(small)
        if "frame" not in small.fields:
            small = small.with_fields(frame=frames)
        keys = window_tile_key(frames, plan, tile_windows)
        index = np.arange(start, start + n, dtype=np.int64)
        order = np.argsort(keys, kind="stable")
        ks = keys[order]
        cuts = np.flatnonzero(np.diff(ks)) + 1
        for grp in np.split(order, cuts):
            key = int(keys[grp[0]])
            tiles.setdefault(key, []).append((index[grp], small[grp] if len(grp) < n else small))
        lo_key = int(ks[0])
        if last_key is not None and lo_key < last_key:
            monotone = False  # frames go back: keep every tile until the end
        last_key = max(int(ks[-1]), last_key if last_key is not None else int(ks[-1]))
        if monotone:
            for key in sorted(k for k in tiles if k < lo_key):
                run(key)
        start += n
        if on_points is not None:
            on_points(n)
    for key in sorted(tiles):
        run(key)
    while pending:
        collect(*pending.pop(0))
    labels.finish(start)
    return labels.data[:start].copy(), seconds, samples


def summary_of(labels: np.ndarray, schema: ClassSchema, truth: np.ndarray | None = None) -> dict[str, Any]:
    """Per-class counts and colours (and accuracy against ``truth`` labels when given)."""
    counts = np.bincount(labels[labels != IGNORE], minlength=256)
    out: dict[str, Any] = {
        "classes": [{"id": c.id, "name": c.name, "color": list(c.color), "points": int(counts[c.id])}
                    for c in schema.classes],
        "unlabelled": int((labels == IGNORE).sum()),
    }
    if truth is not None:
        cm = ConfusionMatrix(len(schema))
        cm.update(labels.astype(np.int64), truth.astype(np.int64))
        acc = cm.to_dict(schema.names)
        out["accuracy"] = {k: acc[k] for k in ("overall_accuracy", "miou", "mean_accuracy", "mean_precision",
                                               "per_class")}
        out["accuracy"]["points_scored"] = int(cm.total)
    return out


def _output_path(src: Path, out: Path | None, fmt: str | None, many: bool) -> Path:
    ext = f".{fmt.lower().lstrip('.')}" if fmt else None
    if out is None:
        return src.with_name(f"{src.name.split('.')[0]}.labelled{ext or ''.join(src.suffixes[-1:])}")
    if many or out.is_dir() or str(out).endswith(os.sep):
        out.mkdir(parents=True, exist_ok=True)
        return out / f"{src.name.split('.')[0]}.labelled{ext or ''.join(src.suffixes[-1:])}"
    return out.with_suffix(ext) if ext else out


def segment_file(src: str | os.PathLike, out: str | os.PathLike | None = None, *, seg: Segmenter | None = None,
                 scene: str | None = None, format: str | None = None, chunk_size: int = 1_000_000,
                 tile_windows: int | None = None, tile_blocks: int = 16, many: bool = False, on_points: Callable[[int], None] | None = None,
                 engine: Any = None) -> dict[str, Any]:
    """Label every point of ``src`` and write ``out`` (+ ``out``.json summary); returns the summary.

    Catenary surveys are cut into tiles of ``tile_windows`` frame windows along the track (None:
    the engine's ``tile_windows``), buildings into x-y tiles of ``tile_blocks`` × ``tile_blocks``
    blocks (spilled to a temporary folder beside ``out``); neither changes the labels. With an
    engine whose tiles run in other processes, a LAS / LAZ output of a catenary survey is written
    while the tiles are labelled, each chunk as soon as its labels are final (this process is
    otherwise idle then); else after labelling."""
    src = Path(src)
    seg = seg or Segmenter()
    if chunk_size < 1:
        raise ParameterError(f"chunk_size must be >= 1, got {chunk_size}")
    dest = _output_path(src, Path(out) if out is not None else None, format, many)
    t0 = time.perf_counter()
    chunks = io.read_chunks(src, chunk_size)
    first = next(chunks, None)  # the scene is guessed from the first chunk of the one reading pass
    if first is None or len(first) == 0:
        raise ParameterError(f"{src}: the file holds no points")
    scene = scene or seg.scene or guess_scene(first)
    ckpt, backend, plan = seg.load(scene)
    if "intensity" in first.fields:  # refuse another intensity scale before any work, naming the file
        check_intensity_scale(first.fields["intensity"], plan,
                              (ckpt.contract.get("pretrained") or {}).get("name") or ckpt.model_name, str(src))
    truth_field = "label" if "label" in first.fields else None
    spacing = frame_spacing(seg._frames(first), first.xyz[:, 2]) if plan.kind == "windows" else None
    tile_windows = tile_windows if tile_windows is not None else getattr(engine, "tile_windows", LocalTiles.tile_windows)
    overlap = (plan.kind == "windows" and getattr(engine, "name", "local") != "local"
               and dest.suffix.lower() in _CHUNKED_OUT)
    sink = _Labels() if overlap else None
    writer = _Writer(src, dest, sink, ckpt.schema, chunk_size, truth_field) if sink is not None else None
    if plan.kind == "windows":
        try:
            labels, secs, samples = label_stream(itertools.chain([first], chunks), seg, scene, tile_windows,
                                                 on_points, engine=engine, labels=sink)
        except BaseException:
            if writer is not None:
                writer.join(quiet=True)  # the labelling error is the one to raise; no partial file is left
            raise
    else:
        passes = iter([itertools.chain([first], chunks)])  # the first pass reuses the open stream

        def read() -> Any:
            return next(passes, None) or io.read_chunks(src, chunk_size)

        dest.parent.mkdir(parents=True, exist_ok=True)
        labels, secs, samples = label_xy_tiles(read, seg, scene, tile_blocks, on_points, workdir=dest.parent,
                                               engine=engine if getattr(engine, "name", "local") != "local" else None)
    t1 = time.perf_counter()
    truth = writer.join() if writer is not None else _write(src, dest, labels, ckpt.schema, chunk_size, truth_field)
    t2 = time.perf_counter()
    summary = {
        "input": str(src), "output": str(dest), "points": int(len(labels)), "scene": scene,
        "model": {"name": ckpt.model_name, "checkpoint": str(ckpt.path), "schema": ckpt.schema.name,
                  "features": list(plan.features), "points_per_sample": plan.points,
                  **({"frame_stride": plan.frame_stride} if plan.kind == "windows" else {})},
        "backend": backend.name, "engine": getattr(engine, "name", "local"), "samples": samples,
        "tta": seg.tta, "refine": seg.refines(ckpt.schema), "shifts": seg.shifts,
        **({"frame_spacing_m": round(spacing, 5)} if spacing is not None else {}),
        **summary_of(labels, ckpt.schema, truth),
        "seconds": {"label": round(t1 - t0, 3), "write": round(t2 - t1, 3), "total": round(t2 - t0, 3),
                    **{k: round(v, 3) for k, v in secs.items()}},
        "points_per_second": round(len(labels) / max(t2 - t0, 1e-9), 1),
    }
    with atomic_path(Path(f"{dest}.json")) as tmp:
        tmp.write_text(json.dumps(summary, indent=2), encoding="utf-8")
    return summary


class _Writer:
    """:func:`_write` in a thread, each chunk once its labels are final in ``labels``; if
    labelling ends before every point is labelled (it failed), the partial file is dropped."""

    def __init__(self, src: Path, dest: Path, labels: _Labels, schema: ClassSchema, chunk_size: int,
                 truth_field: str | None) -> None:
        self._result: Any = None
        self._error: BaseException | None = None

        def run() -> None:
            try:
                self._result = _write(src, dest, labels, schema, chunk_size, truth_field)
            except BaseException as exc:  # noqa: BLE001 - handed to the caller of join()
                self._error = exc

        self._thread = threading.Thread(target=run, name="segment-writer", daemon=True)
        self._thread.start()

    def join(self, quiet: bool = False) -> np.ndarray | None:
        """The truth labels :func:`_write` returns; re-raises what the thread raised (``quiet``:
        not :class:`_Unfinished`, the writer's side of a labelling failure)."""
        self._thread.join()
        if self._error is not None and not (quiet and isinstance(self._error, _Unfinished)):
            raise self._error
        return self._result


class _Unfinished(Exception):
    """Labelling ended before the writer's chunk was labelled (the labelling error is raised)."""


def _write(src: Path, dest: Path, labels: np.ndarray | _Labels, schema: ClassSchema, chunk_size: int,
           truth_field: str | None) -> np.ndarray | None:
    """Write the input with ``label`` (and ASPRS classification) in a second streaming pass;
    returns the input's own labels (the truth, if it had any). ``labels``: all of them, or a
    :class:`_Labels` still being filled (each chunk waits until its labels are final)."""
    truths: list[np.ndarray] = []
    start = 0

    def labelled(chunk: PointCloud) -> PointCloud:
        nonlocal start
        if isinstance(labels, _Labels):
            lab = labels.wait(start, start + len(chunk))
            if lab is None:
                raise _Unfinished(f"labelling stopped before point {start + len(chunk)}")
        else:
            lab = labels[start:start + len(chunk)]
        start += len(chunk)
        if truth_field is not None:
            truths.append(np.asarray(chunk.fields[truth_field]).astype(np.uint8))
        return chunk.drop(["label", "classification"]).with_fields(label=lab).with_schema(schema, validate=False)

    if dest.suffix.lower() in _CHUNKED_OUT:
        codes = max(schema.to_asprs(np.array([c.id for c in schema.classes], dtype=np.uint8)).max(), 0)
        with LasChunkWriter(dest, compress=dest.suffix.lower() == ".laz", codes_max=int(codes)) as w:
            for chunk in io.read_chunks(src, chunk_size):
                w.write(labelled(chunk))
    else:
        io.write(labelled(io.read(src)), dest)
    return np.concatenate(truths) if truths else None
