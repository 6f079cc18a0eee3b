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
MSG, Lin et al.'s kNN model) on eager PyTorch, all in this one process, one after another at
each batch size; every figure is the median of --repeats timed forwards after a warm-up (the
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

import numpy as np

BASELINES = ("pointnet", "pointnet2_ssg", "pointnet2_msg", "lin_knn")


def _median_ms(fn, x: np.ndarray, repeats: int) -> float:
    fn(x)  # warm-up
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn(x)
        times.append(time.perf_counter() - t0)
    return 1000.0 * statistics.median(times)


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
    for b in (int(v) for v in args.batches.split(",")):
        x = (np.random.default_rng(b).random((b, args.points, 3)) * 3).astype(np.float32)
        ref = eager(x)
        base_ms = _median_ms(eager, x, args.repeats)
        for name, be in backends.items():
            if b > 1 and name.startswith("torch-compile"):
                be.warmup((b, args.points, 3))  # a new static shape: compiled before timing
            ms = _median_ms(be, x, args.repeats)
            out = be(x)
            err = float(np.abs(out - ref).max())
            p999 = float(np.quantile(np.abs(out - ref), 0.999))
            agree = float((out.argmax(-1) == ref.argmax(-1)).mean())
            dprob = float(np.abs(np.exp(out) - np.exp(ref)).max())  # rounding at log p ≈ −50 is not an error
            exact = p999 <= 1e-4 and agree == 1.0  # parity kept: may count as "the best backend"
            rows.append((f"robotnet [{name}]", b, ms, base_ms / ms, err, agree, exact))
            print(f"robotnet [{name:<11}] batch {b:>2} x {args.points} points: {ms:9.2f} ms  "
                  f"x{base_ms / ms:5.2f} vs eager  max|dlogp| {err:.1e} (99.9 % {p999:.1e}, max|dp| {dprob:.1e})  "
                  f"labels identical {100 * agree:6.2f} %",
                  flush=True)
        if not args.skip_baselines:
            for name in BASELINES:
                net = create_model(name, num_classes=8, in_channels=3).eval()
                be = make_backend("torch", net, threads=args.threads)
                ms = _median_ms(be, x, args.repeats)
                rows.append((f"{name} [torch]", b, ms, base_ms / ms, 0.0, 1.0, True))
                best = min(r[2] for r in rows if r[1] == b and r[0].startswith("robotnet") and r[6])
                print(f"{name + ' [torch]':<22} batch {b:>2} x {args.points} points: {ms:9.2f} ms  "
                      f"best parity-keeping RobotNet is x{ms / best:6.2f} faster ({100 * (1 - best / ms):.2f} % less runtime)",
                      flush=True)
    print(f"median of {args.repeats} forwards, {args.threads} threads, torch {torch.__version__}")


if __name__ == "__main__":
    main()
