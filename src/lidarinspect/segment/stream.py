"""Online segmentation for the robot: label 2D-LiDAR frames as they arrive.

:class:`FrameStream` keeps a sliding history of recent frames (at most one window's frames and
points). Every ``emit_every`` frames it predicts one *trailing* window — the newest frames back
to the window's frame or point budget — and emits the labels of the frames not yet emitted, so
a frame waits at most ``emit_every`` frame periods plus one forward pass (at 25 Hz and the
default ``emit_every=2``: 80 ms + the model; measured at real rate: median 45 ms, max 107 ms;
with 4, max 200 ms). Memory is bounded by the history.

Sources yield ``(frame index, Frames of one frame)``: :func:`frames_file_source` (a
``.frames.npz`` / ``.frames.csv`` file, optionally at the scanner's real rate),
:func:`bag_source` (a ROS bag's LaserScan topic) and :func:`socket_source` (a TCP socket
carrying CoLa A ``LMDscandata`` telegrams).
"""

from __future__ import annotations

import socket
import time
from collections import deque
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..core.errors import ParameterError, ReadError
from ..core.pointcloud import PointCloud
from ..io.frames import Frames, frames_to_cloud, read_frames_raw
from ..io.sick import iter_telegrams, parse_telegram, telegrams_to_frames
from ..preprocess.tiling import cover_chunk
from .engine import Segmenter

__all__ = ["FrameStream", "LabelledFrame", "frames_file_source", "bag_source", "socket_source", "open_source", "stream_to_file",
           "latency_summary", "SCAN_HZ"]

SCAN_HZ = 25.0  # SICK LMS511 frames per second (seed 000)


@dataclass
class LabelledFrame:
    """One frame's points (eq. 7, local), labels and the time from its arrival to its labels."""

    index: int
    xyz: np.ndarray
    labels: np.ndarray
    fields: dict[str, np.ndarray]
    latency: float


class FrameStream:
    """Label frames online with a catenary model (see the module docstring).

    >>> stream = FrameStream(Segmenter(scene="catenary"))          # doctest: +SKIP
    >>> for index, frame in frames_file_source("run.frames.npz"):  # doctest: +SKIP
    ...     for done in stream.push(index, frame): print(done.index, np.bincount(done.labels))
    >>> stream.flush()                                              # doctest: +SKIP
    """

    def __init__(self, seg: Segmenter, emit_every: int = 2) -> None:
        if emit_every < 1:
            raise ParameterError(f"emit_every must be >= 1 frame, got {emit_every}")
        self.seg, self.emit_every = seg, int(emit_every)
        self.ckpt, _backend, self.plan = seg.load("catenary")
        if self.plan.kind != "windows":
            raise ParameterError(f"streaming needs a frame-window model; '{self.ckpt.model_name}' wants {self.plan.kind}")
        if self.plan.frame_stride not in (1, "auto"):  # 'auto': streaming always labels all frames together
            raise ParameterError(f"streaming labels frames as they arrive, all together; frame_stride "
                                 f"{self.plan.frame_stride} applies to files only (use 1)")
        self.history: deque[tuple[int, PointCloud, float]] = deque()
        self.pending = 0  # frames at the end of the history not yet emitted
        self.latencies: list[float] = []

    def push(self, index: int, frame: Frames | PointCloud) -> list[LabelledFrame]:
        """Add frame ``index`` (its :class:`Frames` row or eq. 7 points); returns frames now labelled."""
        cloud = frames_to_cloud(frame, keep_polar=False) if isinstance(frame, Frames) else frame
        self.history.append((int(index), cloud, time.perf_counter()))
        self.pending += 1
        self._trim()
        return self._emit() if self.pending >= self.emit_every else []

    def flush(self) -> list[LabelledFrame]:
        """Label whatever is still pending (end of the stream)."""
        return self._emit() if self.pending else []

    def _trim(self) -> None:
        """Keep at most one window of frames before the pending ones (and its point budget)."""
        width, budget = self.plan.frames_per_window, self.plan.points
        while len(self.history) > max(width, self.pending):
            self.history.popleft()
        held = sum(len(c) for _, c, _ in self.history)
        while len(self.history) > self.pending and held - len(self.history[0][1]) >= budget:
            held -= len(self.history.popleft()[1])

    def _emit(self) -> list[LabelledFrame]:
        frames = list(self.history)
        clouds = [c for _, c, _ in frames]
        sizes = [len(c) for c in clouds]
        emitted = frames[len(frames) - self.pending:]
        self.pending = 0
        if sum(sizes) == 0:
            return [self._done(i, c, np.zeros(0, np.uint8), t) for i, c, t in emitted]
        window = PointCloud.concat([c for c in clouds if len(c)] or clouds[:1])
        zs = np.concatenate([np.full(n, i, np.int64) for (i, _, _), n in zip(frames, sizes, strict=True)])
        center = window.xyz.mean(axis=0)
        if self.plan.recenter == "travel":
            center[:2] = 0.0
        n, parts = len(window), max(1, -(-len(window) // self.plan.points))
        rng_key = [self.seg.seed, int(frames[0][0])]
        samples = [(cover_chunk(n, self.plan.points, p, np.random.default_rng(rng_key)), center) for p in range(parts)]
        pred = self.seg.predict(window.with_fields(frame=zs), samples=samples, use_context=False)
        out, start = [], 0
        first_pending = len(frames) - len(emitted)
        for k, ((i, c, t), m) in enumerate(zip(frames, sizes, strict=True)):
            if k >= first_pending:
                out.append(self._done(i, c, pred.labels[start:start + m], t))
            start += m
        return out

    def _done(self, index: int, cloud: PointCloud, labels: np.ndarray, arrived: float) -> LabelledFrame:
        latency = time.perf_counter() - arrived
        self.latencies.append(latency)
        return LabelledFrame(index, cloud.xyz, labels, dict(cloud.fields), latency)


def _rows(frames: Frames) -> Iterator[Frames]:
    for i in range(len(frames.distance)):
        def pick(a: Any, i: int = i) -> Any:
            return None if a is None else a[i:i + 1]
        angles = frames.angles if frames.angles.ndim == 1 else frames.angles[i:i + 1]
        yield Frames(frames.ranges[i:i + 1], angles, frames.distance[i:i + 1], pick(frames.timestamp),
                     pick(frames.intensity), pick(frames.label), pick(frames.element_id), frames.schema)


def frames_file_source(path: Any, realtime: bool = False, hz: float = SCAN_HZ) -> Iterator[tuple[int, Frames]]:
    """Frames of a frames file, one at a time; ``realtime`` sleeps to play them at ``hz``."""
    frames = read_frames_raw(path)
    t0 = time.perf_counter()
    for i, row in enumerate(_rows(frames)):
        if realtime:
            wait = t0 + i / hz - time.perf_counter()
            if wait > 0:
                time.sleep(wait)
        yield i, row


def socket_source(host: str, port: int, speed: float | None = 1.0, ticks_per_metre: float | None = None,
                  timeout: float = 10.0) -> Iterator[tuple[int, Frames]]:
    """Frames from a TCP socket carrying CoLa A ``LMDscandata`` telegrams (STX…ETX framed);
    stops cleanly when the sender closes the connection."""
    try:
        sock = socket.create_connection((host, int(port)), timeout=timeout)
    except OSError as exc:
        raise ReadError(f"cannot connect to the scanner: {exc}", f"tcp://{host}:{port}") from None

    def chunks() -> Iterator[bytes]:
        while True:
            try:
                data = sock.recv(1 << 16)
            except TimeoutError:
                raise ReadError(f"no data from the scanner for {timeout:g} s", f"tcp://{host}:{port}") from None
            if not data:
                return
            yield data

    first: tuple[int, int] | None = None  # (time since start-up in µs, encoder ticks) of telegram 0
    try:
        for i, payload in enumerate(iter_telegrams(chunks(), strict=False, path=f"tcp://{host}:{port}")):
            tele = parse_telegram(payload, i, f"tcp://{host}:{port}")
            row = telegrams_to_frames([tele], speed=speed, ticks_per_metre=ticks_per_metre)
            ticks = tele.encoders[0][0] if tele.encoders else 0
            if first is None:
                first = (tele.time_since_startup, ticks)
            if ticks_per_metre is not None:
                d = ((ticks - first[1]) % (1 << 32)) / float(ticks_per_metre)
            else:
                d = float(speed) * (((tele.time_since_startup - first[0]) % (1 << 32)) * 1e-6)  # type: ignore[arg-type]
            yield i, Frames(row.ranges, row.angles, np.array([d]), row.timestamp, row.intensity)
    finally:
        sock.close()


def bag_source(path: Any, realtime: bool = False, topic: str | None = None, speed: float | None = None,
               ) -> Iterator[tuple[int, Frames]]:
    """Frames of a ROS bag's LaserScan topic (travel from its odometry, ``/tf`` or ``speed``),
    one at a time; ``realtime`` plays them at their header stamps' pace."""
    from ..io.bag import read_bag_frames

    frames = read_bag_frames(path, topic=topic, speed=speed)
    stamps = frames.timestamp
    t0 = time.perf_counter()
    for i, row in enumerate(_rows(frames)):
        if realtime and stamps is not None:
            wait = t0 + float(stamps[i] - stamps[0]) - time.perf_counter()
            if wait > 0:
                time.sleep(wait)
        yield i, row


def _is_bag(spec: str) -> bool:
    path = Path(spec)
    return path.suffix.lower() in (".bag", ".db3", ".mcap") or (path.is_dir() and (path / "metadata.yaml").is_file())


def open_source(spec: str, realtime: bool = False, speed: float | None = 1.0,
                ticks_per_metre: float | None = None) -> Iterator[tuple[int, Frames]]:
    """``tcp://HOST:PORT`` (a scanner or a relay), a ROS bag with a LaserScan topic, or a frames file."""
    if spec.startswith("tcp://"):
        host, _, port = spec[len("tcp://"):].rpartition(":")
        if not host or not port.isdigit():
            raise ParameterError(f"a socket source is tcp://HOST:PORT, got {spec!r}")
        return socket_source(host, int(port), speed=speed, ticks_per_metre=ticks_per_metre)
    if _is_bag(spec):
        return bag_source(spec, realtime=realtime)
    return frames_file_source(spec, realtime=realtime)


def stream_to_file(source: Iterator[tuple[int, Frames]], dest: Any, seg: Segmenter, emit_every: int = 2,
                   batch_frames: int = 250, on_frames: Any = None, on_labelled: Any = None) -> dict[str, Any]:
    """Label a frame stream into a LAS / LAZ file (written in batches, renamed when the stream
    ends); returns frames, points, latency percentiles (ms) and frames per second.
    ``on_labelled(frames)``: called with each list of :class:`LabelledFrame` as soon as it is labelled."""
    from ..io.las import LasChunkWriter

    stream = FrameStream(seg, emit_every)
    schema = stream.ckpt.schema
    codes = int(schema.to_asprs(np.array([c.id for c in schema.classes], dtype=np.uint8)).max())
    dest = str(dest)
    batch: list[LabelledFrame] = []
    frames = points = 0
    t0 = time.perf_counter()

    def write(w: LasChunkWriter, done: list[LabelledFrame]) -> None:
        nonlocal points
        done = [d for d in done if len(d.labels)]
        if not done:
            return
        keys = set.intersection(*(set(d.fields) for d in done)) - {"label", "classification"}
        fields = {k: np.concatenate([d.fields[k] for d in done]) for k in sorted(keys)}
        fields["frame"] = np.concatenate([np.full(len(d.labels), d.index, np.int32) for d in done])
        fields["label"] = np.concatenate([d.labels for d in done])
        w.write(PointCloud(np.concatenate([d.xyz for d in done]), fields=fields, schema=schema))
        points += len(fields["label"])

    with LasChunkWriter(dest, compress=dest.lower().endswith(".laz"), codes_max=codes) as w:
        for index, row in source:
            done = stream.push(index, row)
            if done and on_labelled is not None:
                on_labelled(done)
            batch += done
            frames += 1
            if on_frames is not None:
                on_frames(1)
            if len(batch) >= batch_frames:
                write(w, batch)
                batch = []
        done = stream.flush()
        if done and on_labelled is not None:
            on_labelled(done)
        batch += done
        write(w, batch)
        if points == 0:
            raise ReadError("the stream delivered no points", dest)
    seconds = time.perf_counter() - t0
    return {"output": dest, "frames": frames, "points": points, "seconds": round(seconds, 3),
            "frames_per_second": round(frames / max(seconds, 1e-9), 1),
            "latency_ms": latency_summary(stream.latencies)}


def latency_summary(latencies: list[float]) -> dict[str, float]:
    """Median, p95 and max of per-frame latencies (seconds) in milliseconds (0 when there are none)."""
    lat = 1000 * np.asarray(latencies or [0.0])
    return {"median": round(float(np.median(lat)), 1), "p95": round(float(np.percentile(lat, 95)), 1),
            "max": round(float(lat.max()), 1)}
