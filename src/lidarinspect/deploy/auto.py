"""``--backend auto``: measure the available backends once, keep the fastest that keeps parity.

For a model and an input shape, every candidate backend runs the same random batch; one whose
arg-max labels differ anywhere from eager PyTorch's, or whose log-probabilities differ by more
than ``TOLERANCE`` at more than 0.1 % of the values, is never chosen. (Not the maximum: in a kNN
network a point whose k-th and (k+1)-th neighbours are almost equally far may pick the other one
when a backend sums the distances in another order, which moves that point's output by up to
~0.3 — the same input is then simply on the other side of a tie, not mis-computed.) The choice and the timings are cached as JSON under
``cache_root()/auto`` (keyed by the model's weights and the shape), so later runs skip the race.
Backends that cannot be built here (a missing package or compiler) are skipped and reported.
"""

from __future__ import annotations

import json
import statistics
import time
from typing import Any

import numpy as np

from ..core._atomic import atomic_path
from ..core.errors import LidarInspectError, MissingDependency, ParameterError
from ._cache import cache_root, model_key

__all__ = ["AutoBackend", "CANDIDATES", "TOLERANCE"]

#: backends raced by 'auto' (torch-compile only when asked: its first compilation is slow; tvm
#: joins when the model was tuned for this machine and shape, torch-aot when its package is cached);
#: ``torch+grid+fused`` is eager with the grid kNN and the fused network, what ``segment`` runs
CANDIDATES = ("torch", "torch+grid+fused", "onnxruntime", "openvino")
#: max |Δ log-probability| against eager for a float32 backend to keep parity
TOLERANCE = 1e-4


def _compiled_aot(model: Any, shape: tuple[int, int, int], candidates: tuple[str, ...]) -> tuple[str, ...]:
    """('torch-aot',) when this model's AOTInductor package is already in the cache (a first
    `--backend torch-aot` run compiles it, ~1 min: too slow to start from a race)."""
    if "torch-aot" in candidates or not getattr(model, "supports_segments", False):
        return ()
    from .aot_backend import aot_package_path

    return ("torch-aot",) if aot_package_path(model, shape[2]).is_file() else ()


def _tuned_tvm(model: Any, shape: tuple[int, int, int], candidates: tuple[str, ...]) -> tuple[str, ...]:
    """('tvm',) when TVM is installed and this model and shape were tuned for this machine
    (`lidarinspect compile --trials N`); an untuned TVM build is too slow to be worth racing."""
    if "tvm" in candidates:
        return ()
    try:
        from ._tvm_env import parse_target
        from .tvm_compile import is_tuned

        return ("tvm",) if is_tuned(model, shape, parse_target("native")) else ()
    except MissingDependency:
        return ()


class AutoBackend:
    """Delegates to the fastest parity-keeping backend for the first shape it is warmed up with."""

    name = "auto"

    def __init__(self, model: Any, device: str = "cpu", threads: int | None = None,
                 candidates: tuple[str, ...] = CANDIDATES, repeats: int = 5) -> None:
        if "torch" not in candidates:
            raise ParameterError("the 'auto' backend needs 'torch' among its candidates (the parity reference)")
        self.model, self.device, self.threads = model, device, threads
        self.candidates, self.repeats = tuple(candidates), int(repeats)
        self.chosen: Any = None
        self._extra: tuple[str, ...] = ()
        self.report: dict[str, Any] = {}

    def _race(self, shape: tuple[int, int, int]) -> dict[str, Any]:
        from .backends import make_backend

        x = (np.random.default_rng(0).random(shape) * 3).astype(np.float32)
        built, timings, parity, skipped = {}, {}, {}, {}
        for name in self.candidates + self._extra:
            try:
                be = make_backend(name, self.model, device=self.device, threads=self.threads)
                be.warmup(shape)
            except LidarInspectError as exc:  # a missing package / compiler: skip it, say why
                skipped[name] = str(exc)
                continue
            built[name] = be
            times = []
            for _ in range(self.repeats):
                t0 = time.perf_counter()
                be(x)
                times.append(time.perf_counter() - t0)
            timings[name] = 1000.0 * statistics.median(times)
        ref = built["torch"](x)
        for name, be in built.items():
            out = be(x)
            diff = np.abs(out - ref)
            parity[name] = {"max_abs_logp": float(diff.max()), "p999_abs_logp": float(np.quantile(diff, 0.999)),
                            "labels_identical": bool((out.argmax(-1) == ref.argmax(-1)).all())}
        ok = [n for n in built if parity[n]["p999_abs_logp"] <= TOLERANCE and parity[n]["labels_identical"]]
        best = min(ok, key=lambda n: timings[n])
        self._built = built
        return {"chosen": best, "shape": list(shape), "ms": timings, "parity": parity, "skipped": skipped}

    def _race_candidates(self, shape: tuple[int, int, int]) -> tuple[str, ...]:
        """The candidates, plus a tuned TVM library and a cached torch-aot package for ``shape``."""
        return (self.candidates + _tuned_tvm(self.model, shape, self.candidates)
                + _compiled_aot(self.model, shape, self.candidates))

    def warmup(self, shape: tuple[int, int, int]) -> None:
        import torch

        self._extra = self._race_candidates(tuple(shape))[len(self.candidates):]
        key = model_key(self.model, tuple(shape), self.candidates + self._extra, self.threads, torch.__version__)
        path = cache_root() / "auto" / f"{key}.json"
        self._built: dict[str, Any] = {}
        if path.is_file():
            self.report = json.loads(path.read_text(encoding="utf-8"))
        else:
            self.report = self._race(shape)
            path.parent.mkdir(parents=True, exist_ok=True)
            with atomic_path(path) as tmp:
                tmp.write_text(json.dumps(self.report, indent=2), encoding="utf-8")
        name = self.report["chosen"]
        if name in self._built:
            self.chosen = self._built[name]
        else:
            from .backends import make_backend

            self.chosen = make_backend(name, self.model, device=self.device, threads=self.threads)
            self.chosen.warmup(shape)
        self._built = {}
        self.name = f"auto:{name}"

    def __call__(self, batch: np.ndarray) -> np.ndarray:
        if self.chosen is None:
            self.warmup(tuple(np.shape(batch)))
        return self.chosen(batch)

    def __repr__(self) -> str:
        return f"AutoBackend(chosen={self.report.get('chosen')!r}, candidates={self.candidates})"
