"""A model to a TVM library: ``torch.export`` → Relax → (tuned) build → a cached shared library.

Shapes: the library is built for one input shape (B, N, C) — TVM schedules are tuned per shape —
and maps (B, N, C) float32 to (B, N, K) log-probabilities.

Each architecture, shape and target gets a folder ``cache_root()/tvm/<key>/`` (the key hashes the
layer names and shapes, the input shape, the target and TVM's version) holding the MetaSchedule
database (``database_*.json``, reused and extended by every later tune: schedules depend on the
shapes, not the weights, so a retrained model keeps its tuning), the tuning history
(``tuning.json``) and the libraries, one per set of weights and state of the database
(``lib-<weights>-<records>.so``), so a changed model never reuses a stale library.
"""

from __future__ import annotations

import hashlib
import json
import tempfile
from pathlib import Path
from typing import Any

from ..core._atomic import atomic_path
from ..core.errors import ParameterError
from ._cache import cache_root, model_key, structure_key
from ._tvm_env import cross_compiler, import_tvm, is_host_target, target_text
from ._tvm_graph import CONVERTERS, GRAPH_VERSION, export_module, takes_neighbours

__all__ = ["to_relax", "fuse_for_tuning", "workspace", "is_tuned", "build_library", "load_library", "tuning_history"]


def to_relax(model: Any, shape: tuple[int, int, int]) -> Any:
    """The model as a Relax ``IRModule`` with its weights bound, traced by ``torch.export`` at ``shape``
    (without its kNN when it allows, see :mod:`._tvm_graph`: then ``main`` takes the points and the
    (B, N, k) int64 neighbour index)."""
    import torch

    import_tvm()
    from tvm.relax.frontend.torch import from_exported_program

    if len(shape) != 3 or min(shape) < 1:
        raise ParameterError(f"a TVM build needs an input shape (B, N, C) of positive sizes, got {shape}")
    example = torch.rand(*shape, generator=torch.Generator().manual_seed(0))
    args: tuple[Any, ...] = (example,)
    with torch.no_grad():
        if takes_neighbours(model):
            args = (example, model.eval().neighbours(example[..., :3].contiguous()))
        exported = torch.export.export(export_module(model.eval()), args)
    return from_exported_program(exported, keep_params_as_input=False, custom_convert_map=CONVERTERS)


def fuse_for_tuning(mod: Any, target: Any) -> Any:
    """Legalize and fuse ``mod`` as MetaSchedule's ``compile_relax`` does, so tuned tasks match the build."""
    tvm = import_tvm()
    from tvm import relax
    from tvm.relax import pipeline

    passes = [*pipeline.library_dispatch_passes(target), relax.transform.LegalizeOps(),
              relax.transform.AnnotateTIROpPattern(), relax.transform.FoldConstant(), relax.transform.FuseOps(),
              relax.transform.FuseTIR()]
    with target:
        return tvm.transform.Sequential(passes)(mod)


def workspace(model: Any, shape: tuple[int, int, int], target: Any, create: bool = True) -> Path:
    """The cache folder of this architecture, input shape and target (created unless ``create=False``)."""
    tvm = import_tvm()
    key = structure_key(model, tuple(int(s) for s in shape), target_text(target), tvm.__version__, GRAPH_VERSION)
    path = cache_root() / "tvm" / f"{type(model).__name__.lower()}-{key}"
    if create:
        path.mkdir(parents=True, exist_ok=True)
    return path


def is_tuned(model: Any, shape: tuple[int, int, int], target: Any) -> bool:
    """Whether the workspace of this model, shape and target holds tuning records."""
    return _records_digest(workspace(model, shape, target, create=False)) != "untuned"


def tuning_history(work: Path) -> dict[str, Any]:
    """``tuning.json`` of a workspace: total trials so far and one entry per tuning run."""
    path = work / "tuning.json"
    if path.is_file():
        return json.loads(path.read_text(encoding="utf-8"))
    return {"trials": 0, "runs": []}


def _records_digest(work: Path) -> str:
    records = work / "database_tuning_record.json"
    if not records.is_file() or records.stat().st_size == 0:
        return "untuned"
    return hashlib.sha256(records.read_bytes()).hexdigest()[:16]


def build_library(model: Any, shape: tuple[int, int, int], target: Any, out: Path | None = None,
                  contract: dict[str, Any] | None = None) -> Path:
    """Build (or reuse) the library of ``model`` at ``shape`` for ``target`` with the best schedules in
    its workspace's database (none yet: TVM's untuned default). Returns the library path; a JSON
    with the same stem beside it records the shape, target, trials and ``contract``. A target of
    another machine (an aarch64 robot) is cross-compiled (needs its ``<triple>-g++``)."""
    tvm = import_tvm()
    from tvm.s_tir import meta_schedule as ms

    work = workspace(model, shape, target)
    digest = _records_digest(work)
    lib = work / f"lib-{model_key(model)[:12]}-{digest}.so"
    built = not lib.is_file()
    if built:
        fcompile = cross_compiler(target)  # a missing cross-compiler fails before minutes of work
        mod = to_relax(model, shape)
        if digest == "untuned":
            executable = tvm.compile(mod, target=target)
        else:
            database = ms.database.JSONDatabase(path_workload=str(work / "database_workload.json"),
                                                path_tuning_record=str(work / "database_tuning_record.json"))
            executable = ms.relax_integration.compile_relax(database, mod, target, params=None)
        with tempfile.TemporaryDirectory(dir=work) as scratch, atomic_path(lib) as tmp:
            so = Path(scratch) / "lib.so"  # export_library picks the linker by the suffix
            executable.export_library(str(so), **({"fcompile": fcompile} if fcompile else {}))
            so.replace(tmp)
    inputs = ["points (B, N, C) float32"]
    if takes_neighbours(model):
        inputs.append(f"idx (B, N, {model.k}) int64: the model's kNN index, nearest first (RobotNet.neighbours)")
    meta = {"shape": list(shape), "inputs": inputs, "target": target_text(target), "runs_here": is_host_target(target),
            "tvm": tvm.__version__, "trials": tuning_history(work)["trials"], "database": digest,
            "contract": contract}
    if built or not lib.with_suffix(".json").is_file():  # not on every open: a backend passes no contract
        lib.with_suffix(".json").write_text(json.dumps(meta, indent=2), encoding="utf-8")
    if out is None:
        return lib
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(out) as tmp:
        tmp.write_bytes(lib.read_bytes())
    with atomic_path(out.with_suffix(".json")) as tmp:
        tmp.write_text(json.dumps(meta, indent=2), encoding="utf-8")
    return out


def load_library(path: Path, device: str = "cpu") -> Any:
    """A Relax virtual machine over a library built for this machine."""
    tvm = import_tvm()
    from tvm import relax

    lib = tvm.runtime.load_module(str(path))
    return relax.VirtualMachine(lib, tvm.cpu() if device == "cpu" else tvm.device(device))
