"""Training cost of the five Table 1 models, measured side by side in one process.

    python benchmarks/train_cost.py [--data SCENES] [--batches 24] [--repeats 3] [--threads 2]
        [--models robotnet,pointnet,pointnet2_ssg,pointnet2_msg,lin_knn] [--work runs/train_cost]

``benchmarks/table1.py`` prints each model's training wall time, but its runs may share the cores
(stop 34's five ran 2-5 at a time), so those minutes do not compare models. This benchmark does:
the same batches (Table 1's windows: 300 points, adaptive windows of <= 60 frames recentred on the
travel axis, batch 16, shuffled with seed 0 from the ``train`` split of ``--data``; without it one 0.5 km
scene is simulated into ``--work``) go through one optimisation step (``train.loop.train_step``:
forward, NLL loss, backward, Adam, what ``lidarinspect train`` runs) of every model in turn, batch by
batch, so a slower or busier moment hits all models alike. Each figure is the median over
``--repeats`` passes of the summed time for ``--batches`` batches; the epoch and 10-epoch columns
scale it by the split's batches per epoch (validation not included).
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

MODELS = "robotnet,pointnet,pointnet2_ssg,pointnet2_msg,lin_knn"


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--data", type=Path, default=None, help="a simulated catenary folder (default: simulate one scene)")
    p.add_argument("--models", default=MODELS)
    p.add_argument("--batches", type=int, default=24)
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--work", type=Path, default=Path("runs/train_cost"))
    args = p.parse_args()
    if args.batches < 1 or args.repeats < 1:
        p.error("--batches and --repeats must be >= 1")

    import torch

    from lidarinspect.cli import main as cli
    from lidarinspect.core import get_schema
    from lidarinspect.data import CatenaryWindows
    from lidarinspect.models import create_model
    from lidarinspect.train import TrainConfig
    from lidarinspect.train.loop import make_loss, make_optimizer, train_step

    torch.set_num_threads(args.threads)
    data_dir = args.data
    if data_dir is None:
        data_dir = args.work / "data"
        if not (data_dir / "manifest.json").is_file():
            cli(["simulate", "catenary", "--km", "0.5", "--seed", "1000", "--split", "train", "-o", str(data_dir)])
    cfg = TrainConfig(data=str(data_dir), model="robotnet", lr=0.003)  # the optimiser Table 1 trains with
    train = CatenaryWindows(data_dir, "train", points=300, frames_per_window=60, adaptive=True, recenter="travel")
    loader = torch.utils.data.DataLoader(train, batch_size=16, shuffle=True, generator=torch.Generator().manual_seed(0))
    per_epoch = len(loader)
    batches = []
    for b in loader:
        batches.append(b)
        if len(batches) == args.batches + 1:
            break
    warm, batches = batches[0], batches[1:]

    names = [m.strip() for m in args.models.split(",") if m.strip()]
    nets = {}
    for name in names:
        torch.manual_seed(0)
        model = create_model(name, num_classes=len(get_schema("catenary")), in_channels=int(batches[0]["points"].shape[-1]))
        nets[name] = (model, make_optimizer(model, cfg), make_loss())
        train_step(model, warm, nets[name][1], nets[name][2])  # warm-up (first-call allocations, JIT)
    totals: dict[str, list[float]] = {n: [] for n in names}
    for _ in range(args.repeats):
        acc = dict.fromkeys(names, 0.0)
        for b in batches:
            for name, (model, opt, loss) in nets.items():
                t0 = time.perf_counter()
                train_step(model, b, opt, loss)
                acc[name] += time.perf_counter() - t0
        for name in names:
            totals[name].append(acc[name] / len(batches))
    med = {n: statistics.median(v) for n, v in totals.items()}
    print(f"{len(batches)} batches x 16 x 300 points, {per_epoch} batches per epoch of {data_dir} (train); "
          f"{args.threads} threads, torch {torch.__version__}; median of {args.repeats} passes")
    print(f"{'model':15s} {'ms/step':>9s} {'s/epoch':>9s} {'min/10 epochs':>14s} {'x robotnet':>11s}")
    base = med.get("robotnet")
    for name, sec in med.items():
        ratio = f"{sec / base:11.2f}" if base else f"{'-':>11s}"
        print(f"{name:15s} {1000 * sec:9.1f} {sec * per_epoch:9.1f} {sec * per_epoch * 10 / 60:14.1f} {ratio}")


if __name__ == "__main__":
    main()
