"""The on-disk cache of compiled artefacts (ONNX graphs, …), keyed by what they were built from.

Root: ``$LIDARINSPECT_CACHE``, else ``$XDG_CACHE_HOME/lidarinspect``, else ``~/.cache/lidarinspect``.
A key hashes the model's weights and structure with the exporter's versions, so a changed model
never reuses a stale artefact.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path
from typing import Any

__all__ = ["cache_root", "model_key", "structure_key"]


def cache_root() -> Path:
    if os.environ.get("LIDARINSPECT_CACHE"):
        return Path(os.environ["LIDARINSPECT_CACHE"])
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "lidarinspect"


def model_key(model: Any, *extra: object) -> str:
    """A hex digest of ``model``'s class, parameters and buffers (names, shapes, values) and ``extra``."""
    h = hashlib.sha256(f"{type(model).__module__}.{type(model).__qualname__}".encode())
    for name, tensor in model.state_dict().items():
        t = tensor.detach().cpu().contiguous()
        h.update(f"{name}:{tuple(t.shape)}:{t.dtype}".encode())
        h.update(t.numpy().tobytes())
    for e in extra:
        h.update(repr(e).encode())
    return h.hexdigest()[:24]


def structure_key(model: Any, *extra: object) -> str:
    """Like :func:`model_key`, but of the architecture only (parameter names, shapes, dtypes):
    what a compiler's tuning depends on, so a retrained model keeps its tuning."""
    h = hashlib.sha256(f"{type(model).__module__}.{type(model).__qualname__}".encode())
    for name, tensor in model.state_dict().items():
        h.update(f"{name}:{tuple(tensor.shape)}:{tensor.dtype}".encode())
    for e in extra:
        h.update(repr(e).encode())
    return h.hexdigest()[:24]
