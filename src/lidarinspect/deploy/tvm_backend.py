"""The ``tvm`` backend: the model compiled by Apache TVM for this machine, tuned if it has been.

The library for a shape comes from :func:`tvm_compile.build_library`: the best schedules the
workspace's MetaSchedule database holds (``lidarinspect compile --backend tvm --trials N`` fills
it), or TVM's untuned default when nothing has been tuned yet — correct but slow (RobotNet untuned
is ~6× slower than eager PyTorch on a 2-core CPU). Built libraries are cached, so the second run
with the same model, shape and database loads in a second.

Shapes: (B, N, C) float32 → (B, N, K) float32 log-probabilities. A library is built for one
(B, N, C); a smaller batch is padded to B, a larger one runs in slices of B, another N or C builds
(and caches) another library.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..core.errors import ParameterError
from ._tvm_env import import_tvm, is_host_target, parse_target, target_text
from ._tvm_graph import host_neighbours, takes_neighbours

__all__ = ["TvmBackend"]


class TvmBackend:
    """``model`` compiled by TVM for ``target`` (default: this machine's CPU, all cores)."""

    name = "tvm"

    def __init__(self, model: Any, device: str = "cpu", threads: int | None = None, target: Any = "native") -> None:
        self._tvm = import_tvm()
        if device != "cpu":
            raise ParameterError(f"the tvm backend here runs on the CPU, not {device!r}")
        if threads is not None:
            if threads < 1:
                raise ParameterError(f"threads must be >= 1, got {threads}")
            self._tvm.get_global_func("runtime.config_threadpool")(0, int(threads))
        self.target = parse_target(target)
        if not is_host_target(self.target):
            raise ParameterError(f"the tvm backend runs libraries built for this machine, not for "
                                 f"{target_text(self.target)}; use `lidarinspect compile` to build for a robot")
        self.model, self.threads = model.eval(), threads
        self._neighbours = takes_neighbours(self.model)
        self._vm: Any = None
        self._shape: tuple[int, int, int] | None = None
        self.library: Any = None

    def warmup(self, shape: tuple[int, int, int]) -> None:
        """Build (or load) the library for ``shape`` (B, N, C) and run it once."""
        self._open(tuple(int(s) for s in shape))
        self(np.zeros(shape, dtype=np.float32))

    def _open(self, shape: tuple[int, int, int]) -> None:
        from .tvm_compile import build_library, load_library

        self.library = build_library(self.model, shape, self.target)
        self._vm = load_library(self.library)
        self._shape = shape

    def _run(self, batch: np.ndarray) -> np.ndarray:
        args = [self._tvm.runtime.tensor(batch)]
        if self._neighbours:  # the kNN runs in a KD-tree, the network in TVM (see _tvm_graph)
            idx = host_neighbours(batch, self.model.k, workers=self.threads or -1)
            args.append(self._tvm.runtime.tensor(idx))
        out = self._vm["main"](*args)
        if not hasattr(out, "numpy"):  # the Relax frontend may return a one-element tuple
            out = out[0]
        return out.numpy()

    def __call__(self, batch: np.ndarray) -> np.ndarray:
        batch = np.ascontiguousarray(batch, dtype=np.float32)
        if batch.ndim != 3:
            raise ParameterError(f"a batch must be (B, N, C), got shape {batch.shape}")
        b, n, c = batch.shape
        if self._shape is None or self._shape[1:] != (n, c):
            self._open((b, n, c))
        size = self._shape[0]
        outs = []
        for start in range(0, b, size):
            part = batch[start:start + size]
            if len(part) < size:
                part = np.concatenate([part, np.repeat(part[:1], size - len(part), axis=0)])
            outs.append(self._run(part)[: min(size, b - start)])
        return np.concatenate(outs) if len(outs) > 1 else outs[0]

    def __repr__(self) -> str:
        return f"TvmBackend(model={type(self.model).__name__}, target={target_text(self.target)!r}, library={self.library})"
