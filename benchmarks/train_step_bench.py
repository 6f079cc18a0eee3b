"""Training and inference step time: every slot of a padded sample vs each distinct point once,
and the written-out backward of RobotNet's per-rank loops vs autograd recording them.

    python benchmarks/train_step_bench.py [--km 0.5] [--batches 12] [--repeats 3] [--threads 2]
        [--work runs/train_step_bench]

Catenary windows are drawn exactly as ``scripts/train_default_models.sh`` trains
``robotnet-catenary`` (512 points, adaptive windows of <= 150 frames, batch 16): a window with
fewer than 512 points is topped up with copies of its own points. The same batches go through
one optimisation step (forward, NLL loss, backward, Adam) and one inference forward, once with
``model(points)`` (every slot), once with ``models.segments.forward_distinct`` (each distinct
point once) and once with it and the grid kNN (``search_for``: what ``lidarinspect train`` runs on
CPU since stop 30), and, for the training step, twice more with each distinct point once: the
per-rank loops' written-out backward as PyTorch loops (``_rank_grad.torch_loops()``: stops 24–29;
since stop 30 they run as Numba kernels, ``models._train_kernels``, and since stop 31 so do the
windows' forwards and the per-sample max pooling; under ``torch_loops()`` and ``autograd_loops()`` those
are PyTorch's too) and autograd recording the
loops step by step (``_robotnet_parts.autograd_loops()``, the training of before stop 24); the
forms take turns batch by batch in this one process; every figure is the
median over --repeats passes of the summed time for --batches batches. Also printed: the share of
slots that are copies, and the largest loss / gradient difference between the forms.
"""

from __future__ import annotations

import argparse
import contextlib
import statistics
import time
from pathlib import Path


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--km", type=float, default=0.5)
    p.add_argument("--batches", type=int, default=12)
    p.add_argument("--batch-size", type=int, default=16)
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--work", type=Path, default=Path("runs/train_step_bench"))
    args = p.parse_args()

    import torch
    import torch.nn.functional as F

    from lidarinspect.cli import main as cli
    from lidarinspect.data.catenary import CatenaryWindows
    from lidarinspect.models import create_model
    from lidarinspect.models.segments import distinct_rows, forward_distinct

    torch.set_num_threads(args.threads)
    if not (args.work / "manifest.json").is_file():
        cli(["simulate", "catenary", "--km", str(args.km), "--seed", "1000", "--split", "train", "-o", str(args.work)])
    ds = CatenaryWindows(args.work, "train", points=512, frames_per_window=150, adaptive=True, recenter="travel")
    loader = torch.utils.data.DataLoader(ds, batch_size=args.batch_size, shuffle=True,
                                         generator=torch.Generator().manual_seed(0))
    batches = []
    for b in loader:
        batches.append((b["points"].float(), b["labels"].long()))
        if len(batches) == args.batches:
            break
    slots = sum(x.shape[0] * x.shape[1] for x, _ in batches)
    distinct = sum(len(distinct_rows(x.numpy())[0]) for x, _ in batches)

    torch.manual_seed(0)
    model = create_model("robotnet", num_classes=8, in_channels=3)
    opt = torch.optim.Adam(model.parameters(), lr=1e-6)
    from lidarinspect.models.networks._rank_grad import torch_loops
    from lidarinspect.models.networks._robotnet_parts import autograd_loops
    from lidarinspect.models.segments import search_for

    def distinct_topk(x):
        return forward_distinct(model, x)

    def distinct_autograd(x):  # timed inside autograd_loops() by step()
        return forward_distinct(model, x)

    def distinct_torch_loops(x):  # timed inside torch_loops() by step()
        return forward_distinct(model, x)

    def distinct_grid(x):  # what lidarinspect train runs on CPU
        return forward_distinct(model, x, search=search_for(x))

    forms = {"every slot": model, "distinct points": distinct_topk, "distinct, grid kNN": distinct_grid}
    train_forms = {**forms, "distinct, torch loops": distinct_torch_loops, "distinct, autograd loops": distinct_autograd}
    contexts = {distinct_autograd: autograd_loops, distinct_torch_loops: torch_loops}

    def step(fwd, x, y) -> float:
        opt.zero_grad(set_to_none=True)
        with contexts.get(fwd, contextlib.nullcontext)():  # forward and backward
            loss = F.nll_loss(fwd(x).reshape(-1, 8), y.reshape(-1), ignore_index=255)
            loss.backward()
        opt.step()
        return float(loss.detach())

    def infer(fwd, x, y) -> float:
        with torch.inference_mode():
            fwd(x)
        return 0.0

    # agreement of the two forms on one batch (before any timing step moves the weights), for the
    # fresh model (zero biases: some ReLU inputs are exactly 0 up to rounding, a tie the two forms
    # may break apart) and for the shipped weights
    from lidarinspect.models.pretrained import load_pretrained

    x, y = batches[0]
    agreement = []
    for label, net in (("fresh model", model), ("shipped robotnet-catenary", load_pretrained("robotnet-catenary").build_model())):
        net.train()
        grads = []
        for fwd in (net, lambda t, net=net: forward_distinct(net, t)):
            net.zero_grad(set_to_none=True)
            loss = F.nll_loss(fwd(x).reshape(-1, 8), y.reshape(-1), ignore_index=255)
            loss.backward()
            grads.append((float(loss.detach()), [q.grad.clone() for q in net.parameters()]))
        dloss = abs(grads[0][0] - grads[1][0])
        dgrad = max(float((a - b).abs().max() / a.abs().max().clamp_min(1e-12))
                    for a, b in zip(grads[0][1], grads[1][1], strict=True))
        agreement.append(f"{label}: loss |difference| {dloss:.1e}, largest gradient difference "
                         f"(relative to the tensor's max) {dgrad:.1e}")
    model.zero_grad(set_to_none=True)

    print(f"{len(batches)} batches x {args.batch_size} x 512 points: {slots:,} slots, {distinct:,} distinct points "
          f"({100 * (1 - distinct / slots):.1f} % of slots are copies); {args.threads} threads, torch {torch.__version__}")
    for line in agreement:
        print(line)
    for what, fn, these in (("train step", step, train_forms), ("inference", infer, forms)):
        totals: dict[str, list[float]] = {k: [] for k in these}
        for fwd in these.values():
            fn(fwd, *batches[0])  # warm-up
        for _ in range(args.repeats):
            acc = dict.fromkeys(these, 0.0)
            for x, y in batches:
                for name, fwd in these.items():
                    t0 = time.perf_counter()
                    fn(fwd, x, y)
                    acc[name] += time.perf_counter() - t0
            for name in these:
                totals[name].append(acc[name])
        med = {k: statistics.median(v) for k, v in totals.items()}
        base = med["every slot"]
        loops = med.get("distinct, torch loops")
        for name, sec in med.items():
            vs_loops = f"   x {loops / sec:.2f} vs torch loops" if loops else ""
            print(f"{what:10s} [{name:24s}] {1000 * sec / len(batches):8.1f} ms per batch   x {base / sec:.2f}{vs_loops}")


if __name__ == "__main__":
    main()
