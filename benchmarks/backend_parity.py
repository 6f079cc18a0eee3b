"""Backend parity on a held-out simulated scene: labels and accuracy of every backend vs eager.

    python benchmarks/backend_parity.py [--km 1] [--seed 3100] [--batch-size 8]
        [--backends torch-compile,onnxruntime,openvino,openvino-bf16,tvm]

Simulates a test-split catenary survey with a seed the shipped model never saw (cached under
--work), segments it with the shipped ``robotnet-catenary`` on eager PyTorch and on each backend,
and prints the share of identical labels, the largest |Δ log-probability| over all points, and
the mIoU / overall accuracy against the simulator's truth with their change from eager. ``tvm``
runs the library tuned for --batch-size × 512 points (`lidarinspect compile --trials N`), else
TVM's slow untuned build.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--km", type=float, default=1.0)
    p.add_argument("--seed", type=int, default=3100)
    p.add_argument("--backends", default="torch-compile,onnxruntime,openvino,openvino-bf16,tvm")
    p.add_argument("--batch-size", type=int, default=8)
    p.add_argument("--work", type=Path, default=Path("runs/backend_parity"))
    args = p.parse_args()

    from lidarinspect import io
    from lidarinspect.cli import main as cli
    from lidarinspect.core.metrics import ConfusionMatrix
    from lidarinspect.segment import Segmenter

    src = args.work / f"catenary-s{args.seed}.las"
    if not src.is_file():
        cli(["simulate", "catenary", "--km", str(args.km), "--seed", str(args.seed), "--split", "test",
             "-o", str(args.work)])
    cloud = io.read(src)
    truth = cloud.fields["label"].astype(np.int64)

    def run(backend: str) -> tuple[np.ndarray, np.ndarray, dict, float]:
        seg = Segmenter(model="robotnet-catenary", backend=backend, batch_size=args.batch_size)
        seg.load("catenary")
        t0 = time.perf_counter()
        pred = seg.predict(cloud)
        secs = time.perf_counter() - t0
        cm = ConfusionMatrix(8)
        cm.update(pred.labels.astype(np.int64), truth)
        return pred.labels, pred.logp / np.maximum(pred.votes, 1)[:, None], cm.to_dict(seg.schema_for(cloud).names), secs

    ref_labels, ref_logp, ref_acc, ref_s = run("torch")
    print(f"{src}: {len(cloud):,} points (seed {args.seed}, never trained on)")
    print(f"{'backend':<14}{'labels same':>12}{'max|dlogp|':>12}{'mIoU %':>9}{'dmIoU':>8}{'OA %':>8}{'model s':>9}")
    print(f"{'torch':<14}{100.0:>11.3f}%{0.0:>12.1e}{100 * ref_acc['miou']:>9.2f}{0.0:>8.2f}"
          f"{100 * ref_acc['overall_accuracy']:>8.2f}{ref_s:>9.2f}")
    for name in args.backends.split(","):
        labels, logp, acc, secs = run(name)
        same = 100.0 * float((labels == ref_labels).mean())
        print(f"{name:<14}{same:>11.3f}%{float(np.abs(logp - ref_logp).max()):>12.1e}{100 * acc['miou']:>9.2f}"
              f"{100 * (acc['miou'] - ref_acc['miou']):>8.2f}{100 * acc['overall_accuracy']:>8.2f}{secs:>9.2f}",
              flush=True)


if __name__ == "__main__":
    main()
