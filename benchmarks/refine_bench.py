"""What the vertical-dropper refinement (on by default for catenary models) costs next to the model.

    python benchmarks/refine_bench.py [--km 10] [--repeats 5]

Simulates (once, under ``--work``) the catenary survey segment_bench labels (seed 9100, 1 m/s),
labels it with the shipped ``robotnet-catenary`` without the refinement (``Segmenter(refine=False)``,
eager backend, the default kernels), then times :func:`lidarinspect.models.refine.vertical_droppers`
on those labels, and the whole ``predict`` with it on and off (taking turns going first). Prints the medians of
``--repeats`` runs and how many labels the rule changed.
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
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--work", type=Path, default=Path("runs/segment_bench"))
    args = p.parse_args()

    from lidarinspect.io import read
    from lidarinspect.models.refine import vertical_droppers
    from lidarinspect.segment.engine import Segmenter

    survey = survey_path(args.km, 1.0, args.work)
    cloud = read(survey)
    frames = np.asarray(cloud.fields["frame"])
    off, on = Segmenter(scene="catenary", refine=False), Segmenter(scene="catenary", refine=True)
    ckpt, _, _ = off.load("catenary")
    on.load("catenary")
    t_off, t_on, t_rule = [], [], []
    for r in range(args.repeats):  # the two predicts take turns going first
        for seg, times in ((off, t_off), (on, t_on))[:: 1 if r % 2 == 0 else -1]:
            t0 = time.perf_counter()
            labels = seg.predict(cloud).labels
            times.append(time.perf_counter() - t0)
            if seg is off:
                plain = labels
            else:
                refined = labels
        t0 = time.perf_counter()
        again = vertical_droppers(cloud.xyz, frames, plain, ckpt.schema)
        t_rule.append(time.perf_counter() - t0)
    assert np.array_equal(again, refined)
    drop = ckpt.schema.id_of("dropper")
    changed = int(np.sum(plain != refined))
    rule, a, b = (statistics.median(t) for t in (t_rule, t_off, t_on))
    print(f"{survey} : {len(cloud):,} points, {int(np.sum(plain == drop)):,} labelled dropper by the model; "
          f"the rule relabelled {changed:,} messenger points dropper")
    print(f"median of {args.repeats}: vertical_droppers {1000 * rule:.1f} ms; predict without it {a:.2f} s, "
          f"with it {b:.2f} s ({b / a:.3f}x); the rule alone is {100 * rule / a:.2f} % of predict")


if __name__ == "__main__":
    main()
