"""Inference backends: a callable from a (B, N, C) float32 batch to (B, N, K) log-probabilities.

Shapes:
    batch: (B, N, C) float32 numpy, xyz in the first 3 channels; returns (B, N, K) float32 numpy.
"""

from __future__ import annotations

import os
import shutil
from typing import Any, Protocol

import numpy as np

from ..core.errors import MissingTool, ParameterError

__all__ = ["BACKENDS", "ALIASES", "KNN_SEARCHES", "KNN_BACKENDS", "KERNELS", "Backend", "TorchBackend", "CompiledBackend", "make_backend"]

#: the backend names :func:`make_backend` knows
BACKENDS = ("torch", "torch-compile", "torch-aot", "onnxruntime", "openvino", "openvino-bf16", "tvm", "auto")
#: other names accepted for a backend
ALIASES = {"compile": "torch-compile"}
#: the kNN searches of the backends that take a ``knn`` option, and those backends
KNN_SEARCHES = ("torch", "kdtree", "grid")
KNN_BACKENDS = ("torch", "torch-aot")
#: how eager PyTorch (backend ``torch``) runs RobotNet: PyTorch's kernels, the per-rank loops
#: fused (:mod:`lidarinspect.models._fused`), or all the glue between the matrix products fused
#: (:mod:`lidarinspect.models._fused_net`)
KERNELS = ("torch", "numba", "fused")


class Backend(Protocol):
    name: str

    def __call__(self, batch: np.ndarray) -> np.ndarray: ...


class TorchBackend:
    """Eager PyTorch on the CPU (or CUDA), no autograd; ``threads`` sets torch's intra-op threads.

    A sample that repeats points (cover sampling tops short windows up with copies) is evaluated
    once per distinct point when the model allows it (RobotNet:
    :func:`lidarinspect.models.segments.forward_distinct`); the output is the same up to float
    rounding, and the cost falls with the share of copies (``distinct=False``: every slot).
    ``knn``: where the kNN rows of those distinct points come from: ``"torch"`` (the model's own
    search, ``torch.topk``: eager PyTorch as it is, the reference of every parity check) or
    ``"kdtree"`` (a KD-tree per sample, :mod:`lidarinspect.models.host_knn`: ~2× faster with one
    torch thread, exact distances, equal distances lower index first) or ``"grid"``
    (:mod:`lidarinspect.models._grid_knn`: the same rows from a grid of cells, also at the k-th
    place where equal distances meet; ``benchmarks/knn_bench.py``: ~2× faster than the KD-tree on
    1 000 uniform points and ~3× on catenary batches with one thread, ~2.7× / ~4.3× with two;
    what ``segment`` uses). ``kernels``: how RobotNet runs: ``"torch"`` (PyTorch's kernels, eager as
    it is), ``"numba"`` (its per-rank loops as fused Numba loops, :mod:`lidarinspect.models._fused`:
    the same arithmetic in the same order, bit-identical outputs on every ``segment`` batch tried,
    1.20–1.28× faster per batch) or ``"fused"`` (every step between two matrix products one Numba
    loop, :mod:`lidarinspect.models._fused_net`: outputs within float32 rounding of eager's;
    what ``segment`` uses). Models other than RobotNet run as they are whatever ``kernels`` says.
    """

    name = "torch"

    def __init__(self, model: Any, device: str = "cpu", threads: int | None = None, distinct: bool = True,
                 knn: str = "torch", kernels: str = "torch") -> None:
        import torch

        from ..models import _fused
        from ..models._fused_net import FusedRobotNet
        from ..models._grid_knn import grid_rows
        from ..models.host_knn import kdtree_rows
        from ..models.segments import forward_distinct, grid_search

        if knn not in KNN_SEARCHES:
            raise ParameterError(f"knn must be one of {', '.join(KNN_SEARCHES)}, got {knn!r}")
        if kernels not in KERNELS:
            raise ParameterError(f"kernels must be one of {', '.join(KERNELS)}, got {kernels!r}")
        self.knn, self.kernels = knn, kernels
        self._fused_kernels = _fused.fused_kernels  # (imported here: deploy loads no torch until a backend is built)
        with self._fused():  # compiles (or loads) the kernels now; a missing Numba says so here
            pass
        self._search = {"kdtree": kdtree_rows, "grid": grid_search}.get(knn)  # grid: over torch's threads
        if knn == "grid":
            grid_rows(np.zeros((1, 3), np.float32), np.array([0, 1]), 1)  # compiles (or loads) the search now
        self._forward_distinct = forward_distinct
        if threads is not None:
            if threads < 1:
                raise ParameterError(f"threads must be >= 1, got {threads}")
            torch.set_num_threads(int(threads))
        self._torch = torch
        self.device = device
        self.model = model.to(device).eval()
        self.distinct = bool(distinct)
        fusable = kernels == "fused" and device == "cpu" and self.distinct and FusedRobotNet.supports(self.model)
        self._network = FusedRobotNet(self.model) if fusable else None

    def __call__(self, batch: np.ndarray) -> np.ndarray:
        batch = np.ascontiguousarray(batch, dtype=np.float32)
        if batch.ndim != 3:
            raise ParameterError(f"a batch must be (B, N, C), got shape {batch.shape}")
        with self._torch.inference_mode(), self._fused():
            points = self._torch.from_numpy(batch).to(self.device)
            out = (self._forward_distinct(self.model, points, network=self._network, search=self._search)
                   if self.distinct else self.model(points))
        return out.float().cpu().numpy()

    def _fused(self) -> Any:
        return self._fused_kernels(self.kernels == "numba")

    def warmup(self, shape: tuple[int, int, int]) -> None:
        """Run one batch of ``shape`` (B, N, C) so the first real batch pays no set-up cost."""
        self(np.zeros(shape, dtype=np.float32))

    def __repr__(self) -> str:
        return f"{type(self).__name__}(model={type(self.model).__name__}, device={self.device!r})"


def _cxx_compiler() -> str | None:
    return os.environ.get("CXX") or shutil.which("c++") or shutil.which("g++") or shutil.which("clang++")


class CompiledBackend(TorchBackend):
    """``torch.compile`` (TorchInductor) of the model: the neighbour loops and element-wise chains
    become fused C++ loops, ~1.4× the eager speed of RobotNet on a 2-core CPU.

    Compiling takes ~25 s the first time on 2 cores (a few seconds once Inductor's on-disk cache
    holds the kernels), so it pays off on large surveys; ``warmup`` compiles before the first
    batch. Shapes are static: a batch smaller than the first one is padded to its size, so the
    last batch of a survey does not trigger a second compilation. Needs a C++ compiler.
    """

    name = "torch-compile"

    def __init__(self, model: Any, device: str = "cpu", threads: int | None = None) -> None:
        if device == "cpu" and _cxx_compiler() is None:
            raise MissingTool("backend 'torch-compile' needs a C++ compiler (TorchInductor builds its kernels "
                                    "with it): install one (apt install g++) or use --backend torch")
        super().__init__(model, device=device, threads=threads, distinct=False)
        self._compiled = self._torch.compile(self.model, dynamic=False)
        self._batch: int | None = None

    def __call__(self, batch: np.ndarray) -> np.ndarray:
        batch = np.ascontiguousarray(batch, dtype=np.float32)
        if batch.ndim != 3:
            raise ParameterError(f"a batch must be (B, N, C), got shape {batch.shape}")
        b = len(batch)
        if self._batch is None or b > self._batch:
            self._batch = b
        if b < self._batch:
            batch = np.concatenate([batch, np.repeat(batch[:1], self._batch - b, axis=0)])
        with self._torch.inference_mode():
            out = self._compiled(self._torch.from_numpy(batch).to(self.device))
        return out[:b].float().cpu().numpy()


def _variant(name: str, options: dict[str, Any]) -> tuple[str, dict[str, Any]]:
    """``torch+grid+fused``-style names: a backend of :data:`KNN_BACKENDS` with its ``knn`` search
    and (``torch`` only) its ``kernels`` named after a ``+``; any order, each at most once."""
    base, *extras = name.split("+")
    base = ALIASES.get(base, base)
    if not extras:
        return base, options
    if base not in KNN_BACKENDS:
        raise ParameterError(f"backend {name!r}: only {', '.join(KNN_BACKENDS)} take +knn / +kernels variants")
    options = dict(options)
    for extra in extras:
        key = "kernels" if extra in KERNELS and base == "torch" and extra != "torch" else "knn"
        if key == "knn" and extra not in KNN_SEARCHES:
            allowed = [*KNN_SEARCHES, *(KERNELS[1:] if base == "torch" else ())]
            raise ParameterError(f"backend {name!r}: unknown variant {extra!r}; known: {', '.join(allowed)}")
        if key in options:
            raise ParameterError(f"backend {name!r}: {key} given twice")
        options[key] = extra
    return base, options


def make_backend(name: str, model: Any, **options: Any) -> Backend:
    """The backend ``name`` (see :data:`BACKENDS`) around a built model; ``torch+grid+fused``
    names the ``torch`` backend with ``knn="grid"`` and ``kernels="fused"`` (see :func:`_variant`)."""
    name, options = _variant(ALIASES.get(name, name), options)
    if name == "torch":
        return TorchBackend(model, **options)
    if name == "torch-compile":
        return CompiledBackend(model, **options)
    if name == "torch-aot":
        from .aot_backend import AotBackend

        return AotBackend(model, **options)
    if name == "onnxruntime":
        from .onnxruntime_backend import OnnxRuntimeBackend

        return OnnxRuntimeBackend(model, **options)
    if name in ("openvino", "openvino-bf16"):
        from .openvino_backend import OpenVinoBackend

        return OpenVinoBackend(model, precision="bf16" if name.endswith("bf16") else "f32", **options)
    if name == "tvm":
        from .tvm_backend import TvmBackend

        return TvmBackend(model, **options)
    if name == "auto":
        from .auto import AutoBackend

        return AutoBackend(model, **options)
    raise ParameterError(f"unknown backend '{name}'; available: {', '.join(BACKENDS)}")
