"""``--backend torch-aot``: the network compiled ahead of time by AOTInductor, run on distinct points.

Eager RobotNet spends most of its time in chains of small element-wise kernels (16 neighbour
ranks of gather → subtract → ReLU → multiply-add per block). TorchInductor fuses each chain into
one C++ loop nest. Unlike ``torch-compile`` (a just-in-time compile of the padded forward in
every process, static shapes), this backend:

* compiles the network *without* its kNN, on the row of distinct points that
  :func:`lidarinspect.models.segments.forward_distinct` feeds it. So it skips the copies a short
  window is topped up with, as eager does. The kNN (``knn``: as :class:`TorchBackend`'s) and the
  bookkeeping stay outside;
* exports it once with ``torch.export``, with the number of points and of samples dynamic, and
  compiles it with ``torch._inductor.aoti_compile_and_package`` into a ``.pt2`` package;
* keeps the package under ``cache_root()/aot``, keyed by the weights, the input channels,
  torch's version, the machine and the CPU's vector ISA. The first use on a machine compiles
  (~40 s on 2 cores); later processes load it in milliseconds. A package that cannot be loaded
  is compiled again.

Outputs equal eager's up to float rounding (the sums in another order). Needs a C++ compiler.

Shapes: batch (B, N, C) float32 → (B, N, K) log-probabilities, as every backend.
"""

from __future__ import annotations

import platform
from pathlib import Path
from typing import Any

import numpy as np

from ..core._atomic import atomic_path
from ..core.errors import MissingTool, ParameterError
from ._cache import cache_root, model_key
from .backends import TorchBackend, _cxx_compiler
from .onnxruntime_backend import GraphBackend

__all__ = ["AotBackend", "aot_package_path"]

#: bump when the exported graph changes (its inputs, or the forms the network takes in export)
GRAPH_VERSION = 2


def _machine() -> tuple[str, str]:
    import torch

    return platform.machine(), str(torch.backends.cpu.get_cpu_capability())


def aot_package_path(model: Any, channels: int) -> Path:
    """Where the compiled package of ``model`` for ``channels`` input channels lives (built or not)."""
    import torch

    key = model_key(model, channels, torch.__version__, _machine(), GRAPH_VERSION)
    return cache_root() / "aot" / f"{type(model).__name__.lower()}-{key}.pt2"


def _network_module(model: Any) -> Any:
    """``model.forward_with_neighbours`` as a module of plain tensors (what ``torch.export`` takes).
    Shapes: points (1, M, C), idx (1, M, k), seg (M,), weight (M, 1), total (S, 1) → (1, M, K)."""
    import torch

    from ..models.segments import Segments

    class DistinctNetwork(torch.nn.Module):
        def __init__(self) -> None:
            super().__init__()
            self.net = model

        def forward(self, points: torch.Tensor, idx: torch.Tensor, seg: torch.Tensor, weight: torch.Tensor,
                    total: torch.Tensor) -> torch.Tensor:
            return self.net.forward_with_neighbours(points, idx, Segments(seg, weight, total, total.shape[0]))

    return DistinctNetwork().eval()


def compile_package(model: Any, channels: int, dest: Path) -> None:
    """Export and compile the distinct-point network of ``model`` into the package ``dest``."""
    import torch

    from ..models.networks.robotnet import rank_loops

    k = int(model.k)
    g = torch.Generator().manual_seed(0)
    m, s = 64, 2  # two samples of 32 points end to end
    example = (torch.rand(1, m, channels, generator=g), torch.randint(0, m, (1, m, k), generator=g),
               torch.arange(m) * s // m, torch.ones(m, 1), torch.full((s, 1), m / s))
    points_dim = torch.export.Dim("points", min=2, max=1 << 24)
    samples_dim = torch.export.Dim("samples", min=1, max=1 << 20)
    shapes = ({1: points_dim}, {1: points_dim}, {0: points_dim}, {0: points_dim}, {0: samples_dim})
    with torch.no_grad(), rank_loops():
        program = torch.export.export(_network_module(model), example, dynamic_shapes=shapes)
        dest.parent.mkdir(parents=True, exist_ok=True)
        with atomic_path(dest) as tmp:
            staged = tmp.with_suffix(".pt2")  # AOTInductor wants a .pt2 name
            try:
                torch._inductor.aoti_compile_and_package(program, package_path=str(staged))
                staged.replace(tmp)
            finally:
                staged.unlink(missing_ok=True)


def _load(path: Path) -> Any:
    """The package's runner: torch's C++ loader straight away (~5 ms; ``aoti_load_package`` first
    imports TorchInductor, ~1.3 s, and parses the call spec on every call)."""
    import torch

    return torch._C._aoti.AOTIModelPackageLoader(str(path), "model", False, 1, -1)


class AotBackend(GraphBackend, TorchBackend):
    """RobotNet's network compiled by AOTInductor (see the module docstring); kNN in eager PyTorch.
    The batch checks and the package opened on the first batch are :class:`GraphBackend`'s."""

    name = "torch-aot"

    def __init__(self, model: Any, device: str = "cpu", threads: int | None = None, knn: str = "torch") -> None:
        if device != "cpu":
            raise ParameterError(f"the torch-aot backend runs on the CPU, not {device!r}")
        if not getattr(model, "supports_segments", False):
            raise ParameterError(f"the torch-aot backend runs networks that take a kNN index (RobotNet), not "
                                 f"{type(model).__name__}; use --backend torch-compile or onnxruntime")
        if _cxx_compiler() is None:
            raise MissingTool("backend 'torch-aot' needs a C++ compiler (AOTInductor builds the network with it): "
                              "install one (apt install g++) or use --backend torch")
        super().__init__(model, device=device, threads=threads, distinct=True, knn=knn)
        self._runner: Any = None
        self.path: Path | None = None
        self.compiled_now = False

    def _open(self, channels: int) -> None:
        path = aot_package_path(self.model, channels)
        if not path.is_file():
            compile_package(self.model, channels, path)
            self.compiled_now = True
        try:
            self._runner = _load(path)
        except (RuntimeError, OSError, ValueError):  # a damaged or foreign package: build it again
            path.unlink(missing_ok=True)
            compile_package(self.model, channels, path)
            self.compiled_now = True
            self._runner = _load(path)
        self.path = path

    def _network(self, points: Any, idx: Any, segments: Any) -> Any:
        return self._runner.boxed_run([points, idx, segments.seg, segments.weight, segments.total])[0]

    def _run(self, batch: np.ndarray) -> np.ndarray:
        with self._torch.inference_mode():
            out = self._forward_distinct(self.model, self._torch.from_numpy(batch), network=self._network,
                                         search=self._search)
        return out.float().numpy()

    def __repr__(self) -> str:
        return f"AotBackend(model={type(self.model).__name__}, path={self.path})"
