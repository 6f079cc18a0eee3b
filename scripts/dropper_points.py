"""Where a simulated catenary scene's dropper points lie, and how a model labels them.

    python scripts/dropper_points.py SCENE.las SEGMENTED.las

SCENE.las is a scene written by ``lidarinspect simulate catenary`` (its ``SCENE.params.json``
beside it holds every dropper's top and bottom height); SEGMENTED.las is ``lidarinspect segment
SCENE.las -o SEGMENTED.las``. Prints how many droppers were seen and in how many frames, then the
truth dropper points by their distance from the dropper's ends (its clamps: 6 cm and 3 cm
bands) and what the model called them. The README's dropper figures come from scene s3000.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

DROPPER, CONTACT, MESSENGER = 1, 0, 4


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("scene", type=Path)
    p.add_argument("segmented", type=Path)
    args = p.parse_args()

    from lidarinspect import io

    truth_cloud, pred_cloud = io.read(args.scene), io.read(args.segmented)
    params = json.loads(args.scene.with_suffix(".params.json").read_text())
    mount = float(params["meta"]["mount_height"])  # eq. 7's y is above the sensor; the truth is above the rail
    drops = params["scene"]["droppers"]
    bottom = dict(zip(drops["element"], drops["bottom"], strict=True))
    top = dict(zip(drops["element"], drops["top"], strict=True))

    truth = np.asarray(truth_cloud.fields["label"])
    pred = np.asarray(pred_cloud.fields["label"])
    element = np.asarray(truth_cloud.fields["element_id"])
    frame = np.asarray(truth_cloud.fields["frame"])
    height = truth_cloud.xyz[:, 1] + mount
    mine = np.flatnonzero(truth == DROPPER)
    el = element[mine]
    below_top = np.array([top[e] for e in el]) - height[mine]
    above_bottom = height[mine] - np.array([bottom[e] for e in el])
    said = pred[mine]

    seen = np.unique(el)
    frames = np.array([len(np.unique(frame[mine][el == e])) for e in seen])
    print(f"{len(bottom)} droppers, {len(seen)} seen ({', '.join(f'{np.sum(frames == f)} in {f} frame(s)' for f in np.unique(frames))}); "
          f"{len(mine)} dropper points, median {np.median([np.sum(el == e) for e in seen]):.0f} a dropper seen")

    def line(name: str, keep: np.ndarray) -> None:
        n = int(keep.sum())
        share = {c: 100 * float(np.mean(said[keep] == c)) if n else 0.0 for c in (DROPPER, MESSENGER, CONTACT)}
        print(f"{name:34s} {n:5d} points  called dropper {share[DROPPER]:5.1f} %  messenger {share[MESSENGER]:5.1f} %  "
              f"contact wire {share[CONTACT]:5.1f} %")

    at_top, at_bottom = below_top < 0.06, above_bottom < 0.06
    line("within 6 cm of the top (clamp)", at_top)
    line("  of them within 3 cm", below_top < 0.03)
    line("within 6 cm of the bottom (clamp)", at_bottom & ~at_top)
    line("  of them within 3 cm", (above_bottom < 0.03) & ~at_top)
    line("on the wire between", ~at_top & ~at_bottom)


if __name__ == "__main__":
    main()
