"""Labelling accuracy against the robot's speed (frame spacing), with and without frame interleaving.

    python benchmarks/density_bench.py [--km 2] [--speeds 1.0,0.7,0.5,0.4] [--strides 1,2,3,auto] [--seed 9300]
        [--work runs/density_bench]

The shipped ``robotnet-catenary`` was trained on surveys at 1 m/s (25 Hz: a frame every 4 cm). A
slower robot records denser frames, so the model's windows of 512 points span a shorter stretch
of track than it learnt from. ``Segmenter(frame_stride=m)`` (``segment --frame-stride m``) deals
the frames into m interleaved sub-surveys, each with m times the frame spacing, and labels each
on its own. For each speed this simulates one held-out survey (seed never trained on; the same
catenary at every speed), labels it at each stride, and prints mIoU, the dropper IoU (the
thinnest class, seen in the fewest frames) and the wall time of the labelling, all in this one
process. The labels are ``segment``'s defaults otherwise, the dropper refinement included.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np


def _iou(truth: np.ndarray, pred: np.ndarray, k: int) -> np.ndarray:
    cm = np.bincount(truth * k + pred, minlength=k * k).reshape(k, k)
    union = cm.sum(0) + cm.sum(1) - np.diag(cm)
    return np.where(union > 0, np.diag(cm) / np.maximum(union, 1), np.nan)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--km", type=float, default=2.0)
    p.add_argument("--speeds", default="1.0,0.7,0.5,0.4")
    p.add_argument("--strides", default="1,2,3,auto", help="comma-separated strides; auto: segment's default")
    p.add_argument("--seed", type=int, default=9300)
    p.add_argument("--work", type=Path, default=Path("runs/density_bench"))
    args = p.parse_args()

    from lidarinspect import io
    from lidarinspect.cli import main as cli
    from lidarinspect.segment import Segmenter

    strides = [s if s == "auto" else int(s) for s in args.strides.split(",")]
    segs = {m: Segmenter(scene="catenary", frame_stride=m) for m in strides}
    first = segs[strides[0]]
    refine = "on" if first.refines(first.load("catenary")[0].schema) else "off"
    print(f"robotnet-catenary, {args.km:g} km survey, seed {args.seed}, dropper refinement {refine}; "
          "mIoU % / dropper IoU % / seconds per stride")
    for speed in (float(s) for s in args.speeds.split(",")):
        folder = args.work / f"v{speed:g}"
        path = folder / f"catenary-s{args.seed}.las"
        if not path.is_file():
            cli(["simulate", "catenary", "--km", str(args.km), "--speed", str(speed), "--seed", str(args.seed),
                 "--split", "test", "-o", str(folder)])
        cloud = io.read(path)
        truth = np.asarray(cloud.fields["label"]).astype(np.int64)
        cells = []
        for m in strides:
            t0 = time.perf_counter()
            pred = segs[m].predict(cloud, scene="catenary").labels.astype(np.int64)
            secs = time.perf_counter() - t0
            iou = 100 * _iou(truth[truth < 8], pred[truth < 8], 8)
            cells.append(f"stride {m}: {np.nanmean(iou):5.2f} / {iou[1]:5.2f} / {secs:5.1f} s")
        spacing = 0.04 * speed
        print(f"{speed:4.2f} m/s ({100 * spacing:.1f} cm/frame, {len(cloud):>9,} points)  " + "   ".join(cells), flush=True)


if __name__ == "__main__":
    main()
