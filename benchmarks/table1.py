"""Seed 000 Table 1 on simulated data: every model, one split, one budget, one seed.

    python benchmarks/table1.py --data data/table1 [--scenes 20 --km 0.5] [--epochs 15]
        [--fixed-windows] [--class-weights sqrt-inverse-frequency]
        [--models robotnet,pointnet,pointnet2_ssg,pointnet2_msg,lin_knn] [--out runs/table1]

If ``--data`` holds no manifest yet, ``--scenes`` catenary surveys of ``--km`` each are
simulated into it first (seeds ``--seed0`` …; about 70 / 15 / 15 % train / val / test, at
least one scene each, never a seed in two splits). Each model is
trained with the same config (points, window, batch, epochs, lr, seed) and evaluated on the
same held-out test scenes, predictions fused per point. Prints precision and IoU per
component side by side (the paper's layout, Mean-accuracy row = column means), MA / mIoU /
OA, parameters and MACs at 300 points, and the budget (epochs, wall time per model).
It takes long: it is a benchmark, not a test.
"""

from __future__ import annotations

import argparse
import csv
import time
from pathlib import Path

import torch

from lidarinspect.cli.evaluate_cmd import dataset_from_contract
from lidarinspect.io.manifest import read_manifest
from lidarinspect.models.complexity import count_macs, count_parameters
from lidarinspect.train import TrainConfig, fit, load_checkpoint
from lidarinspect.train.evaluate import evaluate_model
from lidarinspect.train.report import table1_markdown

MODELS = "robotnet,pointnet,pointnet2_ssg,pointnet2_msg,lin_knn"


def ensure_data(folder: Path, scenes: int, km: float, seed0: int) -> None:
    """Simulate ``scenes`` surveys: 70 % train, at least one val and one test scene (distinct seeds)."""
    if (folder / "manifest.json").is_file():
        return
    from lidarinspect.cli import main

    n_test = n_val = max(1, round(0.15 * scenes))
    n_train = max(1, scenes - n_val - n_test)
    seed = seed0
    for split, n in (("train", n_train), ("val", n_val), ("test", n_test)):
        code = main(["simulate", "catenary", "--km", str(km), "--seed", str(seed), "--scenes", str(n),
                     "--split", split, "-o", str(folder)])
        if code:
            raise SystemExit(code)
        seed += n


def _finished(run: Path, epochs: int) -> tuple[Path, int, float] | None:
    """(best checkpoint, epochs, seconds) of a finished run in ``run``, or None."""
    log, best = run / "log.csv", run / "best.safetensors"
    if not (log.is_file() and best.is_file()):
        return None
    rows = list(csv.DictReader(log.open()))
    if len(rows) < epochs:
        return None
    return best, len(rows), sum(float(r["seconds"]) for r in rows)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--data", type=Path, required=True)
    p.add_argument("--scenes", type=int, default=20)
    p.add_argument("--km", type=float, default=0.5)
    p.add_argument("--seed0", type=int, default=100)
    p.add_argument("--models", default=MODELS)
    p.add_argument("--epochs", type=int, default=15)
    p.add_argument("--points", type=int, default=512)
    p.add_argument("--frames-per-window", type=int, default=150)
    p.add_argument("--fixed-windows", action="store_true", help="windows of exactly --frames-per-window frames "
                   "(default: adaptive, each window ends before it holds more than --points points)")
    p.add_argument("--class-weights", default="sqrt-inverse-frequency")
    p.add_argument("--batch-size", type=int, default=16)
    p.add_argument("--lr", type=float, default=3e-3)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--max-batches-per-epoch", type=int, default=None)
    p.add_argument("--out", type=Path, default=Path("runs/table1"))
    p.add_argument("--reuse", action="store_true", help="a model whose OUT/NAME/log.csv already holds --epochs epochs "
                   "is not retrained: its best checkpoint is evaluated and its logged epoch seconds are the budget")
    args = p.parse_args()

    ensure_data(args.data, args.scenes, args.km, args.seed0)
    manifest = read_manifest(args.data)
    print(f"data: {args.data} — scenes per split {manifest.counts()}")
    results, budget = {}, {}
    for name in args.models.split(","):
        cfg = TrainConfig(
            data=str(args.data), model=name, points=args.points, frames_per_window=args.frames_per_window,
            adaptive_windows=not args.fixed_windows, class_weights=args.class_weights, batch_size=args.batch_size, epochs=args.epochs, lr=args.lr, seed=args.seed,
            max_batches_per_epoch=args.max_batches_per_epoch, out=str(args.out / name), progress=False,
        )
        done = _finished(args.out / name, args.epochs) if args.reuse else None
        if done is not None:
            best, epochs, train_s = done
        else:
            t0 = time.perf_counter()
            res = fit(cfg)
            best, epochs, train_s = res.best, res.epoch, time.perf_counter() - t0
        ckpt = load_checkpoint(best)
        dataset = dataset_from_contract(args.data, "test", dict(ckpt.contract))
        results[name] = evaluate_model(ckpt.build_model(), dataset, batch_size=args.batch_size, schema="catenary")
        budget[name] = (epochs, train_s)
        print(f"{name}: trained {epochs} epochs in {train_s / 60:.1f} min; test mIoU {100 * results[name]['miou']:.2f}", flush=True)

    print()
    print(table1_markdown(results, "catenary"))
    print()
    print(f"{'model':<15}{'params':>12}{'MACs@300':>12}{'MA %':>8}{'mIoU %':>8}{'OA %':>8}{'epochs':>8}{'train min':>11}")
    for name, rep in results.items():
        from lidarinspect.models import create_model

        net = create_model(name)
        macs = count_macs(net, points=300)
        print(f"{name:<15}{count_parameters(net):>12,}{macs / 1e6:>11.1f}M{100 * rep['mean_accuracy']:>8.2f}"
              f"{100 * rep['miou']:>8.2f}{100 * rep['overall_accuracy']:>8.2f}{budget[name][0]:>8}{budget[name][1] / 60:>11.1f}")
    windows = "fixed" if args.fixed_windows else "adaptive"
    print(f"budget: {args.epochs} epochs, {args.points} points per sample, {windows} windows of at most "
          f"{args.frames_per_window} frames, batch {args.batch_size}, lr {args.lr} (cosine), class weights "
          f"{args.class_weights}, seed {args.seed}, same split and test scenes for every model; "
          f"torch threads {torch.get_num_threads()}")


if __name__ == "__main__":
    main()
