"""Context stage: relabel each point from the network's evidence around it (auto-context).

A frame-window network labels a point from its few hundred nearest points; at a mast's
junctions (pole / bracket / insulator, registration arm / cantilever tube) the evidence of the
points around it over a few metres tells more. The context stage is a small per-point MLP
(Tu & Bai's auto-context, 2010) whose input is the point's own class probabilities and the mean
probabilities and point counts of boxes of 3 × 3 × 3 voxels around it, at four sizes in space
(5 cm … 1.5 m) and four across the scan plane with one frame along the track (the same and the
two neighbouring scans), where the point lies in each spatial box's points, and where it lies from
each class's probability-weighted centroid in every box (a dropper clamp hangs a few centimetres
under the messenger that the frames either side of it see; a bracket's points lie on the mast side
of its insulator). It is fitted, on the points it will relabel (not :func:`sure_points`), to the
network's output for simulated scenes that the network never saw (``lidarinspect train-context``)
and stored beside the checkpoint as ``NAME.context.safetensors``, whose contract names the weights
it was fitted to (their SHA-256): a context stage never runs on another network's output.

The boxes are counted within aligned runs of :data:`RUN_WINDOWS` frame windows (the runs that
every segmenting tile holds whole), on a voxel grid anchored at each run's own lowest corner, so
the labels do not depend on how a survey is cut into chunks, tiles or workers.

>>> stage = load_context("robotnet-catenary.context.safetensors", base=ckpt)   # doctest: +SKIP
>>> labels = stage.relabel(xyz, frames, prob)                                   # doctest: +SKIP

Shapes: ``xyz`` (n, 3) float (x across the track, y up, z along it); ``frames`` (n,) int;
``prob`` (n, K) float class probabilities; features (n, F) float32; labels (n,) int64 indices.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import numpy as np
import torch
from safetensors import SafetensorError, safe_open
from safetensors.torch import save_file
from torch import nn

from ..core._atomic import atomic_path
from ..core.errors import ParameterError, ReadError, SchemaMismatch
from ._context_kernels import neighbour_sums
from .checkpoint import Checkpoint, weights_digest

__all__ = ["ContextStage", "ContextNet", "context_features", "context_path", "load_context", "save_context",
           "FORMAT", "SCALES_M", "feature_count", "FRAME_SCALES_M", "RUN_WINDOWS", "softmax_evidence", "SURE_CLASSES", "SURE_P", "sure_points",
           "read_context_contract"]

FORMAT = "lidarinspect-context"
#: 2: class-centroid offsets in every box, fitted on the points that are not sure (stop 48); 1: stop 47
VERSION = 2
_KEY = "lidarinspect.context"
#: cube sizes (m) of the spatial boxes (each box: 3 × 3 × 3 of them)
SCALES_M = (0.05, 0.15, 0.5, 1.5)
#: across-the-scan sizes (m) of the per-frame boxes (along the track: one frame per voxel)
FRAME_SCALES_M = (0.03, 0.08, 0.25, 0.8)
#: a point labelled one of these with at least this probability keeps its label (see ContextStage.relabel)
SURE_CLASSES = ("contact wire", "catenary wire", "pole")
SURE_P = 0.99
#: frame windows per aligned run (preprocess.tiling.SHIFT_RUN_WINDOWS: every tile holds whole runs)
RUN_WINDOWS = 16


def context_path(checkpoint: str | os.PathLike) -> Path:
    """``run/best.safetensors`` → ``run/best.context.safetensors``."""
    p = Path(checkpoint)
    return p.with_name(p.name.removesuffix(".safetensors") + ".context.safetensors")


def softmax_evidence(logp_sum: np.ndarray, votes: np.ndarray) -> np.ndarray:
    """Class probabilities from fused evidence: softmax of the summed log-probabilities over the
    votes (points without a vote get uniform ones). (n, K), (n,) → (n, K) float32."""
    mean = np.asarray(logp_sum, np.float32) / np.maximum(np.asarray(votes), 1).astype(np.float32)[:, None]
    mean -= mean.max(axis=1, keepdims=True)
    e = np.exp(mean)
    return e / e.sum(axis=1, keepdims=True)


def _box_means(cells: np.ndarray, values: np.ndarray, want: np.ndarray | slice) -> tuple[np.ndarray, np.ndarray]:
    """Mean ``values`` and log(1 + count) over the 27 voxels around each point's voxel ``cells`` (n, 3) >= 0,
    for the points ``want`` (computed once per occupied voxel, from every point, then spread)."""
    span = cells.max(axis=0) + 3

    def keys(c: np.ndarray) -> np.ndarray:
        return ((c[:, 0] + 1) * span[1] + c[:, 1] + 1) * span[2] + c[:, 2] + 1

    uniq, first, inv = np.unique(keys(cells), return_index=True, return_inverse=True)
    count = np.bincount(inv, minlength=len(uniq)).astype(np.float64)
    sums = np.column_stack([np.bincount(inv, weights=values[:, c], minlength=len(uniq))
                            for c in range(values.shape[1])])
    acc, acn = neighbour_sums(uniq, cells[first], span, sums, count)
    inv = inv[want]
    return acc[inv] / acn[inv, None], np.log1p(acn[inv])


def _class_offsets(pos: np.ndarray, mass: np.ndarray, moments: np.ndarray, scale: tuple[float, float, float]) -> np.ndarray:
    """Where each point lies from each class's probability-weighted centroid of its box, per axis in
    ``scale`` units (clipped to ±3; 0 where the box holds under 0.001 of the class): (n, 3 · K).
    ``mass`` (n, K) mean probabilities; ``moments`` (n, 3 · K) mean probability × position, axis by axis."""
    k = mass.shape[1]
    held = mass > 1e-3
    out = []
    for d in range(3):
        centroid = moments[:, d * k:(d + 1) * k] / np.maximum(mass, 1e-3)
        out.append(np.where(held, np.clip((pos[:, d:d + 1] - centroid) / scale[d], -3.0, 3.0), 0.0))
    return np.concatenate(out, axis=1)


def _run_features(xyz: np.ndarray, frames: np.ndarray, prob: np.ndarray,
                  want: np.ndarray | slice = slice(None)) -> np.ndarray:
    """The features of the points ``want`` of one run (the boxes count all of its points)."""
    rel = xyz - xyz.min(axis=0)
    rel_f = (frames - frames.min()).astype(np.float64)
    k = prob.shape[1]
    at = np.column_stack([rel[:, 0], rel[:, 1], rel_f])  # across, up, frames along
    spatial = np.concatenate([prob, rel] + [prob * rel[:, d:d + 1] for d in range(3)], axis=1)
    framed = np.concatenate([prob] + [prob * at[:, d:d + 1] for d in range(3)], axis=1)
    cols = [prob[want], np.log(prob[want] + 1e-6) / 10]
    offsets, by_class = [], []
    for s in SCALES_M:
        mean, cnt = _box_means(np.floor(rel / s).astype(np.int64), spatial, want)
        cols += [mean[:, :k], cnt[:, None] / 5]
        offsets.append((rel[want] - mean[:, k:k + 3]) / s)  # where the point lies in its box's mass, in box sizes
        by_class.append(_class_offsets(rel[want], mean[:, :k], mean[:, k + 3:], (s, s, s)))
    for s in FRAME_SCALES_M:
        cells = np.column_stack([np.floor(rel[:, :2] / s).astype(np.int64), rel_f.astype(np.int64)])
        mean, cnt = _box_means(cells, framed, want)
        cols += [mean[:, :k], cnt[:, None] / 5]
        by_class.append(_class_offsets(at[want], mean[:, :k], mean[:, k:], (s, s, 1.0)))
    return np.concatenate(cols + offsets + by_class, axis=1).astype(np.float32)


def context_features(xyz: np.ndarray, frames: np.ndarray, prob: np.ndarray, run_frames: int,
                     mask: np.ndarray | None = None) -> np.ndarray:
    """The context stage's input, computed per aligned run of ``run_frames`` frames (a run's features
    depend on its own points only): (n, K · 34 + 8 + 12) float32 — the point's probabilities and their
    logarithms / 10, then per box (4 spatial, 4 per-frame) the mean probabilities and log(1 + points) / 5,
    then per spatial box the point's offset (3) from the mean position of the box's points, in box sizes,
    then per box (4 spatial, then 4 per-frame) its offset from each class's probability-weighted centroid
    in the box (3 · K: across, up, along; in box sizes, along the track in frames for the per-frame boxes).
    ``mask`` (n,) bool: the rows of only those points, in order (the boxes still count every point)."""
    xyz = np.asarray(xyz, np.float64)
    frames = np.asarray(frames).astype(np.int64).reshape(-1)
    prob = np.asarray(prob, np.float64)
    n = len(xyz)
    if xyz.ndim != 2 or xyz.shape[1] != 3 or frames.shape != (n,) or prob.ndim != 2 or len(prob) != n:
        raise ParameterError(f"context_features: xyz must be (n, 3) with frames (n,) and prob (n, K), got xyz "
                             f"{xyz.shape}, frames {frames.shape}, prob {prob.shape}")
    if run_frames < 1:
        raise ParameterError(f"context_features: run_frames must be >= 1, got {run_frames}")
    mask = np.ones(n, bool) if mask is None else np.asarray(mask)
    if mask.shape != (n,) or mask.dtype != bool:
        raise ParameterError(f"context_features: mask must be (n,) bool, got {mask.shape} {mask.dtype}")
    slot = np.cumsum(mask) - 1  # each kept point's output row
    out = np.zeros((int(mask.sum()), feature_count(prob.shape[1])), np.float32)
    for rows in _runs(frames, run_frames):
        want = np.flatnonzero(mask[rows])
        if want.size:
            at = np.arange(rows.start, rows.stop)[want] if isinstance(rows, slice) else rows[want]
            out[slot[at]] = _run_features(xyz[rows], frames[rows], prob[rows], want)
    return out


def _runs(frames: np.ndarray, run_frames: int) -> list[slice | np.ndarray]:
    """The rows of each aligned run of ``run_frames`` frames: slices when the frames are in order
    (a survey as recorded), else index arrays."""
    n = len(frames)
    if n == 0:
        return []
    run = np.floor_divide(frames, run_frames)
    if np.all(run[1:] >= run[:-1]):
        edges = np.r_[0, np.flatnonzero(np.diff(run)) + 1, n]
        return [slice(int(a), int(b)) for a, b in zip(edges[:-1], edges[1:], strict=True)]
    order = np.argsort(run, kind="stable")
    return np.split(order, np.flatnonzero(np.diff(run[order])) + 1)


def sure_points(prob: np.ndarray, classes: list[str] | tuple[str, ...]) -> np.ndarray:
    """(n,) bool: the points whose most likely class is one of :data:`SURE_CLASSES` with probability
    >= :data:`SURE_P`. The stage keeps their labels and is fitted on the other points only."""
    prob = np.asarray(prob)
    names = list(classes)
    sure_ids = [names.index(c) for c in SURE_CLASSES if c in names]
    return (prob.max(axis=1) >= SURE_P) & np.isin(prob.argmax(axis=1), sure_ids)


def feature_count(num_classes: int) -> int:
    """Width of :func:`context_features` for ``num_classes`` classes."""
    boxes = len(SCALES_M) + len(FRAME_SCALES_M)
    return num_classes * (2 + boxes + 3 * boxes) + boxes + 3 * len(SCALES_M)


class ContextNet(nn.Module):
    """Per-point MLP: features (N, F) → class logits (N, K). Two hidden layers with ReLU."""

    def __init__(self, in_features: int, num_classes: int, hidden: int = 256) -> None:
        super().__init__()
        self.net = nn.Sequential(nn.Linear(in_features, hidden), nn.ReLU(), nn.Linear(hidden, hidden), nn.ReLU(),
                                 nn.Linear(hidden, num_classes))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.net(x)


class ContextStage:
    """A fitted context stage and its contract (see :func:`load_context`)."""

    def __init__(self, net: ContextNet, contract: dict[str, Any], path: Path | None = None) -> None:
        self.net, self.contract, self.path = net.eval(), contract, path

    @property
    def run_frames(self) -> int:
        return int(self.contract["run_frames"])

    def relabel(self, xyz: np.ndarray, frames: np.ndarray, prob: np.ndarray) -> np.ndarray:
        """Class indices (n,) int64 from the network's probabilities ``prob`` (n, K), one run at a time
        (memory: one run's features). A point the network gives a class of :data:`SURE_CLASSES` with
        probability >= :data:`SURE_P` keeps it without the MLP (it still counts in its neighbours' boxes):
        on the 10 km survey of ``benchmarks/context_bench.py`` 85 % of the points. The MLP is fitted on
        the other points only (``lidarinspect train-context``)."""
        xyz, prob = np.asarray(xyz, np.float64), np.asarray(prob, np.float64)
        frames = np.asarray(frames).astype(np.int64).reshape(-1)
        context_features(xyz[:0], frames[:0], prob[:0], self.run_frames)  # the shape checks
        if len(xyz) != len(frames) or len(prob) != len(frames):
            raise ParameterError(f"relabel: xyz {xyz.shape}, frames {frames.shape} and prob {prob.shape} differ in length")
        out = prob.argmax(axis=1)
        unsure = ~sure_points(prob, self.contract["classes"])
        with torch.inference_mode():
            for rows in _runs(frames, self.run_frames):
                want = np.flatnonzero(unsure[rows])
                if want.size == 0:
                    continue
                feats = _run_features(xyz[rows], frames[rows], prob[rows], want)
                target = rows.start + want if isinstance(rows, slice) else rows[want]
                out[target] = self.net(torch.from_numpy(feats)).argmax(dim=1).numpy()
        return out


def save_context(path: str | os.PathLike, net: ContextNet, base: Checkpoint, run_frames: int,
                 extra: dict[str, Any] | None = None) -> Path:
    """Write ``net`` with a contract that ties it to ``base``'s weights, atomically."""
    first = net.net[0]
    contract = {"format": FORMAT, "version": VERSION, "base_sha256": weights_digest(base.state_dict),
                "base_model": base.model_name, "classes": list(base.schema.names),
                "in_features": int(first.in_features), "hidden": int(first.out_features),
                "scales_m": list(SCALES_M), "frame_scales_m": list(FRAME_SCALES_M), "run_frames": int(run_frames),
                **(extra or {})}
    tensors = {k: v.detach().cpu().contiguous() for k, v in net.state_dict().items()}
    path = Path(path)
    with atomic_path(path) as tmp:
        save_file(tensors, str(tmp), metadata={_KEY: json.dumps(contract, allow_nan=False)})
    return path


def _read(path: Path, tensors: bool) -> tuple[dict[str, Any], dict[str, torch.Tensor]]:
    """(contract, tensors) of a context stage file; ReadError when it is missing, damaged or foreign."""
    if not path.is_file():
        raise ReadError("no such context stage file", path)
    try:
        with safe_open(str(path), framework="pt", device="cpu") as fh:
            meta = fh.metadata() or {}
            weights = {k: fh.get_tensor(k) for k in fh.keys()} if tensors else {}
        contract = json.loads(meta[_KEY])
    except (SafetensorError, OSError, ValueError, RuntimeError) as exc:
        raise ReadError(f"not a readable context stage (damaged or truncated?): {exc}", path) from None
    except KeyError:
        raise ReadError("a safetensors file without a context-stage contract", path) from None
    if not isinstance(contract, dict) or contract.get("format") != FORMAT:
        raise ReadError(f"not a '{FORMAT}' file", path)
    if contract.get("version") != VERSION:
        raise ReadError(f"a '{FORMAT}' version {contract.get('version')} file; this lidarinspect computes version "
                        f"{VERSION}'s features: refit it with `lidarinspect train-context`", path)
    return contract, weights


def read_context_contract(path: str | os.PathLike) -> dict[str, Any]:
    """The contract of a context stage file (what it was fitted on, its held-out scores), without
    its weights or a check against a network; ReadError as :func:`load_context`."""
    return _read(Path(path), tensors=False)[0]


def load_context(path: str | os.PathLike, base: Checkpoint) -> ContextStage:
    """Read a context stage and check it was fitted to ``base``'s weights and classes; a missing,
    damaged or foreign file → :class:`ReadError`, another network's → :class:`SchemaMismatch`."""
    path = Path(path)
    contract, tensors = _read(path, tensors=True)
    if contract.get("base_sha256") != weights_digest(base.state_dict):
        raise SchemaMismatch(f"this context stage was fitted to other weights than {base.path or 'the checkpoint'}'s "
                             "(their SHA-256 differs); refit it with `lidarinspect train-context`", path)
    if list(contract.get("classes") or []) != list(base.schema.names):
        raise SchemaMismatch(f"context stage classes {contract.get('classes')} differ from the checkpoint's "
                             f"{list(base.schema.names)}", path)
    if (list(contract.get("scales_m") or []) != list(SCALES_M)
            or list(contract.get("frame_scales_m") or []) != list(FRAME_SCALES_M)):
        raise ReadError("context stage made with other box sizes than this lidarinspect computes", path)
    net = ContextNet(int(contract["in_features"]), len(contract["classes"]), int(contract["hidden"]))
    try:
        net.load_state_dict(tensors, strict=True)
    except RuntimeError as exc:
        raise ReadError(f"context stage weights do not fit its contract: {exc}", path) from None
    return ContextStage(net, contract, path)
