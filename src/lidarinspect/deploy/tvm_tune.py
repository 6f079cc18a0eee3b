"""MetaSchedule auto-tuning of a model, locally or on a remote device through an RPC tracker (seed 000 §3.2).

The seed's workflow: tuning tasks are extracted from the model; the tuner on a server proposes
schedules, builds them (cross-compiling for the robot), and an RPC tracker hands each build to a
device registered under a key, which measures it; an XGBoost cost model steers the search.

    python -m tvm.exec.rpc_tracker --host 0.0.0.0 --port 9190                    # on the server
    python -m tvm.exec.rpc_server --tracker SERVER:9190 --key tx2                 # on the robot
    lidarinspect compile --model robotnet-catenary --target jetson-tx2 --trials 1200 \\
        --rpc-tracker SERVER:9190 --device-key tx2                                # on the server

Tuning records go to the workspace's JSON database (:func:`tvm_compile.workspace`) as each batch
of measurements returns; a later run starts from them and adds its own trials.
"""

from __future__ import annotations

import json
import statistics
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..core._atomic import atomic_path
from ..core.errors import LidarInspectError, ParameterError
from ._tvm_env import (
    FAST_BUILD,
    import_tvm,
    local_alloc,
    register_fast_build,
    rpc_alloc,
    target_text,
)
from ._tvm_graph import host_neighbours, takes_neighbours
from .tvm_compile import fuse_for_tuning, to_relax, tuning_history, workspace

__all__ = ["Tracker", "TuneResult", "parse_tracker", "tune", "measure_remote", "RemoteError"]


class RemoteError(LidarInspectError):
    """The RPC tracker or the device registered with it could not be reached or used."""

    exit_code = 12


@dataclass(frozen=True)
class Tracker:
    """Where the RPC tracker listens and the key the device registered with."""

    host: str
    port: int
    key: str


def parse_tracker(text: str, key: str | None) -> Tracker:
    """``HOST:PORT`` and a device key → :class:`Tracker`."""
    host, sep, port = str(text).rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise ParameterError(f"--rpc-tracker must be HOST:PORT (e.g. 127.0.0.1:9190), got {text!r}")
    if not key:
        raise ParameterError("--rpc-tracker needs --device-key: the key the device registered with "
                             "(python -m tvm.exec.rpc_server --tracker HOST:PORT --key KEY)")
    return Tracker(host, int(port), key)


@dataclass
class TuneResult:
    work_dir: Path
    tasks: int
    trials_run: int
    trials_total: int
    seconds: float


def _check_tracker(tracker: Tracker) -> None:
    from tvm import rpc

    try:
        summary = rpc.connect_tracker(tracker.host, tracker.port).summary()
    except (OSError, RuntimeError) as exc:
        raise RemoteError(f"no RPC tracker answers at {tracker.host}:{tracker.port} ({exc}); start one with "
                          f"python -m tvm.exec.rpc_tracker --host 0.0.0.0 --port {tracker.port}") from None
    keys = {str(k).split(":")[0] for k in summary.get("queue_info", {})}
    keys |= {str(s.get("key", "")).split(":")[-1] for s in summary.get("server_info", [])}
    if tracker.key not in keys:
        raise RemoteError(f"no device is registered with key {tracker.key!r} at {tracker.host}:{tracker.port} "
                          f"(registered: {', '.join(sorted(k for k in keys if k)) or 'none'}); on the device run "
                          f"python -m tvm.exec.rpc_server --tracker {tracker.host}:{tracker.port} --key {tracker.key}")


def tune(model: Any, shape: tuple[int, int, int], target: Any, trials: int, *, tracker: Tracker | None = None,
         trials_per_iter: int = 8, builders: int | None = None, seed: int | None = 0) -> TuneResult:
    """Tune ``model`` at ``shape`` for ``target`` for ``trials`` more measured trials, adding them to
    the workspace's database (created on the first run, extended by later ones)."""
    import_tvm()
    from tvm.s_tir import meta_schedule as ms

    if trials < 1:
        raise ParameterError(f"--trials must be >= 1, got {trials}")
    if tracker is not None:
        _check_tracker(tracker)  # before minutes of tracing and task extraction
    work = workspace(model, shape, target)
    mod = fuse_for_tuning(to_relax(model, shape), target)
    tasks = ms.relax_integration.extract_tasks(mod, target)
    builder = ms.builder.LocalBuilder(max_workers=builders, f_build=FAST_BUILD, initializer=register_fast_build,
                                      timeout_sec=120.0)
    evaluator = ms.runner.EvaluatorConfig(number=3, repeat=1, min_repeat_ms=50)
    if tracker is None:
        runner: Any = ms.runner.LocalRunner(evaluator_config=evaluator, f_alloc_argument=local_alloc)
    else:
        config = ms.runner.RPCConfig(tracker_host=tracker.host, tracker_port=tracker.port,
                                     tracker_key=tracker.key, session_timeout_sec=120)
        runner = ms.runner.RPCRunner(rpc_config=config, evaluator_config=evaluator, f_alloc_argument=rpc_alloc)
    database = ms.database.JSONDatabase(path_workload=str(work / "database_workload.json"),
                                        path_tuning_record=str(work / "database_tuning_record.json"))
    t0 = time.perf_counter()
    ms.relax_integration.tune_relax(mod=mod, params={}, target=target, work_dir=str(work), max_trials_global=trials,
                                    num_trials_per_iter=trials_per_iter, builder=builder, runner=runner,
                                    database=database, seed=seed)
    seconds = time.perf_counter() - t0
    history = tuning_history(work)
    history["trials"] += trials
    history["runs"].append({"trials": trials, "seconds": round(seconds, 1), "target": target_text(target),
                            "device": f"rpc {tracker.host}:{tracker.port} key {tracker.key}" if tracker else "local",
                            "finished": time.strftime("%Y-%m-%dT%H:%M:%S")})
    with atomic_path(work / "tuning.json") as tmp:
        tmp.write_text(json.dumps(history, indent=2), encoding="utf-8")
    return TuneResult(work, len(tasks), trials, history["trials"], seconds)


def measure_remote(library: Path, shape: tuple[int, int, int], tracker: Tracker, model: Any = None,
                   repeats: int = 10) -> float:
    """Median milliseconds of one forward of ``library`` on the device behind ``tracker``. For a
    library that takes the kNN index (``model`` given, see ``_tvm_graph``) the index is computed
    here and sent along; its time is not included."""
    tvm = import_tvm()
    from tvm import relax, rpc

    try:
        remote = rpc.connect_tracker(tracker.host, tracker.port).request(tracker.key, session_timeout=120)
    except (OSError, RuntimeError) as exc:
        raise RemoteError(f"cannot get the device {tracker.key!r} from {tracker.host}:{tracker.port}: {exc}") from None
    remote.upload(str(library))
    vm = relax.VirtualMachine(remote.load_module(Path(library).name), remote.cpu())
    points = (np.random.default_rng(0).random(shape) * 3).astype(np.float32)
    args = [tvm.runtime.tensor(points, device=remote.cpu())]
    if model is not None and takes_neighbours(model):
        args.append(tvm.runtime.tensor(host_neighbours(points, model.k), device=remote.cpu()))
    vm.set_input("main", *args)
    timer = vm.time_evaluator("invoke_stateful", remote.cpu(), number=1, repeat=repeats)
    return 1000.0 * statistics.median(timer("main").results)
