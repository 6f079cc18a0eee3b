"""Structural refinement of a catenary model's labels: a dropper hangs vertically.

A dropper runs straight down from its clamp on the messenger (``catenary wire``) to its clamp
on the contact wire, so in one scan frame (a plane across the track) its top clamp lies right
above its wire and bottom clamp. The top clamp sits within the range noise of the messenger it
hangs from, and a network that looks at a few neighbours calls about half of its points
messenger; the bottom clamp, under the contact wire, it mostly gets right. :func:`vertical_droppers`
relabels as dropper every point labelled messenger that lies in the same frame as a point labelled
dropper, within ``lateral`` metres of it across the track and at least ``rise`` metres above it.

Axes are those of eq. 7 clouds: x across the track, y up, z along the track (travel).

>>> refined = vertical_droppers(xyz, frames, pred, schema)   # doctest: +SKIP

Shapes: ``xyz`` (n, 3) float; ``frames`` (n,) int; ``pred`` (n,) int class indices in the
schema's order (0..K-1); returns (n,) of the same dtype.
"""

from __future__ import annotations

import numpy as np

from ..core.errors import ParameterError
from ..core.schema import ClassSchema

__all__ = ["vertical_droppers", "check_refinable", "refinable", "DROPPER", "MESSENGER", "LATERAL_M", "RISE_M"]

#: the classes the rule reads and writes, by name
DROPPER, MESSENGER = "dropper", "catenary wire"
#: a dropper clamp is ~3 cm wide across the track; the beam footprint and range noise add ~1 cm a side
LATERAL_M = 0.05
#: the shortest dropper is 0.3 m (EN 50119 practice); half of it keeps the bottom clamp's own points out
RISE_M = 0.15


def refinable(schema: ClassSchema) -> bool:
    """Whether ``schema`` has the two classes the rule reads and writes (a catenary schema)."""
    return all(n in schema.names for n in (DROPPER, MESSENGER))


def check_refinable(schema: ClassSchema) -> tuple[int, int]:
    """(dropper, messenger) class indices of ``schema``; ParameterError if it lacks either."""
    names = list(schema.names)
    missing = [n for n in (DROPPER, MESSENGER) if n not in names]
    if missing:
        raise ParameterError(f"vertical dropper refinement needs a catenary model: schema '{schema.name}' has no "
                             f"class {' or '.join(repr(m) for m in missing)}; drop --refine for this model")
    return names.index(DROPPER), names.index(MESSENGER)


def vertical_droppers(xyz: np.ndarray, frames: np.ndarray, pred: np.ndarray, schema: ClassSchema,
                      lateral: float = LATERAL_M, rise: float = RISE_M) -> np.ndarray:
    """``pred`` with each messenger point above a dropper point of its frame relabelled dropper."""
    xyz = np.asarray(xyz)
    pred = np.asarray(pred)
    frames = np.asarray(frames).reshape(-1)
    if xyz.ndim != 2 or xyz.shape[1] != 3 or pred.shape != (len(xyz),) or frames.shape != (len(xyz),):
        raise ParameterError(f"vertical_droppers: xyz must be (n, 3) with pred and frames (n,), got xyz "
                             f"{xyz.shape}, pred {pred.shape}, frames {frames.shape}")
    if not (lateral > 0 and rise >= 0):
        raise ParameterError(f"vertical_droppers: lateral must be > 0 m and rise >= 0 m, got {lateral}, {rise}")
    drop, mess = check_refinable(schema)
    out = pred.copy()
    d_idx = np.flatnonzero(pred == drop)
    m_idx = np.flatnonzero(pred == mess)
    if d_idx.size == 0 or m_idx.size == 0:
        return out
    m_idx = m_idx[np.argsort(frames[m_idx], kind="stable")]
    m_frames = frames[m_idx]
    for f in np.unique(frames[d_idx]):
        lo, hi = np.searchsorted(m_frames, [f, f + 1])
        if lo == hi:
            continue
        cand = m_idx[lo:hi]
        d = d_idx[frames[d_idx] == f]
        near = np.abs(xyz[cand, 0][:, None] - xyz[d, 0][None, :]) < lateral
        above = xyz[cand, 1][:, None] >= xyz[d, 1][None, :] + rise
        out[cand[(near & above).any(axis=1)]] = drop
    return out
