"""Model time per batch of a survey's real samples: backends side by side in one process.

    python benchmarks/segment_batches_bench.py [--km 1] [--speed 0.4] [--batches 60] [--repeats 7]
        [--backends torch,torch-aot] [--work runs/segment_batches]

A --km catenary survey is simulated once (seed 9100, as segment_bench), cut into samples exactly as
``lidarinspect segment`` cuts them (the shipped robotnet-catenary, frame stride auto) and stacked
into --batches batches of 8. Every backend then labels the same batches, the backends taking
turns pass by pass (so a slow spell of a shared machine hits them alike); printed: the median
milliseconds per batch of --repeats passes, the speed-up over the first backend, and whether the
labels equal the first backend's. End-to-end throughput (read, write) is segment_bench's job.
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

import numpy as np
from _survey import survey_batches


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--km", type=float, default=1.0)
    p.add_argument("--speed", type=float, default=0.4)
    p.add_argument("--batches", type=int, default=60)
    p.add_argument("--repeats", type=int, default=7)
    p.add_argument("--backends", default="torch,torch-aot")
    p.add_argument("--work", type=Path, default=Path("runs/segment_batches"))
    args = p.parse_args()

    import torch

    from lidarinspect.deploy import make_backend
    from lidarinspect.models.pretrained import resolve_checkpoint

    survey, batches = survey_batches(args.km, args.speed, args.batches, args.work)
    slots = sum(b.shape[0] * b.shape[1] for b in batches)
    distinct = sum(len(np.unique(s.view(np.dtype((np.void, s.dtype.itemsize * s.shape[1]))))) for b in batches for s in b)
    print(f"{len(batches)} batches x 8 x 512 points of {survey}: {slots:,} slots, {distinct:,} distinct points; "
          f"{torch.get_num_threads()} threads, torch {torch.__version__}")

    model = resolve_checkpoint("robotnet-catenary").build_model()
    backends = {}
    for name in args.backends.split(","):
        t0 = time.perf_counter()
        backends[name] = make_backend(name, model)
        backends[name].warmup((8, 512, 3))
        print(f"{name:14s} ready in {time.perf_counter() - t0:.2f} s")
    outputs = {name: [be(b).argmax(-1) for b in batches] for name, be in backends.items()}
    times: dict[str, list[float]] = {name: [] for name in backends}
    for _ in range(args.repeats):
        for name, be in backends.items():
            t0 = time.perf_counter()
            for b in batches:
                be(b)
            times[name].append((time.perf_counter() - t0) / len(batches))
    first = next(iter(backends))
    base = statistics.median(times[first])
    for name in backends:
        ms = statistics.median(times[name])
        same = all(np.array_equal(a, b) for a, b in zip(outputs[first], outputs[name], strict=True))
        print(f"{name:14s} {1e3 * ms:8.2f} ms/batch  {8 * 512 / ms:9,.0f} slots/s  speed-up {base / ms:.3f}  "
              f"labels identical to {first}: {same}")


if __name__ == "__main__":
    main()
