"""How much faster than eager PyTorch can any float32 backend run RobotNet here? A lower bound.

    python benchmarks/robotnet_bound.py [--points 1000] [--batch 1] [--repeats 30] [--threads 2]

Issue 9 asks for a backend ≥ 5× faster than eager at 1 × 1000 points. This measures, in one
process and taking turns repeat by repeat, with the shipped robotnet-catenary:

  eager forward        ``model(points)``: the kNN (``torch.topk`` over the N × N distances) and the network
  kNN only             ``model.neighbours(xyz)``
  network only         ``model.forward_with_neighbours(points, idx)``, the kNN given
  matrix products      only the network's dense matrix products (every ``F.linear`` a forward calls,
                       recorded with its shapes and replayed back to back on preallocated inputs):
                       oneDNN / MKL's float32 GEMM, the work that stays whatever a compiler fuses

A backend that keeps float32 and the paper's layers still runs those matrix products (at best at
this GEMM speed) and some kNN; the printed bound ``eager / (matrix products + kNN at 5 % of its
eager time)`` is what it could reach if everything else — gathers, the per-rank loops, element-wise
chains, attention, pooling, log-softmax — cost nothing.
"""

from __future__ import annotations

import argparse
import statistics
import time

import torch
import torch.nn.functional as F
from torch.overrides import TorchFunctionMode


class _RecordLinear(TorchFunctionMode):
    def __init__(self) -> None:
        super().__init__()
        self.calls: list[tuple[torch.Size, torch.Size, bool]] = []

    def __torch_function__(self, func, types, args=(), kwargs=None):
        kwargs = kwargs or {}
        if func is F.linear:
            x, w = args[0], args[1]
            bias = args[2] if len(args) > 2 else kwargs.get("bias")
            self.calls.append((x.shape, w.shape, bias is not None))
        return func(*args, **kwargs)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--points", type=int, default=1000)
    p.add_argument("--batch", type=int, default=1)
    p.add_argument("--repeats", type=int, default=30)
    p.add_argument("--threads", type=int, default=2)
    args = p.parse_args()
    from lidarinspect.models.complexity import count_macs
    from lidarinspect.models.pretrained import resolve_checkpoint

    torch.set_num_threads(args.threads)
    model = resolve_checkpoint("robotnet-catenary").build_model().eval()
    g = torch.Generator().manual_seed(0)
    points = torch.rand(args.batch, args.points, 3, generator=g) * torch.tensor([6.0, 8.0, 40.0])
    with torch.inference_mode():
        idx = model.neighbours(points[..., :3].contiguous())
        rec = _RecordLinear()
        with rec:
            model.forward_with_neighbours(points, idx)
        gemms = [(torch.rand(xs, generator=g), torch.rand(ws, generator=g), torch.rand(ws[0], generator=g) if b else None)
                 for xs, ws, b in rec.calls]
        gemm_macs = sum(x.numel() // x.shape[-1] * w.shape[0] * w.shape[1] for x, w, _ in gemms)

        def products() -> None:
            for x, w, b in gemms:
                F.linear(x, w, b)

        forms = {"eager forward": lambda: model(points), "kNN only": lambda: model.neighbours(points[..., :3].contiguous()),
                 "network only": lambda: model.forward_with_neighbours(points, idx), "matrix products": products}
        times: dict[str, list[float]] = {k: [] for k in forms}
        for fn in forms.values():
            fn()
        for _ in range(args.repeats):  # the forms take turns, so a slow spell hits them all alike
            for name, fn in forms.items():
                t0 = time.perf_counter()
                fn()
                times[name].append(1000 * (time.perf_counter() - t0))
    med = {k: statistics.median(v) for k, v in times.items()}
    macs = count_macs(model, points=args.points, batch=args.batch)
    print(f"robotnet-catenary, {args.batch} x {args.points} points, {args.threads} threads, torch {torch.__version__}, "
          f"median of {args.repeats}")
    for name, ms in med.items():
        print(f"  {name:<16} {ms:8.2f} ms   eager / this x{med['eager forward'] / ms:6.2f}")
    print(f"  the network's MACs {macs / 1e6:.1f} M, {gemm_macs / 1e6:.1f} M of them in {len(gemms)} matrix products "
          f"({100 * gemm_macs / macs:.0f} %), which ran at {gemm_macs / med['matrix products'] / 1e6:.1f} GMAC/s")
    bound = med["eager forward"] / (med["matrix products"] + 0.05 * med["kNN only"])
    print(f"  bound for a float32 backend: eager / (matrix products + 5 % of the kNN) = x{bound:.2f}")


if __name__ == "__main__":
    main()
