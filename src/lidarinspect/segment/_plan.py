"""How a checkpoint wants its input cut and normalised, read from its contract."""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from ..core.errors import FieldScaleMismatch, ParameterError
from ..preprocess.tiling import MAX_SHIFTS

__all__ = ["SamplingPlan", "check_frame_stride", "check_intensity_scale", "SCALE_TOLERANCE"]

#: How far (as a factor either way) a cloud's 99th-percentile intensity may lie from the one the
#: model was trained on: 8 passes any class mix of one scanner, and stops 16-bit (x 256),
#: 0..1-normalised (/ 255) or all-zero intensities.
SCALE_TOLERANCE = 8.0

_WINDOWS = ("windows", "CatenaryWindows", "catenary")
_BLOCKS = ("blocks", "RoomBlocks", "building", "s3dis")
_RECENTER = {"centroid": "centroid", "window centroid": "centroid", "travel": "travel"}


def check_frame_stride(stride: Any) -> int | str:
    """``stride`` if it is 'auto' or an integer from 1 to 64, else a :class:`ParameterError`."""
    if stride != "auto" and (isinstance(stride, bool) or not isinstance(stride, int) or not 1 <= stride <= 64):
        raise ParameterError(f"frame stride must be 'auto' or an integer from 1 to 64, got {stride!r}")
    return stride


@dataclass(frozen=True)
class SamplingPlan:
    """The sampling contract of a checkpoint: catenary frame windows or x-y blocks.

    ``kind`` 'windows': windows of ``frames_per_window`` frames (``adaptive``: also cut by
    ``points``), stepping by ``stride`` frames, recentred per ``recenter``; with ``frame_stride``
    m > 1 the frames are first dealt into m interleaved sub-surveys (frame f goes to f mod m, as
    its frame f // m), each cut into windows of its own; ``'auto'`` decides m per aligned run of
    ``MAX_FRAME_STRIDE`` window widths from that run's own frame spacing and ``trained_spacing``
    (the contract's ``normalization.frame_spacing_m``; without it 'auto' is 1). ``kind`` 'blocks':
    ``block_size`` m squares stepping by ``stride`` m, recentred on the block centre in x, y
    and the scene floor in z.
    """

    kind: str
    points: int
    features: tuple[str, ...]
    intensity_scale: float = 1.0
    intensity_p99: float | None = None
    frames_per_window: int = 8
    adaptive: bool = False
    recenter: str = "centroid"
    stride: float | None = None
    block_size: float = 1.0
    frame_stride: int | str = 1
    trained_spacing: float | None = None
    shifts: int = 1
    #: a context stage relabels from the evidence of whole aligned runs (tiles must hold whole runs)
    context: bool = False

    @classmethod
    def from_contract(cls, contract: dict[str, Any]) -> SamplingPlan:
        norm = contract.get("normalization") or {}
        schema = contract.get("schema")
        schema_name = schema.get("name") if isinstance(schema, dict) else schema
        kind = None
        for value in (norm.get("dataset"), (contract.get("data") or {}).get("dataset"), schema_name):
            if value in _WINDOWS:
                kind = "windows"
            elif value in _BLOCKS:
                kind = "blocks"
            if kind:
                break
        if kind is None:
            raise ParameterError("the checkpoint contract does not say how its samples were cut "
                                 "(normalization.dataset); it cannot segment a survey")
        recenter = _RECENTER.get(norm.get("recenter", "centroid"))
        if kind == "windows" and recenter is None:
            raise ParameterError(f"unknown normalization.recenter {norm.get('recenter')!r} in the checkpoint contract")
        common = {"kind": kind, "points": int(contract["points_per_sample"]), "features": tuple(contract["features"]),
                  "intensity_scale": float(norm.get("intensity_scale", 1.0)),
                  "intensity_p99": float(norm["intensity_p99"]) if norm.get("intensity_p99") else None}
        if kind == "windows":
            width = int(norm.get("frames_per_window", 8))
            spacing = norm.get("frame_spacing_m")
            return cls(frames_per_window=width, adaptive=bool(norm.get("adaptive", False)), recenter=recenter,
                       stride=float(norm.get("stride") or width),
                       trained_spacing=float(spacing) if spacing else None, **common)
        size = float(norm.get("block_size", 1.0))
        return cls(block_size=size, stride=float(norm.get("stride", size)), **common)

    def with_frame_stride(self, stride: int | str) -> SamplingPlan:
        """This plan with every ``stride``-th frame in one sub-survey (1: all frames together;
        'auto': see the class docstring). Block plans are returned unchanged (they have no frames)."""
        stride = check_frame_stride(stride)
        return self if self.kind != "windows" else replace(self, frame_stride=stride)

    def with_shifts(self, shifts: int) -> SamplingPlan:
        """This plan with ``shifts`` passes of frame windows, their aligned blocks ``width / shifts``
        frames apart (:func:`~lidarinspect.preprocess.tiling.shift_offsets`); every point's evidence
        adds up over the passes. 1 = the plain windows. Block plans refuse more than 1 (their
        blocks overlap already: ``block_stride``)."""
        if isinstance(shifts, bool) or not isinstance(shifts, int) or not 1 <= shifts <= MAX_SHIFTS:
            raise ParameterError(f"shifts must be a whole number in 1..{MAX_SHIFTS}, got {shifts!r}")
        if shifts == 1:
            return replace(self, shifts=1)
        if self.kind != "windows":
            raise ParameterError(f"shifts {shifts} moves frame windows along the track (catenary models); this "
                                 "model cuts x-y blocks, which overlap already (--block-stride)")
        if shifts > self.frames_per_window:
            raise ParameterError(f"shifts must be at most the window width ({self.frames_per_window} frames), got {shifts}")
        return replace(self, shifts=shifts)

    def with_block_stride(self, stride: float | str | None) -> SamplingPlan:
        """This plan with x-y blocks ``stride`` m apart (``'auto'``: a third of the block size; None:
        unchanged). Frame-window plans are returned unchanged (their stride counts frames)."""
        if self.kind != "blocks" or stride is None:
            return self
        value = self.block_size / 3 if stride == "auto" else float(stride)
        if not 0 < value <= self.block_size:
            raise ParameterError(f"block stride must be in (0, {self.block_size:g}] m (the block size), got {stride!r}")
        return replace(self, stride=value)


def check_intensity_scale(intensity: np.ndarray, plan: SamplingPlan, model: str, where: str) -> None:
    """Refuse (:class:`FieldScaleMismatch`) a cloud whose ``intensity`` lies on another scale than
    the training data's (``plan.intensity_p99``, the contract's ``normalization.intensity_p99``):
    a model fed 16-bit LAS intensities, or the zeros of a scanner that wrote none, would still
    label every point, only wrongly. No-op when the model does not read intensity or its
    contract predates the record."""
    if "intensity" not in plan.features or not plan.intensity_p99 or intensity.size == 0:
        return
    p99 = float(np.percentile(np.asarray(intensity, np.float64), 99))
    trained = plan.intensity_p99
    if trained / SCALE_TOLERANCE <= p99 <= trained * SCALE_TOLERANCE:
        return
    found = "0 (no intensity recorded)" if p99 == 0 else f"{p99:,.4g} ({p99 / trained:.3g} x)"
    raise FieldScaleMismatch(
        f"the model '{model}' reads intensity and was trained on values whose 99th percentile is "
        f"{trained:,.4g}; {where}'s is {found}, another scale (16-bit LAS, normalised 0..1, or none). "
        f"Rescale the field to the training's range, or pick a model that does not read intensity"
    )
