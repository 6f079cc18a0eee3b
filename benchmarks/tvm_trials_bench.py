"""TVM runtime against MetaSchedule tuning trials — seed 000 §3.2 / Fig. 9 on this machine.

    python benchmarks/tvm_trials_bench.py [--model robotnet-catenary] [--points 1000] [--batch 1]
        [--budgets 0,64,200,400,800,1200] [--max-minutes 60] [--fresh] [--plot docs/tvm_trials.png]

Tunes the model in rounds that reach each cumulative trial budget (each round adds its trials to
the same MetaSchedule database, as `lidarinspect compile --trials` does), and after each round
builds the library and times it against eager PyTorch side by side in this process (median of
--repeats forwards each, in alternating blocks). Stops starting rounds after --max-minutes and says where.
Rows are appended to --json as they come, so a cut-off run keeps what it measured.
``--remeasure`` tunes nothing: it times again every library the workspace kept (one per
database state, each with its trial count), e.g. on an idle machine after a tune that shared it.
"""

from __future__ import annotations

import argparse
import json
import shutil
import statistics
import time
from pathlib import Path

import numpy as np


def _interleaved(fns: dict, x: np.ndarray, repeats: int, blocks: int = 3) -> dict[str, float]:
    """Median ms per forward, the backends taking turns in blocks of forwards (one forward each in
    turn would time each against the other's thread pool still spinning down on 2 cores)."""
    times: dict[str, list[float]] = {k: [] for k in fns}
    for _ in range(blocks):
        for name, fn in fns.items():
            fn(x)  # warm-up after the other backend's block
            for _ in range(max(1, repeats // blocks)):
                t0 = time.perf_counter()
                fn(x)
                times[name].append(time.perf_counter() - t0)
    return {k: 1000.0 * statistics.median(v) for k, v in times.items()}


def _plot(rows: list[dict], path: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.0), dpi=120)
    trials = [r["trials"] for r in rows]
    ax.plot(trials, [r["tvm_ms"] for r in rows], "o-", label="TVM (MetaSchedule)")
    ax.plot(trials, [r["eager_ms"] for r in rows], "s--", label="eager PyTorch (same process)")
    ax.set_xlabel("tuning trials")
    ax.set_ylabel("runtime per forward (ms)")
    ax.set_yscale("log")
    ax.set_title(title, fontsize=9)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--model", default="robotnet-catenary")
    p.add_argument("--points", type=int, default=1000)
    p.add_argument("--batch", type=int, default=1)
    p.add_argument("--budgets", default="0,64,200,400,800,1200")
    p.add_argument("--max-minutes", type=float, default=60.0)
    p.add_argument("--repeats", type=int, default=20)
    p.add_argument("--target", default="llvm -mcpu=native")
    p.add_argument("--fresh", action="store_true", help="start from an empty tuning database")
    p.add_argument("--remeasure", action="store_true", help="time the kept libraries again, tune nothing")
    p.add_argument("--json", default="benchmarks/out/tvm_trials.json")
    p.add_argument("--plot", default="docs/tvm_trials.png")
    args = p.parse_args()

    import torch

    from lidarinspect.deploy._tvm_env import parse_target, target_text
    from lidarinspect.deploy.backends import TorchBackend
    from lidarinspect.deploy.tvm_backend import TvmBackend
    from lidarinspect.deploy.tvm_compile import tuning_history, workspace
    from lidarinspect.deploy.tvm_tune import tune
    from lidarinspect.models.pretrained import resolve_checkpoint

    torch.set_num_threads(2)
    ckpt = resolve_checkpoint(args.model)
    net = ckpt.build_model().eval()
    shape = (args.batch, args.points, int(ckpt.model_kwargs.get("in_channels", 3)))
    target = parse_target(args.target)
    work = workspace(net, shape, target)
    if args.fresh:
        shutil.rmtree(work)
        work = workspace(net, shape, target)
    x = (np.random.default_rng(0).random(shape) * 3).astype(np.float32)
    eager = TorchBackend(net)
    ref = eager(x)
    budgets = sorted({int(b) for b in args.budgets.split(",")})
    out_json = Path(args.json)
    out_json.parent.mkdir(parents=True, exist_ok=True)
    rows: list[dict] = []
    start = time.perf_counter()
    print(f"{args.model} {shape} on {target_text(target)}; workspace {work}", flush=True)
    print(f"{'trials':>7} {'tune s':>8} {'TVM ms':>9} {'eager ms':>9} {'speed-up':>9} {'max|Δlogp|':>11} {'max|Δp|':>9} "
          f"{'labels':>8}")
    if args.remeasure:
        from lidarinspect.deploy.tvm_compile import load_library

        kept = sorted((json.loads(m.read_text())["trials"], m.with_suffix(".so")) for m in work.glob("lib-*.json")
                      if m.with_suffix(".so").is_file() and json.loads(m.read_text())["target"] == target_text(target))
        budgets = []
        for trials, lib in kept:
            tvm = TvmBackend(net, target=target)
            tvm._vm, tvm._shape, tvm.library = load_library(lib), shape, lib  # that library, not the newest
            rows.append(_row(trials, 0.0, tvm, eager, x, ref, args.repeats))
        _report(rows, args, shape, target, out_json)
    for budget in budgets:
        done = tuning_history(work)["trials"]
        tune_s = 0.0
        if budget > done:
            if (time.perf_counter() - start) / 60 > args.max_minutes:
                print(f"stopped before the {budget}-trial round: --max-minutes {args.max_minutes} reached", flush=True)
                break
            tune_s = tune(net, shape, target, budget - done).seconds
        elif budget < done:
            continue
        tvm = TvmBackend(net, target=target)
        tvm.warmup(shape)
        rows.append(_row(tuning_history(work)["trials"], tune_s, tvm, eager, x, ref, args.repeats))
        _report(rows, args, shape, target, out_json)
    print(f"total {(time.perf_counter() - start) / 60:.1f} min; table {out_json}, plot {args.plot}")


def _row(trials: int, tune_s: float, tvm, eager, x: np.ndarray, ref: np.ndarray, repeats: int) -> dict:
    ms = _interleaved({"tvm": tvm, "eager": eager}, x, repeats)
    out = tvm(x)
    row = {"trials": trials, "tune_s": round(tune_s, 1), "tvm_ms": ms["tvm"], "eager_ms": ms["eager"],
           "speedup": ms["eager"] / ms["tvm"], "max_abs_logp": float(np.abs(out - ref).max()),
           "max_abs_p": float(np.abs(np.exp(out) - np.exp(ref)).max()),
           "labels_identical": float((out.argmax(-1) == ref.argmax(-1)).mean())}
    print(f"{trials:>7} {tune_s:>8.0f} {ms['tvm']:>9.2f} {ms['eager']:>9.2f} {row['speedup']:>8.2f}× "
          f"{row['max_abs_logp']:>11.1e} {row['max_abs_p']:>9.1e} {100 * row['labels_identical']:>7.2f}%", flush=True)
    return row


def _report(rows: list[dict], args, shape, target, out_json: Path) -> None:
    from lidarinspect.deploy._tvm_env import target_text

    out_json.write_text(json.dumps({"model": args.model, "shape": list(shape), "target": target_text(target),
                                    "rows": rows}, indent=2), encoding="utf-8")
    _plot(rows, Path(args.plot), f"{args.model}, {shape[0]}×{shape[1]} points, {target_text(target)} (2-core CPU)")


if __name__ == "__main__":
    main()
