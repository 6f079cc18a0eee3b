"""Model runtime on every backend — seed 000 Figs. 9–10 on this machine.

    python benchmarks/runtime_bench.py [--points 1000] [--batches 1,16] [--repeats 10]
        [--backends torch,torch-compile,onnxruntime,openvino,openvino-bf16,tvm] [--threads 2]

A backend NAME+kdtree (``torch+kdtree``, ``torch-aot+kdtree``) is that backend with its kNN rows from
a KD-tree per sample (``models.host_knn``) instead of the model's ``torch.topk``, ``+grid`` from
a grid of cells per sample (``models._grid_knn``); ``+numba``
(``torch+kdtree+numba``) adds the fused Numba per-rank loops (``models._fused``) to ``torch``,
``+fused`` (``torch+grid+fused``, what ``segment`` runs) runs all the glue
between the matrix products fused (``models._fused_net``); plain ``torch`` is eager PyTorch as it
is, the reference of every ratio and parity figure.

RobotNet (the shipped robotnet-catenary: 8 classes, xyz input) on each backend, and the baselines (PointNet, PointNet++ SSG /
MSG, Lin et al.'s kNN model) on eager PyTorch, all in this one process, taking turns forward by
forward at each batch size (two timed forwards a turn, after an untimed one); every figure is
the median of --repeats timed forwards (the
compiled backends' compilation is reported separately). ``tvm`` runs the library tuned for
batch 1 × --points (`lidarinspect compile --points N --batch 1 --trials T`, or
benchmarks/tvm_trials_bench.py; untuned without them; its trial count is printed); a batch of 16
runs as 16 calls of it. Parity against eager is printed for
each backend: the largest |Δ log-probability| (a kNN near-tie flipped by float rounding shows up
here), its 99.9th percentile, and the share of identical arg-max labels.
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Callable
from typing import Any

import numpy as np

BASELINES = ("pointnet", "pointnet2_ssg", "pointnet2_msg", "lin_knn")


def _turns_ms(fns: dict[str, Callable[[np.ndarray], Any]], x: np.ndarray, repeats: int,
              per_turn: int = 2) -> dict[str, float]:
    """Median ms of each function on ``x`` over ``repeats`` timed forwards, the functions taking
    turns ``per_turn`` timed forwards at a time, each turn after a 50 ms pause and one untimed
    forward (so every timed forward finds the caches as a robot labelling frame after frame does;
    the pause, a precaution, lets the thread pools of the backend before wind down: ONNX Runtime's
    and OpenVINO's spin for a while after a run). Taking turns because this machine's speed
    drifts by up to 2× between minutes: a ratio is only fair between timings taken at the same
    time. (A call with OpenVINO once ran the fused form at 8.16 ms against 5.47 ms without it: not
    its threads but its ``libtbb``, which put Numba on TBB; :mod:`lidarinspect.models._threads`
    now asks for OpenMP.)"""
    times: dict[str, list[float]] = {name: [] for name in fns}
    for _ in range(-(-repeats // per_turn)):
        for name, fn in fns.items():
            time.sleep(0.05)  # (see the docstring)
            fn(x)
            for _ in range(per_turn):
                t0 = time.perf_counter()
                fn(x)
                times[name].append(time.perf_counter() - t0)
    return {name: 1000.0 * statistics.median(v[:repeats]) for name, v in times.items()}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--points", type=int, default=1000)
    p.add_argument("--batches", default="1,16")
    p.add_argument("--repeats", type=int, default=10)
    p.add_argument("--backends", default="torch,torch-compile,onnxruntime,openvino,openvino-bf16,tvm")
    p.add_argument("--model", default="robotnet-catenary", help="a shipped name or a RobotNet checkpoint")
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--skip-baselines", action="store_true")
    args = p.parse_args()

    import torch

    from lidarinspect.deploy import make_backend
    from lidarinspect.models import create_model
    from lidarinspect.models.pretrained import resolve_checkpoint

    torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    robotnet = resolve_checkpoint(args.model).build_model().eval()
    backends = {}
    for name in args.backends.split(","):
        t0 = time.perf_counter()
        be = make_backend(name, robotnet, threads=args.threads)  # e.g. torch+kdtree+numba
        be.warmup((1, args.points, 3))
        backends[name] = be
        extra = ""
        if name == "tvm":
            from lidarinspect.deploy.tvm_compile import tuning_history

            extra = f"; {tuning_history(be.library.parent)['trials']} tuning trials, {be.library.name}"
        print(f"backend {name:<12} ready in {time.perf_counter() - t0:6.1f} s (export / compile included{extra})",
              flush=True)
    eager = backends.get("torch") or make_backend("torch", robotnet, threads=args.threads)  # knn="torch"
    rows = []
    baselines = {} if args.skip_baselines else {
        name: make_backend("torch", create_model(name, num_classes=8, in_channels=3).eval(), threads=args.threads)
        for name in BASELINES}
    for b in (int(v) for v in args.batches.split(",")):
        x = (np.random.default_rng(b).random((b, args.points, 3)) * 3).astype(np.float32)
        ref = eager(x)
        for name, be in backends.items():
            if b > 1 and name.startswith("torch-compile"):
                be.warmup((b, args.points, 3))  # a new static shape: compiled before timing
        turns = {"eager": eager, **{f"robotnet [{n}]": be for n, be in backends.items() if n != "torch"},
                 **{f"{n} [torch]": be for n, be in baselines.items()}}
        ms = _turns_ms(turns, x, args.repeats)
        base_ms = ms["eager"]
        for name, be in backends.items():
            t = base_ms if name == "torch" else ms[f"robotnet [{name}]"]
            out = be(x)
            err = float(np.abs(out - ref).max())
            p999 = float(np.quantile(np.abs(out - ref), 0.999))
            agree = float((out.argmax(-1) == ref.argmax(-1)).mean())
            dprob = float(np.abs(np.exp(out) - np.exp(ref)).max())  # rounding at log p ≈ −50 is not an error
            exact = p999 <= 1e-4 and agree == 1.0  # parity kept: may count as "the best backend"
            rows.append((f"robotnet [{name}]", b, t, base_ms / t, err, agree, exact))
            print(f"robotnet [{name:<11}] batch {b:>2} x {args.points} points: {t:9.2f} ms  "
                  f"x{base_ms / t:5.2f} vs eager  max|dlogp| {err:.1e} (99.9 % {p999:.1e}, max|dp| {dprob:.1e})  "
                  f"labels identical {100 * agree:6.2f} %",
                  flush=True)
        best = min(r[2] for r in rows if r[1] == b and r[0].startswith("robotnet") and r[6])
        for name in baselines:
            t = ms[f"{name} [torch]"]
            rows.append((f"{name} [torch]", b, t, base_ms / t, 0.0, 1.0, True))
            print(f"{name + ' [torch]':<22} batch {b:>2} x {args.points} points: {t:9.2f} ms  "
                  f"best parity-keeping RobotNet is x{t / best:6.2f} faster ({100 * (1 - best / t):.2f} % less runtime)",
                  flush=True)
    print(f"median of {args.repeats} forwards, {args.threads} threads, torch {torch.__version__}")


if __name__ == "__main__":
    main()
