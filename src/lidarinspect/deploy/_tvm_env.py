"""Apache TVM, imported lazily: the install hint, target strings, and a fast MetaSchedule builder.

TVM 0.27 refuses the classic ``"llvm -mcpu=native"`` string (it takes JSON dicts only); users and the
seed speak that form, so :func:`parse_target` accepts it, ``native`` resolved to this machine's CPU,
and named robot targets (:data:`NAMED_TARGETS`). See ``../shared/notes/tvm-0.27.md``.
"""

from __future__ import annotations

import os
import platform
from typing import Any

from ..core.errors import MissingDependency, ParameterError

__all__ = ["NAMED_TARGETS", "import_tvm", "parse_target", "target_text", "is_host_target", "cross_compiler",
           "register_fast_build", "FAST_BUILD", "local_alloc", "rpc_alloc"]

#: shorthand names for robot targets (the seed's robot is a Jetson TX2: 4 Cortex-A57 cores + 2 Denver2)
NAMED_TARGETS: dict[str, dict[str, Any]] = {
    "jetson-tx2": {"kind": "llvm", "mtriple": "aarch64-linux-gnu", "mcpu": "cortex-a57", "mattr": ["+neon"],
                   "num-cores": 4},
    "aarch64": {"kind": "llvm", "mtriple": "aarch64-linux-gnu", "mattr": ["+neon"]},
    "raspberry-pi-4": {"kind": "llvm", "mtriple": "aarch64-linux-gnu", "mcpu": "cortex-a72", "mattr": ["+neon"],
                       "num-cores": 4},
}
#: the global function name of the builder that skips TVM's 25 s tensor-intrinsic import per worker
FAST_BUILD = "lidarinspect.tvm.fast_build"


def import_tvm() -> Any:
    """The ``tvm`` module, or :class:`MissingDependency` with the pip command."""
    try:
        import tvm
        from tvm import relax  # noqa: F401  (the Relax frontend is what we use)
    except ImportError:
        raise MissingDependency("apache-tvm", "tvm", "the TVM backend") from None
    return tvm


def _host_cpu() -> str:
    from tvm.target import codegen

    return str(codegen.llvm_get_system_cpu())


def parse_target(text: str | dict[str, Any]) -> Any:
    """A ``tvm.target.Target`` from ``text``: a named target (``jetson-tx2``), a JSON-style dict, or
    the classic form ``llvm -mcpu=native -mtriple=aarch64-linux-gnu -mattr=+neon,+fp-armv8 -num-cores=4``
    (``native`` is this machine's CPU; a bare ``llvm`` or ``native`` means this machine with all its cores)."""
    tvm = import_tvm()
    if isinstance(text, tvm.target.Target):
        return text
    if isinstance(text, dict):
        spec = dict(text)
    else:
        words = str(text).split()
        if not words:
            raise ParameterError("an empty TVM target; try --target native or --target 'llvm -mcpu=native'")
        if words[0] in NAMED_TARGETS and len(words) == 1:
            spec = dict(NAMED_TARGETS[words[0]])
        elif words[0] in ("llvm", "native"):
            spec = {"kind": "llvm"}
            if words[0] == "native":
                spec["mcpu"] = "native"
            for word in words[1:]:
                key, sep, value = word.lstrip("-").partition("=")
                if not word.startswith("-") or not sep or not value:
                    raise ParameterError(f"cannot read {word!r} in the TVM target {text!r}: options are -key=value, "
                                         "e.g. 'llvm -mcpu=native -num-cores=2'")
                spec[key] = value.split(",") if key in ("mattr", "libs") else value
        else:
            raise ParameterError(f"unknown TVM target {text!r}: use 'llvm -mcpu=native', 'native' or one of "
                                 f"{', '.join(NAMED_TARGETS)}")
    cross = "mtriple" in spec and not str(spec["mtriple"]).startswith(platform.machine())
    if spec.get("mcpu") == "native":
        if cross:
            raise ParameterError(f"-mcpu=native names this machine's CPU, not the {spec['mtriple']} target's; "
                                 "name the robot's CPU (e.g. -mcpu=cortex-a57)")
        spec["mcpu"] = _host_cpu()
    if "num-cores" in spec:
        try:
            spec["num-cores"] = int(spec["num-cores"])
        except ValueError:
            raise ParameterError(f"-num-cores must be an integer, got {spec['num-cores']!r}") from None
    elif not cross:
        spec["num-cores"] = os.cpu_count() or 1
    try:
        return tvm.target.Target(spec)
    except Exception as exc:  # noqa: BLE001  (TVM raises its own error types from C++)
        raise ParameterError(f"TVM does not accept the target {spec}: {exc}") from None


def target_text(target: Any) -> str:
    """A short stable description of a target (for cache keys and reports)."""
    attrs = target.attrs
    parts = [target.kind.name]
    for key in ("mtriple", "mcpu", "mattr", "num-cores"):
        if key in attrs:
            value = attrs[key]
            value = ",".join(str(v) for v in value) if key == "mattr" else str(value)
            parts.append(f"-{key}={value}")
    return " ".join(parts)


def is_host_target(target: Any) -> bool:
    """Whether code built for ``target`` runs on this machine."""
    triple = str(target.attrs["mtriple"]) if "mtriple" in target.attrs else ""
    return not triple or triple.startswith(platform.machine())


def cross_compiler(target: Any) -> Any:
    """The ``fcompile`` that links a library for ``target`` (None for this machine), or MissingTool."""
    if is_host_target(target):
        return None
    import shutil

    from tvm.support import cc

    from ..core.errors import MissingTool

    triple = str(target.attrs["mtriple"])
    compiler = f"{triple}-g++"
    if shutil.which(compiler) is None:
        arch = triple.split("-")[0]
        raise MissingTool(f"cross-compiling for {triple} needs {compiler}: install it with "
                          f"apt install g++-{arch}-linux-gnu")
    return cc.cross_compiler(compiler)


def _fast_build(mod: Any, target: Any, _params: Any) -> Any:
    """MetaSchedule's default build, minus ``import tvm.s_tir.tensor_intrin`` (25 s per worker, and
    each tuning round starts fresh workers); a float32 CPU schedule tensorizes nothing."""
    from tvm.driver import build as tvm_build
    from tvm.s_tir.transform import RemoveWeightLayoutRewriteBlock

    mod = RemoveWeightLayoutRewriteBlock(skip_tensor_rewrite=True)(mod)
    return tvm_build(mod, target=target)


def register_fast_build() -> None:
    """Register :data:`FAST_BUILD` in this process (the builder's worker initializer)."""
    import tvm

    tvm.register_global_func(FAST_BUILD, _fast_build, override=True)


def _in_bounds(random_fill: Any) -> Any:
    """A fill that writes zeros into integer tensors and random values into the others. The
    runner's default random int64 values make every gather (``take``) read out of bounds and
    crash the measurement, so gathers were never tuned; index 0 is always in bounds."""
    import numpy as np

    def fill(arg: Any) -> None:
        dtype = str(arg.dtype)
        if dtype.startswith(("int", "uint")):
            arg.copyfrom(np.zeros(tuple(int(s) for s in arg.shape), dtype=dtype))
        else:
            random_fill(arg)

    return fill


def local_alloc(device: Any, args_info: Any, alloc_repeat: int) -> Any:
    """``LocalRunner(f_alloc_argument=...)``: the default allocation with in-bounds indices."""
    from tvm.s_tir.meta_schedule.runner.utils import alloc_argument_common
    from tvm.s_tir.meta_schedule.utils import get_global_func_with_default_on_worker

    fill = get_global_func_with_default_on_worker("tvm.contrib.random.random_fill_for_measure", None)
    return alloc_argument_common(_in_bounds(fill), device, args_info, alloc_repeat)


def rpc_alloc(session: Any, device: Any, args_info: Any, alloc_repeat: int) -> Any:
    """``RPCRunner(f_alloc_argument=...)``: the same on the remote device."""
    from tvm.s_tir.meta_schedule.runner.utils import alloc_argument_common

    fill = session.get_function("tvm.contrib.random.random_fill_for_measure")
    return alloc_argument_common(_in_bounds(fill), device, args_info, alloc_repeat)
