"""Construction-progress accuracy on simulated buildings at known stages (unseen seeds).

    python benchmarks/progress_bench.py [--seeds 9201 9202] [--stages 0.35 0.6 0.9] [--rooms 3]
        [--labels file model prior] [--prior-odds 100] [--match class] [--visibility rays] [--offset 2.0 10]
        [--work runs/progress_bench]

For every seed × stage: simulate the survey (VLP-16 robot, true poses) and write it as
`lidarinspect simulate building` does; load the design from its `design.glb` (the mesh route,
every surface of every element) as the reference; move the scan by a known rigid offset
(--offset metres and degrees of yaw, plus 0.3 m in y and 0.1 m in z) with its trajectory and
register it back (error printed); then compare the scan with the design once per --labels source:

  file    the simulator's own labels (a perfect segmentation: isolates the comparison)
  model   the shipped robotnet-building model's labels (the seed-001 pipeline)
  prior   the same model's evidence with the design as a prior (lidarinspect.progress.prior),
          once per --prior-odds value (the model runs once per case for model and prior)

--visibility: 'rays' (default) gives compare each scan point's trajectory row (the scan's
`scan` field), so the rays that went through a design surface count as seeing it; 'sight'
uses the line-of-sight test alone (the earlier behaviour).

Truth per element: the share of its reference points below (built fraction × its height)
— the same area-weighted definition the tool estimates. Which missing elements the robot could
have seen at all comes from the simulator (lidarinspect.sim.would_see: the survey's rays cast
at each unbuilt element, had it been built); fewer than 10 such rays = "unseeable", and the
right answer for those is "unobserved". Prints per case and label source: completion error per
class (percentage points, estimate − truth), missing-element precision and recall (over all
missing elements, and over the seeable ones), and timings; then a summary over all cases.
"""

from __future__ import annotations

import argparse
import json
import re
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))

from lidarinspect.progress import (  # noqa: E402
    CompareOptions,
    compare,
    load_reference,
    load_trajectory,
    point_frames,
    register,
    rigid_transform,
    structure_mask,
    trajectory_times,
    transform_error,
)
from lidarinspect.progress.prior import DEFAULT_ODDS, design_prior_labels  # noqa: E402
from lidarinspect.segment import Segmenter  # noqa: E402
from lidarinspect.sim.building_survey import (  # noqa: E402
    simulate_building_survey,
    truth_completion,
    write_building_survey,
)
from lidarinspect.sim.would_see import would_see  # noqa: E402

SEEABLE_RAYS = 10  # the comparison's min_scan_points: fewer rays could not build an element either


def _score(result, truth: dict[int, dict], tc: dict[int, float], rays: dict[int, int]) -> dict:
    tp = fp = fn = fn_unseeable = 0
    for e in result.elements:
        pm, tm = e["status"] == "missing", not truth[e["id"]]["built"]
        tp, fp, fn = tp + (pm and tm), fp + (pm and not tm), fn + (tm and not pm)
        fn_unseeable += tm and not pm and rays.get(e["id"], 0) < SEEABLE_RAYS
    errs = {}
    for c in result.classes:
        els = [e for e in result.elements if e["class"] == c["class"]]
        den = sum(e["design_points"] for e in els)
        if not den:
            continue
        true_pct = 100 * sum(e["design_points"] * tc[e["id"]] for e in els) / den
        errs[c["class_name"]] = None if c["completion_pct"] is None else round(c["completion_pct"] - true_pct, 2)
    return {"tp": tp, "fp": fp, "fn": fn, "fn_unseeable": fn_unseeable, "errors": errs,
            "unobserved": sum(1 for e in result.elements if e["status"] == "unobserved")}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", type=int, nargs="+", default=[9201, 9202])
    ap.add_argument("--stages", type=float, nargs="+", default=[0.35, 0.6, 0.9])
    ap.add_argument("--rooms", type=int, default=3)
    ap.add_argument("--labels", nargs="+", default=["file", "model", "prior"], choices=["file", "model", "prior"])
    ap.add_argument("--prior-odds", type=float, nargs="+", default=[DEFAULT_ODDS])
    ap.add_argument("--match", default="class", choices=["class", "geometry"])
    ap.add_argument("--visibility", default="rays", choices=["rays", "sight"])
    ap.add_argument("--offset", type=float, nargs=2, default=[2.0, 10.0], metavar=("METRES", "DEGREES"))
    ap.add_argument("--work", type=Path, default=Path("runs/progress_bench"))
    args = ap.parse_args()
    args.work.mkdir(parents=True, exist_ok=True)
    seg = Segmenter(model="auto", scene="building") if {"model", "prior"} & set(args.labels) else None
    sources = [(h, None) for h in args.labels if h != "prior"]
    sources += [(f"prior {o:g}", o) for o in args.prior_odds] if "prior" in args.labels else []
    offset = rigid_transform(args.offset[1], (args.offset[0], 0.3, 0.1))
    rows = []
    print(f"progress_bench: seeds {args.seeds}, stages {args.stages}, {args.rooms} rooms, labels {args.labels}, "
          f"match {args.match}, visibility {args.visibility}, registration offset {args.offset[0]} m + {args.offset[1]}° yaw (+0.3 m y, 0.1 m z)")
    for seed in args.seeds:
        for stage in args.stages:
            folder = args.work / f"s{seed}-{stage}"
            folder.mkdir(exist_ok=True)
            t0 = time.perf_counter()
            survey = simulate_building_survey(seed, stage, args.rooms)
            paths = write_building_survey(survey, folder, "scan")
            t_sim = time.perf_counter() - t0
            ref = load_reference(paths["design_mesh"])
            for e in ref.elements.values():  # the GLB node names carry the simulator's element ids
                assert int(re.search(r"#(\d+)", e["name"]).group(1)) == e["id"], e["name"]
            truth = {int(k): v for k, v in survey.truth.items()}
            tc = truth_completion(ref.cloud.points[:, 2], ref.cloud.fields["element_id"], truth)
            sensors = load_trajectory(paths["poses"])
            frames = point_frames(survey.scan.fields, len(sensors), trajectory_times(paths["poses"]))
            frames = frames if args.visibility == "rays" else None
            rays = would_see(survey)
            unseeable = sorted(k for k, v in rays.items() if not truth[k]["built"] and v < SEEABLE_RAYS)
            scan = survey.scan
            moved = scan.points @ offset[:3, :3].T + offset[:3, 3]
            t1 = time.perf_counter()
            try:
                moved_sensors = sensors @ offset[:3, :3].T + offset[:3, 3]
                reg = register(moved, ref.cloud.points, sensors=moved_sensors,
                               design_normals=ref.cloud.fields["normal"].astype(np.float64),
                               fine_design=structure_mask(ref.cloud.label))
                rot, shift = transform_error(reg.transform, np.linalg.inv(offset))
                reg_txt = f"{rot:.3f}°, {shift * 100:.2f} cm (fitness {reg.fitness:.3f})"
            except Exception as exc:  # noqa: BLE001 - a benchmark reports every failure and goes on
                rot, shift, reg_txt = float("nan"), float("nan"), f"FAILED: {exc}"
            t_reg = time.perf_counter() - t1
            print(f"\nseed {seed} stage {stage}: {len(scan):,} scan points, {len(ref.cloud):,} reference points, "
                  f"{len(truth)} elements ({sum(not t['built'] for t in truth.values())} missing); "
                  f"simulate {t_sim:.1f} s; registration error {reg_txt} in {t_reg:.1f} s; "
                  f"missing elements the robot could not have seen: {len(unseeable)}")
            pred, t_model = None, 0.0
            for how, odds in sources:
                if how != "file" and pred is None:  # one model run serves 'model' and every 'prior'
                    t2 = time.perf_counter()
                    pred = seg.predict(scan, scene="building")
                    t_model = time.perf_counter() - t2
                t2 = time.perf_counter()
                if how == "file":
                    labels = scan.label
                elif odds is None:
                    labels = pred.labels
                else:
                    ids = [c.id for c in seg.load("building")[0].schema.classes]
                    labels = design_prior_labels(scan.points, pred.logp, pred.votes, ids, ref, odds=odds)
                t_lab = time.perf_counter() - t2 + (t_model if how != "file" else 0.0)  # with the model's time
                t3 = time.perf_counter()
                res = compare(scan.points, labels, ref, sensors=sensors, frames=frames,
                              options=CompareOptions(match=args.match))
                t_cmp = time.perf_counter() - t3
                s = _score(res, truth, tc, rays)
                worst = max((abs(v) for v in s["errors"].values() if v is not None), default=0.0)
                p = s["tp"] / max(1, s["tp"] + s["fp"])
                r = s["tp"] / max(1, s["tp"] + s["fn"])
                errs = ", ".join(f"{k} {v:+.1f}" if v is not None else f"{k} n/a" for k, v in s["errors"].items())
                print(f"  labels {how:9s}: max |completion error| {worst:5.2f} pp; missing P {p:.3f} R {r:.3f} "
                      f"(tp {s['tp']} fp {s['fp']} fn {s['fn']}, {s['fn_unseeable']} of them unseeable); "
                      f"unobserved {s['unobserved']}; "
                      f"labels {t_lab:.1f} s, compare {t_cmp:.1f} s")
                print(f"    per class (pp): {errs}")
                rows.append({"seed": seed, "stage": stage, "labels": how, "rot_deg": rot, "shift_m": shift, **s})
    print("\nsummary")
    for how, _ in sources:
        sel = [r for r in rows if r["labels"] == how]
        tp, fp, fn, fnu = (sum(r[k] for r in sel) for k in ("tp", "fp", "fn", "fn_unseeable"))
        per_class: dict[str, float] = {}
        for r in sel:
            for k, v in r["errors"].items():
                if v is not None:
                    per_class[k] = max(per_class.get(k, 0.0), abs(v))
        within = sum(1 for v in per_class.values() if v <= 3.0)
        print(f"  labels {how}: worst |completion error| per class over {len(sel)} cases (pp): "
              + ", ".join(f"{k} {v:.2f}" for k, v in per_class.items()))
        print(f"    classes within ±3 pp: {within}/{len(per_class)}; missing elements: precision "
              f"{tp / max(1, tp + fp):.3f}, recall {tp / max(1, tp + fn):.3f} (tp {tp}, fp {fp}, fn {fn}); "
              f"recall over the seeable ones {tp / max(1, tp + fn - fnu):.3f} ({fnu} unseeable)")
    regs = [r for r in rows if r["labels"] == sources[0][0]]
    rots = [r["rot_deg"] for r in regs]
    shifts = [r["shift_m"] * 100 for r in regs]
    print(f"  registration ({args.offset[0]} m, {args.offset[1]}°): max rotation error {np.nanmax(rots):.3f}°, "
          f"max translation error {np.nanmax(shifts):.2f} cm, failures {sum(np.isnan(rots))}/{len(regs)}")
    (args.work / "progress_bench.json").write_text(json.dumps(rows, indent=1, default=float))


if __name__ == "__main__":
    main()
