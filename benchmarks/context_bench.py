"""What the context stage (on by default for the shipped robotnet-catenary) costs and gives.

    python benchmarks/context_bench.py [--km 10] [--repeats 3]

Simulates (once, under ``--work``) the catenary survey segment_bench labels (seed 9100, 1 m/s, never
trained on), labels it with the shipped ``robotnet-catenary`` with its context stage off
(``Segmenter(context=False)``) and on (the default), the two taking turns going first, both with the
default dropper refinement. Prints the medians of ``--repeats`` runs of ``predict``, their ratio, the
stage's share, and each labelling's mIoU and mean precision against the survey's simulated labels.
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

import numpy as np
from _survey import survey_path


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--km", type=float, default=10.0, help="survey length in km (default 10, as segment_bench)")
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--work", type=Path, default=Path("runs/segment_bench"))
    args = p.parse_args()

    from lidarinspect.core.metrics import ConfusionMatrix
    from lidarinspect.io import read
    from lidarinspect.segment.engine import Segmenter

    survey = survey_path(args.km, 1.0, args.work)
    cloud = read(survey)
    off, on = Segmenter(scene="catenary", context=False), Segmenter(scene="catenary")
    names = list(off.load("catenary")[0].schema.names)
    if on.context_stage("catenary") is None:
        raise SystemExit("the shipped robotnet-catenary has no context stage")
    times: dict[int, list[float]] = {0: [], 1: []}
    labels: dict[int, np.ndarray] = {}
    for r in range(args.repeats):
        for k, seg in (((0, off), (1, on)) if r % 2 == 0 else ((1, on), (0, off))):
            t0 = time.perf_counter()
            labels[k] = seg.predict(cloud).labels
            times[k].append(time.perf_counter() - t0)
    truth = np.asarray(cloud.fields["label"])
    a, b = statistics.median(times[0]), statistics.median(times[1])
    print(f"{survey} : {len(cloud):,} points; {int(np.sum(labels[0] != labels[1])):,} labels changed by the stage")
    print(f"median of {args.repeats}: predict without the context stage {a:.2f} s, with it {b:.2f} s "
          f"({b / a:.3f}x; the stage {100 * (b - a) / b:.1f} % of predict, {len(cloud) / b:,.0f} points/s)")
    for k, name in ((0, "without"), (1, "with")):
        cm = ConfusionMatrix(8)
        cm.update(labels[k].astype(np.int64), truth.astype(np.int64))
        rep = cm.to_dict(names)
        iou = {c["name"]: round(100 * c["iou"], 2) for c in rep["per_class"] if c["iou"] is not None}
        print(f"{name:7s} the stage: mIoU {100 * rep['miou']:.2f} %, mean precision {100 * rep['mean_precision']:.2f} %; "
              f"IoU {iou}")


if __name__ == "__main__":
    main()
