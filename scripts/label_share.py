"""How much of each labelled point's return comes from the element its label names.

    python scripts/label_share.py [--seeds 3000 3001 3002 3003] [--km 0.5] [--label-rule nearest] [--model NAME]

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
that gave its echo most energy). ``--model NAME`` also labels each scene with that model (no dropper
refinement) and prints, per class, its IoU, how many of its missed (FN) and false (FP) points take less
than half of their energy from their element, and the IoU left out those points (not a score: it shows
how much of the gap sits on them). A diagnostic: it wraps the simulator's private ``combine`` step to see
each beam's sub-ray hits, and returns the share in place of the intensity (intensity noise off).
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
    p.add_argument("--model", default=None,
                   help="also label each scene with this model (a pretrained name or checkpoint; no dropper "
                        "refinement) and split its errors by the share")
    args = p.parse_args()

    from lidarinspect.core.schema import get_schema
    from lidarinspect.sim import _lms511_beams as beams
    from lidarinspect.sim.sick_lms511 import SickLMS511
    from lidarinspect.sim.survey import simulate_catenary_survey

    combine = beams.combine

    def recording(sensor, dist, face, normals, beam_dir, w, mesh, element_gain=None):  # type: ignore[no-untyped-def]
        # the share rides in the intensity slot (intensity noise off), so it stays aligned with the cloud's points
        r, label, element, _ = combine(sensor, dist, face, normals, beam_dir, w, mesh, element_gain)
        share = beams.label_share(sensor, dist, face, normals, beam_dir, w, mesh)
        return r, label, element, np.nan_to_num(share).astype(np.float32)

    seg = None
    if args.model is not None:
        from lidarinspect.segment import Segmenter

        seg = Segmenter(model=args.model, scene="catenary", refine=False)
    labels, shares, preds = [], [], []
    beams.combine = recording
    try:
        for seed in args.seeds:
            cloud = simulate_catenary_survey(args.km * 1000.0, seed, sensor=SickLMS511(
                label_rule=args.label_rule, intensity_noise=0.0)).cloud
            labels.append(np.asarray(cloud.fields["label"]))
            shares.append(np.asarray(cloud.fields["intensity"], dtype=np.float64))
            if seg is not None:
                preds.append(seg.predict(cloud).labels)
    finally:
        beams.combine = combine
    label, share = np.concatenate(labels), np.concatenate(shares)
    names = get_schema("catenary").names
    scenes = ", ".join(f"catenary-s{seed}" for seed in args.seeds)
    print(f"{scenes} ({args.km:g} km each, label rule {args.label_rule}): share of each point's first-echo energy "
          "from its labelled element")
    print(f"{'class':18s} {'points':>8s} {'< 50 %':>8s} {'< 25 %':>8s} {'median':>8s}")
    for cid, name in enumerate(names):
        s = share[label == cid]
        if s.size:
            print(f"{name:18s} {s.size:8,d} {100 * np.mean(s < 0.5):7.1f}% {100 * np.mean(s < 0.25):7.1f}% {np.median(s):8.2f}")
    if seg is not None:
        pred, low = np.concatenate(preds), share < 0.5
        print(f"{args.model} (no refinement): errors on points with < 50 % of their energy from their element")
        print(f"{'class':18s} {'IoU':>7s} {'FN':>6s} {'< 50 %':>7s} {'FP':>6s} {'< 50 %':>7s} {'IoU w/o them':>13s}")
        for cid, name in enumerate(names):
            t, q = label == cid, pred == cid
            tp, fn, fp = (int(np.sum(m)) for m in (t & q, t & ~q, ~t & q))
            tp2, fn2, fp2 = (int(np.sum(m & ~low)) for m in (t & q, t & ~q, ~t & q))
            if tp + fn + fp and tp2 + fn2 + fp2:
                print(f"{name:18s} {100 * tp / (tp + fn + fp):7.2f} {fn:6d} {int(np.sum(t & ~q & low)):7d} {fp:6d} "
                      f"{int(np.sum(~t & q & low)):7d} {100 * tp2 / (tp2 + fn2 + fp2):13.2f}")


if __name__ == "__main__":
    main()
