"""The per-point input features of a model, built the same way for training and segmentation.

Shapes:
    xyz: (m, 3) float64, already recentred; fields[name]: (m,) or (m, k) for the same m points;
    returns (m, C) float32, columns in the order of ``names``.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from ..core.errors import MissingField, ParameterError

__all__ = ["BUILTIN_WIDTHS", "model_features", "mirror_x"]

#: features with a known width, which ``fill_missing`` may replace by zeros
BUILTIN_WIDTHS = {"xyz": 3, "rgb": 3, "intensity": 1, "room_xyz": 3}


def model_features(
    names: tuple[str, ...], xyz: np.ndarray, fields: Mapping[str, np.ndarray], *,
    local: np.ndarray | None = None, lo: np.ndarray | None = None, hi: np.ndarray | None = None,
    intensity_scale: float = 1.0, fill_missing: bool = False, where: str = "the cloud",
) -> np.ndarray:
    """The feature matrix of ``names`` for m points.

    rgb is scaled to [0, 1] (÷255 for uint8, ÷65535 for uint16); ``room_xyz`` is
    ``(local - lo) / (hi - lo)`` in [0, 1] (``local``: the points' local coordinates, ``lo``,
    ``hi``: the scene's bounds in the same frame); intensity is multiplied by
    ``intensity_scale``; any other name is that field as float32 (all its k columns).
    A missing field raises :class:`MissingField` naming ``where`` unless ``fill_missing``
    and the feature has a known width (then zeros).
    """
    m = len(xyz)
    cols = []
    for name in names:
        if name == "xyz":
            cols.append(np.asarray(xyz, dtype=np.float32))
        elif name == "room_xyz":
            if local is None or lo is None or hi is None:
                raise MissingField(f"{where}: feature 'room_xyz' needs the scene bounds")
            extent = np.where(hi > lo, hi - lo, 1.0)
            cols.append(((local - lo) / extent).astype(np.float32))
        elif name not in fields:
            if not fill_missing or name not in BUILTIN_WIDTHS:
                raise MissingField(f"{where} has no field '{name}'; drop it from features")
            cols.append(np.zeros((m, BUILTIN_WIDTHS[name]), np.float32))
        else:
            arr = fields[name]
            if name == "rgb":
                cols.append(arr.astype(np.float32) / (255.0 if arr.dtype == np.uint8 else 65535.0))
            else:
                arr = arr.astype(np.float32).reshape(m, -1)
                cols.append(arr * np.float32(intensity_scale) if name == "intensity" else arr)
    return np.concatenate(cols, axis=1)


def mirror_x(features: Any, names: tuple[str, ...] | list[str]) -> Any:
    """The features of the same samples mirrored across x = 0 (test-time augmentation).

    ``xyz`` (local, about the sample's centre) gets x → -x and ``room_xyz`` gets x → 1 - x: the
    scene mirrored, cut into the same samples. rgb and intensity do not change. Works on a numpy
    array or a torch tensor (a copy is returned).

    Shapes: features (..., C) with the columns of ``names`` in order → (..., C).
    """
    unknown = [n for n in names if n not in BUILTIN_WIDTHS]
    if unknown:
        raise ParameterError(f"test-time mirroring knows the features {', '.join(BUILTIN_WIDTHS)}; "
                             f"{unknown} may not mirror (drop --tta)")
    width = sum(BUILTIN_WIDTHS[n] for n in names)
    if features.shape[-1] != width:
        raise ParameterError(f"mirror_x: features {list(names)} are {width} columns, got {features.shape[-1]}")
    out = features.clone() if hasattr(features, "clone") else np.array(features, copy=True)
    col = 0
    for name in names:
        if name == "xyz":
            out[..., col] = -out[..., col]
        elif name == "room_xyz":
            out[..., col] = 1 - out[..., col]
        col += BUILTIN_WIDTHS[name]
    return out
