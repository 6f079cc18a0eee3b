"""`lidarinspect compile --backend tvm`: tune and build a model with Apache TVM (seed 000 §3.2)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from ..core.errors import ParameterError

__all__ = ["compile_model"]


def compile_model(
    model: Annotated[str, typer.Option("--model", help="A pretrained name (see `models --pretrained`) or a checkpoint.")] = "robotnet-catenary",
    backend: Annotated[str, typer.Option("--backend", help="Compiler: tvm.")] = "tvm",
    target: Annotated[str, typer.Option("--target", help="TVM target: 'llvm -mcpu=native', native, jetson-tx2, aarch64, "
                                        "raspberry-pi-4, or 'llvm -mtriple=... -mcpu=... -mattr=... -num-cores=N'.")] = "llvm -mcpu=native",
    trials: Annotated[int, typer.Option("--trials", help="MetaSchedule trials to add to the tuning database (0: build only).")] = 0,
    points: Annotated[int | None, typer.Option("--points", help="Points per sample (default: the checkpoint's).")] = None,
    batch: Annotated[int, typer.Option("--batch", help="Samples per forward (segment's --batch-size; 8 by default).")] = 8,
    rpc_tracker: Annotated[str | None, typer.Option("--rpc-tracker", help="HOST:PORT of a TVM RPC tracker: "
                                                   "candidates are measured on the device registered there.")] = None,
    device_key: Annotated[str | None, typer.Option("--device-key", help="The key the device registered with.")] = None,
    trials_per_round: Annotated[int, typer.Option(help="Candidates built and measured per tuning round (each task gets rounds in turn).")] = 8,
    out: Annotated[Path | None, typer.Option("-o", "--out", help="Also copy the library here (OUT.so, with OUT.json).")] = None,
) -> None:
    """Tune (--trials N) and build a model's library with TVM; `segment --backend tvm` then uses it."""
    import time

    from rich.console import Console

    if backend.lower() != "tvm":
        raise ParameterError(f"unknown compile backend {backend!r}; available: tvm (ONNX is `lidarinspect export`)")
    if trials < 0 or batch < 1 or (points is not None and points < 1):
        raise ParameterError("--trials must be >= 0, --batch and --points >= 1")
    from ..deploy._tvm_env import is_host_target, parse_target, target_text
    from ..deploy.tvm_compile import build_library, tuning_history, workspace
    from ..deploy.tvm_tune import measure_remote, parse_tracker, tune
    from ..models.pretrained import resolve_checkpoint

    console = Console(highlight=False)
    tracker = parse_tracker(rpc_tracker, device_key) if rpc_tracker else None
    tvm_target = parse_target(target)
    if not is_host_target(tvm_target) and tracker is None and trials:
        raise ParameterError(f"tuning for {target_text(tvm_target)} measures on that device: give --rpc-tracker "
                             "HOST:PORT and --device-key KEY (or --trials 0 to cross-compile untuned)")
    ckpt = resolve_checkpoint(model)
    net = ckpt.build_model().eval()
    shape = (batch, points or int(ckpt.contract.get("points_per_sample", 512)),
             int(ckpt.model_kwargs.get("in_channels", 3)))
    console.print(f"{ckpt.contract['model']['name']} at {shape[0]}×{shape[1]}×{shape[2]} for {target_text(tvm_target)}; "
                  f"workspace {workspace(net, shape, tvm_target)}")
    if trials:
        res = tune(net, shape, tvm_target, trials, tracker=tracker, trials_per_iter=trials_per_round)
        console.print(f"tuned {res.tasks} tasks: {res.trials_run} trials in {res.seconds:.0f} s "
                      f"({res.trials_total} in the database's history)")
    t0 = time.perf_counter()
    lib = build_library(net, shape, tvm_target, out=out, contract=ckpt.contract)
    history = tuning_history(workspace(net, shape, tvm_target))
    console.print(f"library {lib} ({lib.stat().st_size / 1e6:.2f} MB, {history['trials']} trials) "
                  f"built in {time.perf_counter() - t0:.1f} s")
    if tracker is not None:
        ms = measure_remote(lib, shape, tracker, model=net)
        console.print(f"on the device {tracker.key!r}: {ms:.2f} ms per forward (median of 10; "
                      "RobotNet's kNN index, an input of the library, is not included)")
    elif is_host_target(tvm_target):
        _compare_here(net, shape, tvm_target, console)


def _compare_here(net, shape, target, console) -> None:
    """Time the library against eager PyTorch on this machine and check parity."""
    import statistics
    import time

    import numpy as np

    from ..deploy.backends import TorchBackend
    from ..deploy.tvm_backend import TvmBackend

    x = (np.random.default_rng(0).random(shape) * 3).astype(np.float32)
    eager, tvm = TorchBackend(net), TvmBackend(net, target=target)
    tvm.warmup(shape)
    ms = {}
    for name, be in (("torch", eager), ("tvm", tvm)):
        be(x)
        times = []
        for _ in range(5):
            t0 = time.perf_counter()
            be(x)
            times.append(time.perf_counter() - t0)
        ms[name] = 1000 * statistics.median(times)
    ours, ref = tvm(x), eager(x)
    diff = np.abs(ours - ref)
    same = float((ours.argmax(-1) == ref.argmax(-1)).mean())
    console.print(f"here: tvm {ms['tvm']:.1f} ms, eager {ms['torch']:.1f} ms per forward "
                  f"({ms['torch'] / ms['tvm']:.2f}× eager); max |Δ log-p| {diff.max():.2e}, labels identical {100 * same:.2f} %")
