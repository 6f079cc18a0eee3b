"""End-to-end segmentation throughput (read → segment → write) and peak memory.

    python benchmarks/segment_bench.py [--km 10] [--rooms 3] [--laz-points 50000000] [--repeats 3]
        [--speed 1.0] [--dask] [--processes] [--knn grid,kdtree,torch] [--kernels fused,numba,torch] [--stream-frames 1000] [--backends torch,torch-compile] [--only catenary,laz]
        [--catenary-models robotnet-catenary,old.safetensors]
        [--work runs/segment_bench]

Cases, each in a fresh child process so its peak RSS is its own:
  catenary   a simulated --km catenary survey (LAS), the shipped robotnet-catenary model (or each of
             --catenary-models: names or checkpoint files), once per --backends entry (the compiled backend's time includes its compilation;
             'torch-every-slot' is eager PyTorch evaluating the copies a short window is topped up
             with too, the way segment ran before it evaluated each distinct point once)
  building   a simulated building of --rooms rooms, the shipped robotnet-building model, once per
             --backends entry
  laz        a synthetic --laz-points LAZ survey (catenary-like, tiled along z) — skipped if 0
  dask       the catenary case on a 2-worker LocalCluster (same labels as local, checked); its time
             starts once the cluster is up
  processes  the catenary case with --engine processes (--workers: one single-threaded worker
             process per core; same labels as local, checked); its time includes starting the
             workers, as a `segment` command's does
  stream     --stream-frames frames of the catenary survey through `segment --stream` (latency)
Cases take turns run by run. Prints points/s (median of --repeats runs), peak RSS, and the real-time factor against the
SICK LMS511 stream (25 Hz x 541 beams = 13,525 points/s).
"""

from __future__ import annotations

import argparse
import json
import resource
import statistics
import subprocess
import sys
import time
from pathlib import Path

SICK_POINTS_PER_S = 25 * 541
#: a --backends entry for comparison: eager PyTorch evaluating every slot of a sample, copies too
EVERY_SLOT = "torch-every-slot"


def _rss_mb() -> float:
    """Peak RSS of this process (VmHWM: getrusage's maxrss would include the parent's peak,
    which Linux carries over a fork + exec)."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) / 1024
    except OSError:
        pass
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def _prepare(args: argparse.Namespace) -> dict[str, Path]:
    from lidarinspect.cli import main

    work = args.work
    work.mkdir(parents=True, exist_ok=True)
    folder = work / ("cat" if (args.km, args.speed) == (10.0, 1.0) else f"cat_{args.km:g}km_{args.speed:g}mps")
    cat = folder / "catenary-s9100.las"
    if not cat.is_file():
        main(["simulate", "catenary", "--km", str(args.km), "--speed", str(args.speed), "--seed", "9100",
              "--split", "test", "-o", str(folder)])
    bld = work / "bld" / "building-s9100" / "building-s9100.las"
    if not bld.is_file():
        main(["simulate", "building", "--seed", "9100", "--rooms", str(args.rooms), "--stage", "1", "--tilt", "20",
              "--split", "test", "-o", str(work / "bld")])
    paths = {"catenary": cat, "building": bld}
    if args.laz_points:
        laz = work / f"synthetic_{args.laz_points}.laz"
        if not laz.is_file():
            _synthetic_laz(cat, laz, args.laz_points)
        paths["laz"] = laz
    return paths


def _synthetic_laz(template: Path, dest: Path, n: int) -> None:
    """Repeat the simulated survey along the track (frames shifted) until it holds ``n`` points."""
    import numpy as np

    from lidarinspect import io
    from lidarinspect.core import PointCloud
    from lidarinspect.io.las import LasChunkWriter

    base = io.read(template)
    span_frames = int(base.fields["frame"].max()) + 1
    span_z = float(np.ptp(base.xyz[:, 2])) + 0.04
    written, k = 0, 0
    with LasChunkWriter(dest, compress=True) as w:
        while written < n:
            m = min(len(base), n - written)
            xyz = base.xyz[:m] + np.array([0.0, 0.0, k * span_z])
            fields = {"frame": base.fields["frame"][:m] + k * span_frames, "intensity": base.fields["intensity"][:m]}
            w.write(PointCloud(xyz, fields=fields))
            written += m
            k += 1


def _stream_head(survey: Path, frames: int, work: Path) -> Path:
    """The first ``frames`` frames of the survey's raw frames file (read here, not in the child,
    so the streaming child's peak RSS is its own)."""
    from lidarinspect.io.frames import Frames, read_frames_raw, write_frames

    head = work / f"stream_head_{frames}.frames.npz"
    if not head.is_file():
        f = read_frames_raw(next(survey.parent.glob("*.frames.npz")))
        angles = f.angles if f.angles.ndim == 1 else f.angles[:frames]
        write_frames(Frames(f.ranges[:frames], angles, f.distance[:frames]), head)
    return head


def _child(case: str, path: Path, out: Path, engine: str, frames: int, backend: str = "torch", batch: int = 8,
           frame_stride: int | str = "auto", knn: str = "grid", kernels: str = "fused", model: str = "auto") -> dict:
    from lidarinspect.segment import Segmenter, segment_file

    every_slot = backend == EVERY_SLOT
    seg = Segmenter(model=model, threads=None,
                    backend="torch" if every_slot else backend, batch_size=batch,
                    frame_stride=frame_stride if case != "stream" else "auto", knn=knn, kernels=kernels)
    if every_slot:  # eager, but every slot of a topped-up sample evaluated (the form before distinct points)
        seg.load("building" if case == "building" else "catenary")[1].distinct = False
    t0 = time.perf_counter()
    if case == "stream":
        from lidarinspect.segment.stream import frames_file_source, stream_to_file

        head = path  # the first --stream-frames frames, cut by _stream_head in the parent
        t0 = time.perf_counter()
        seg.scene = "catenary"
        summary = stream_to_file(frames_file_source(head), out, seg)
        return {"points": summary["points"], "seconds": time.perf_counter() - t0, "latency_ms": summary["latency_ms"],
                "frames_per_second": summary["frames_per_second"], "rss_mb": _rss_mb()}
    tiles = None
    if engine == "processes":
        from lidarinspect.segment.process_engine import ProcessTiles

        seg.scene = "catenary"
        tiles = ProcessTiles(seg)  # started inside the timed span: the workers' start counts
    elif engine == "dask":
        from lidarinspect.segment.dask_engine import DaskTiles

        seg.scene = "catenary"
        tiles = DaskTiles(seg, workers=2)
        t0 = time.perf_counter()
    try:
        summary = segment_file(path, out, seg=seg, engine=tiles)
    finally:
        if tiles is not None:
            tiles.close()
    acc = summary.get("accuracy") or {}
    return {"points": summary["points"], "seconds": time.perf_counter() - t0, "rss_mb": _rss_mb(),
            "miou": acc.get("miou"), "labels_sha": _sha(out)}


def _sha(path: Path) -> str:
    import hashlib

    from lidarinspect import io

    return hashlib.sha256(io.read(path).fields["label"].tobytes()).hexdigest()[:16]


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--km", type=float, default=10.0)
    p.add_argument("--speed", type=float, default=1.0,
                   help="robot speed of the catenary survey in m/s (25 Hz frames): 1.0 gives ~128 points/m, "
                        "0.4 ~320 points/m, the seeds' density (16 km ~ 5M points)")
    p.add_argument("--rooms", type=int, default=3)
    p.add_argument("--laz-points", type=int, default=0)
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--dask", action="store_true")
    p.add_argument("--processes", action="store_true", help="also the catenary case with --engine processes")
    p.add_argument("--stream-frames", type=int, default=1000)
    p.add_argument("--backends", default="torch", help="comma-separated backends for the catenary and building cases")
    p.add_argument("--batch-sizes", default="8", help="comma-separated samples per forward pass for the catenary "
                   "and building cases (each a case of its own)")
    p.add_argument("--only", default="", help="comma-separated cases to run (default: all)")
    p.add_argument("--work", type=Path, default=Path("runs/segment_bench"))
    p.add_argument("--frame-stride", default="auto",
                   help="catenary files: auto (the default) or N, every N-th frame as one sub-survey (Segmenter(frame_stride=N))")
    p.add_argument("--knn", default="grid", help="kNN search of the torch backends: grid (the default), kdtree or "
                   "torch (torch.topk, the model's own), or several, comma-separated (each a case of its own)")
    p.add_argument("--kernels", default="fused", help="how the torch backend runs RobotNet: fused (the default), "
                   "numba (the per-rank loops only), torch, or several, comma-separated (each a case of its own)")
    p.add_argument("--catenary-models", default="auto",
                   help="comma-separated models (shipped names or checkpoint files) for the catenary case, taking "
                        "turns (default: the shipped robotnet-catenary)")
    p.add_argument("--child", nargs=11, help=argparse.SUPPRESS)
    args = p.parse_args()
    if args.child:
        case, path, out, engine, frames, backend, batch, stride, knn, kernels, model = args.child
        from lidarinspect.cli.segment_cmd import parse_frame_stride

        print(json.dumps(_child(case, Path(path), Path(out), engine, int(frames), backend, int(batch),
                                parse_frame_stride(stride), knn, kernels, model)))
        return
    paths = _prepare(args)
    sizes = [int(b) for b in args.batch_sizes.split(",")]
    knns = [(k, f) for k in args.knn.split(",") for f in args.kernels.split(",")]  # (knn, kernels) variants
    backends = args.backends.split(",")
    models = args.catenary_models.split(",")
    cases = [("catenary", paths["catenary"], "local", b, n, k, m) for m in models for b in backends for n in sizes
             for k in knns]
    cases += [("building", paths["building"], "local", b, n, knns[0], "auto") for b in backends for n in sizes]
    if "laz" in paths:
        cases.append(("laz", paths["laz"], "local", "torch", sizes[0], knns[0], "auto"))
    if args.dask:
        cases.append(("dask", paths["catenary"], "dask", "torch", sizes[0], knns[0], "auto"))
    if args.processes:
        cases += [("processes", paths["catenary"], "processes", b, sizes[0], k, "auto") for b in backends for k in knns]
    cases.append(("stream", _stream_head(paths["catenary"], args.stream_frames, args.work), "local", "torch", sizes[0],
                  knns[0], "auto"))
    if args.only:
        cases = [c for c in cases if c[0] in args.only.split(",")]
    repeats = [1 if c[0] in ("laz", "stream") else args.repeats for c in cases]
    runs: list[list[dict]] = [[] for _ in cases]
    for r in range(max(repeats)):  # cases take turns run by run, so a slow spell hits them all alike
        for i, (case, path, engine, backend, batch, (knn, kernels), model) in enumerate(cases):
            if r >= repeats[i]:
                continue
            out = args.work / f"out_{case}_{backend}_b{batch}_{knn}_{kernels}_c{i}_{r}.laz"
            res = subprocess.run([sys.executable, __file__, "--work", str(args.work), "--child", case, str(path),
                                  str(out), engine, str(args.stream_frames), backend, str(batch),
                                  str(args.frame_stride), knn, kernels, model],
                                 capture_output=True, text=True, check=False)
            if res.returncode:
                print(res.stderr[-2000:], file=sys.stderr)
                raise SystemExit(f"case {case} failed")
            runs[i].append(json.loads(res.stdout.strip().splitlines()[-1]))
    rows = []
    many_knn = len({k for k, _ in knns}) > 1
    many_kernels = len({f for _, f in knns}) > 1
    for (case, _path, engine, backend, batch, (knn, kernels), model), done in zip(cases, runs, strict=True):
        secs = statistics.median(r["seconds"] for r in done)
        pts = done[0]["points"]
        name = backend if len(sizes) == 1 else f"{backend} x{batch}"
        name += f" knn={knn}" if many_knn else ""
        name += f" kernels={kernels}" if many_kernels else ""
        name += f" model={Path(model).name}" if len(models) > 1 and case == "catenary" else ""
        rows.append((case, engine, pts, secs, max(r["rss_mb"] for r in done), done, name))
        print(f"{case:<9} {engine:<9} {name:<10} {pts:>11,} points  median {secs:8.2f} s  {pts / secs:>9,.0f} points/s  "
              f"real-time x{pts / secs / SICK_POINTS_PER_S:5.2f}  peak RSS {max(r['rss_mb'] for r in done):7.0f} MB"
              + (f"  mIoU {100 * done[0]['miou']:.2f} %" if done[0].get("miou") is not None else "")
              + (f"  latency/frame median {done[0]['latency_ms']['median']} ms p95 {done[0]['latency_ms']['p95']} ms"
                 f" max {done[0]['latency_ms']['max']} ms; {done[0]['frames_per_second']:.0f} frames/s = real-time"
                 f" x{done[0]['frames_per_second'] / 25:.1f} at 25 Hz" if "latency_ms" in done[0] else ""), flush=True)
    for scene in ("catenary", "building"):
        same_scene = [r for r in rows if r[0] == scene]
        for other in same_scene[1:]:
            same = other[5][0]["labels_sha"] == same_scene[0][5][0]["labels_sha"]
            print(f"{scene} {other[6]} vs {same_scene[0][6]}: labels identical: {same}; "
                  f"speed ratio {same_scene[0][3] / other[3]:.2f}")
    for other in (r for r in rows if r[0] in ("dask", "processes")):
        local = next((r for r in rows if r[0] == "catenary" and r[6] == other[6]), None)
        if local is not None:
            same = other[5][0]["labels_sha"] == local[5][0]["labels_sha"]
            print(f"{other[0]} vs local ({other[6]}): labels identical: {same}; "
                  f"speed ratio {other[0]}/local {local[3] / other[3]:.2f}")
    print(f"runs per case: {args.repeats} (laz, stream: 1); catenary survey {args.km} km at {args.speed:g} m/s, "
          f"frame stride {args.frame_stride}; building {args.rooms} rooms; kNN {args.knn}; kernels {args.kernels}")


if __name__ == "__main__":
    main()
