"""How much of each labelled point's return comes from the element its label names.

    python scripts/label_share.py [--seeds 3000 3001 3002 3003] [--km 0.5] [--label-rule nearest]

Simulates the catenary surveys of the given seeds as ``lidarinspect simulate catenary`` does
(default: the held-out test scenes) and, for every detected beam, measures the share of its first-echo energy that came from the
element whose label the point carries. The simulated LMS511 reports the energy-weighted mean
range of all first-echo sub-rays (a *mixed pixel*) but labels the point with the *nearest*
surface its footprint touched (see :mod:`lidarinspect.sim.sick_lms511`), so a beam that grazes a
dropper clamp while most of its energy comes from the messenger is labelled dropper and lies
almost on the messenger. Prints, per class, how many points take less than half (and less than
a quarter) of their energy from their own element: a floor on how ambiguous the labels are,
whatever the model. ``--label-rule dominant`` measures the same for scans simulated with
``lidarinspect simulate catenary --label-rule dominant`` (each point labelled with the element
that gave its echo most energy). A diagnostic: it wraps the simulator's private ``combine`` step to see each
beam's sub-ray hits.
"""

from __future__ import annotations

import argparse

import numpy as np


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--seeds", type=int, nargs="+", default=[3000, 3001, 3002, 3003],
                   help="scene seeds (default: those of the held-out test scenes s3000-s3003)")
    p.add_argument("--km", type=float, default=0.5, help="survey length in km")
    p.add_argument("--label-rule", choices=["nearest", "dominant"], default="nearest",
                   help="the simulated sensor's label rule (default: nearest, as the shipped data)")
    args = p.parse_args()

    from lidarinspect.core.schema import get_schema
    from lidarinspect.sim import _lms511_beams as beams
    from lidarinspect.sim.sick_lms511 import SickLMS511
    from lidarinspect.sim.survey import simulate_catenary_survey

    records: list[tuple[np.ndarray, np.ndarray]] = []
    combine = beams.combine

    def recording(sensor, dist, face, normals, beam_dir, w, mesh, element_gain=None):  # type: ignore[no-untyped-def]
        out = combine(sensor, dist, face, normals, beam_dir, w, mesh, element_gain)
        share = beams.label_share(sensor, dist, face, normals, beam_dir, w, mesh)
        detected = np.isfinite(out[0])
        records.append((out[1][detected], share[detected]))
        return out

    beams.combine = recording
    try:
        for seed in args.seeds:
            simulate_catenary_survey(args.km * 1000.0, seed, sensor=SickLMS511(label_rule=args.label_rule))
    finally:
        beams.combine = combine
    labels = np.concatenate([a for a, _ in records])
    shares = np.concatenate([b for _, b in records])
    scenes = ", ".join(f"catenary-s{seed}" for seed in args.seeds)
    print(f"{scenes} ({args.km:g} km each, label rule {args.label_rule}): share of each point's first-echo energy "
          "from its labelled element")
    print(f"{'class':18s} {'points':>8s} {'< 50 %':>8s} {'< 25 %':>8s} {'median':>8s}")
    for cid, name in enumerate(get_schema("catenary").names):
        s = shares[labels == cid]
        if s.size:
            print(f"{name:18s} {s.size:8,d} {100 * np.mean(s < 0.5):7.1f}% {100 * np.mean(s < 0.25):7.1f}% {np.median(s):8.2f}")


if __name__ == "__main__":
    main()
