"""`lidarinspect segment INPUT... -o OUT`: label every point with a trained network.

torch and the model load only when the command runs, so the CLI starts fast.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any

import typer

from ..core.errors import ParameterError, ReadError

__all__ = ["segment"]



#: help text of --block-stride (segment, evaluate, progress, ros-node)
BLOCK_STRIDE_HELP = ("Building (block) models: metres between overlapping x-y blocks, each point's evidence summed "
                     "over them: auto (a third of the block: +13 mIoU points on the building test scenes for ~5.5x the "
                     "model time), model (the checkpoint's own stride: fastest) or a number.")


def parse_frame_stride(text: str) -> int | str:
    """``--frame-stride``: 'auto' or a whole number of frames >= 1."""
    if text == "auto":
        return text
    try:
        value = int(text)
    except ValueError:
        value = 0
    if not 1 <= value <= 64:
        raise ParameterError(f"--frame-stride must be auto or an integer from 1 to 64, got {text!r}")
    return value


def parse_block_stride(text: str) -> float | str | None:
    """``--block-stride``: 'auto', 'model' (None: the checkpoint's stride) or metres."""
    if text in ("auto", "model"):
        return "auto" if text == "auto" else None
    try:
        value = float(text)
    except ValueError:
        raise ParameterError(f"--block-stride must be auto, model or a length in metres, got {text!r}") from None
    if not value > 0:
        raise ParameterError(f"--block-stride must be > 0 m, got {text!r}")
    return value


def segment(
    inputs: Annotated[list[Path] | None, typer.Argument(help="Survey files (any readable format).")] = None,
    out: Annotated[Path | None, typer.Option("-o", "--out", help="Output file (one input) or folder; "
                                             "default: INPUT.labelled.EXT beside the input.")] = None,
    scene: Annotated[str | None, typer.Option(help="catenary | building (default: guessed from the data).")] = None,
    model: Annotated[str, typer.Option(help="'auto' (the shipped model for the scene), a pretrained name or a checkpoint.")] = "auto",
    format: Annotated[str | None, typer.Option("--format", help="Output format extension (default: the input's).")] = None,
    backend: Annotated[str, typer.Option(help="Inference backend: torch (eager), torch-compile (a one-off ~25 s compilation, needs a C++ compiler), torch-aot (the fastest here: compiled once per machine, ~1 min, then cached; needs a C++ compiler), onnxruntime, openvino, openvino-bf16 (not label-exact), tvm (the library `lidarinspect compile` tuned; untuned it is slow), or auto (the fastest that matches eager).")] = "torch",
    batch_size: Annotated[int, typer.Option(help="Samples per forward pass (8 is fastest on a CPU).")] = 8,
    chunk_size: Annotated[int, typer.Option(help="Points read per chunk (bounded memory).")] = 1_000_000,
    threads: Annotated[int | None, typer.Option(help="Torch threads (default: torch's).")] = None,
    seed: Annotated[int, typer.Option(help="Seed of the sampling (same seed, same labels).")] = 0,
    engine: Annotated[str, typer.Option(help="local (this process) | processes (tiles in --workers worker processes "
                                        "of one thread each, all cores busy) | dask (tiles on a Dask cluster).")] = "local",
    scheduler: Annotated[str | None, typer.Option(help="Dask scheduler address (default: a LocalCluster).")] = None,
    workers: Annotated[int | None, typer.Option(help="Worker processes: --engine processes (default: one per "
                                                "core), --engine dask's LocalCluster (default: 2).")] = None,
    stream: Annotated[str | None, typer.Option(help="Label frames as they arrive from a frames file, a ROS "
                                               "bag (LaserScan) or tcp://HOST:PORT (CoLa A LMDscandata); writes -o LAS/LAZ.")] = None,
    realtime: Annotated[bool, typer.Option("--realtime", help="Play a frames file at the scanner's 25 Hz (a bag at its stamps).")] = False,
    speed: Annotated[float, typer.Option(help="Robot speed (m/s) for d_i of telegrams without encoder.")] = 1.0,
    emit_every: Annotated[int, typer.Option(help="Streaming: label every this many frames (latency vs CPU).")] = 2,
    tta: Annotated[bool, typer.Option("--tta", help="Test-time augmentation: also label every sample mirrored "
                                      "across x and sum the evidence (catenary: +0.1 to +1.4 mIoU points on the surveys measured; building: -1.6, so not for buildings; twice the time).")] = False,
    refine: Annotated[bool | None, typer.Option("--refine/--no-refine", help="Catenary models (on by default for "
                                                "them): messenger points right above a dropper point of their scan "
                                                "frame become dropper (droppers hang vertically; no model time; "
                                                "held-out test scenes: dropper IoU 66.67 -> 74.31 %, mIoU 89.76 -> "
                                                "90.73 %). --refine refuses a model without those classes.",
                                                show_default=False)] = None,
    shifts: Annotated[int, typer.Option(help="Catenary models: label every point from N passes of frame windows, "
                                        "each cut 1/N of a window further along, and sum the evidence (N times the "
                                        "time; held-out test scenes, with the default dropper refinement: mIoU 90.73 -> 91.67 % with 4).")] = 1,
    context: Annotated[bool | None, typer.Option("--context/--no-context", help="Catenary models with a context "
                                                 "stage (the shipped robotnet-catenary; on by default for them): relabel "
                                                 "each point from the network's evidence in boxes of 5 cm to 1.5 m around "
                                                 "it (a small MLP, little time). --context refuses a model without one; "
                                                 "not used with --stream.", show_default=False)] = None,
    block_stride: Annotated[str, typer.Option(help=BLOCK_STRIDE_HELP)] = "auto",
    frame_stride: Annotated[str, typer.Option(help="Catenary files: label every N-th frame as one "
                                              "sub-survey, for a survey recorded slower than the model was trained "
                                              "(the shipped model: 1 m/s at 25 Hz); auto: N from the frame spacing "
                                              "of each stretch of track (1 from 2 cm up, 2 at 1.6 cm, 3 at 1-1.2 cm).")] = "auto",
    knn: Annotated[str, typer.Option(help="kNN search of the torch and torch-aot backends: grid (a grid of cells "
                                     "per sample, the fastest), kdtree (a KD-tree per sample) or torch (the "
                                     "model's own torch.topk).")] = "grid",
    kernels: Annotated[str, typer.Option(help="How the torch backend runs RobotNet: fused (every step between two "
                                         "matrix products one Numba loop, the fastest), numba (only the per-rank "
                                         "loops fused, eager's exact outputs) or torch (PyTorch's kernels).")] = "fused",
    progress: Annotated[bool, typer.Option("--progress/--no-progress", help="Show a progress bar.")] = True,
) -> None:
    """Label every point of each input; writes the labelled cloud and OUT.json (per-class summary, timings)."""
    if stream is not None:
        if frame_stride not in ("1", "auto"):
            raise ParameterError("--frame-stride applies to files; --stream labels the frames as they arrive")
        if shifts != 1:
            raise ParameterError("--shifts applies to files; --stream labels one trailing window as the frames arrive")
        if context:
            raise ParameterError("--context applies to files; --stream sees no frames ahead of the ones it labels")
        _stream(stream, out, model, backend, batch_size, seed, threads, realtime, speed, emit_every, tta, knn,
                kernels, refine)
        return
    if not inputs:
        raise ParameterError("give at least one input file (or --stream SOURCE)")
    for p in inputs:
        if not p.exists():
            raise ReadError("no such file or folder; check the path", p)
    from rich.console import Console

    from ..segment import Segmenter

    if engine not in ("local", "processes", "dask"):
        raise ParameterError(f"--engine must be local, processes or dask, got {engine!r}")
    if workers is not None and workers < 1:
        raise ParameterError(f"--workers must be >= 1, got {workers}")
    seg = Segmenter(model=model, scene=scene, backend=backend, batch_size=batch_size, seed=seed, threads=threads,
                    tta=tta, block_stride=parse_block_stride(block_stride),
                    frame_stride=parse_frame_stride(frame_stride), knn=knn, kernels=kernels, refine=refine,
                    shifts=shifts, context=context)
    console = Console(highlight=False)
    tiles = None
    if engine == "dask":
        from ..segment.dask_engine import DaskTiles

        tiles = DaskTiles(seg, scheduler=scheduler, workers=workers or 2, scene=scene or "catenary")
    elif engine == "processes":
        from ..segment.process_engine import ProcessTiles

        tiles = ProcessTiles(seg, workers=workers, scene=scene or "catenary")
    try:
        _run(inputs, out, seg, scene, format, chunk_size, progress, console, tiles)
    finally:
        if tiles is not None:
            tiles.close()


#: frame spacing (m) the shipped robotnet-catenary was trained on (1 m/s at 25 Hz); a survey gets the
#: hint where ``auto_frame_stride`` (benchmarks/density_bench.py's rule) picks a stride > 1
TRAINED_SPACING = 0.04


def _slow_survey_hint(summary: dict[str, Any], frame_stride: int) -> str | None:
    """A hint to use --frame-stride when the shipped catenary model labels a much denser survey."""
    spacing = summary.get("frame_spacing_m")
    if frame_stride != 1 or spacing is None or not spacing > 0:
        return None
    if Path(summary["model"]["checkpoint"]).stem != "robotnet-catenary":
        return None
    from ..preprocess.tiling import auto_frame_stride

    stride = auto_frame_stride(spacing, TRAINED_SPACING)
    if stride < 2:
        return None
    return (f"note: this survey's frames are {100 * spacing:.1f} cm apart; robotnet-catenary learnt "
            f"{100 * TRAINED_SPACING:.0f} cm (1 m/s at 25 Hz): --frame-stride {stride} labels such surveys better "
            "(benchmarks/density_bench.py)")


#: points from which a survey on the local engine gets the hint to use --engine processes (its
#: workers' ~2 s start is then a small share: the 16 km benchmark survey ran 1.37-1.50x faster that way)
ENGINE_HINT_POINTS = 2_000_000


def _engine_hint(summary: dict[str, Any], cores: int) -> str | None:
    """A hint to use --engine processes for a large catenary survey labelled in this process."""
    if summary.get("engine") != "local" or summary.get("scene") != "catenary" or cores < 2:
        return None
    if summary.get("points", 0) < ENGINE_HINT_POINTS or summary.get("backend") != "torch":
        return None
    return (f"note: --engine processes labels a survey this size faster on this machine's {cores} cores "
            "(one single-threaded worker per core; the 16 km benchmark survey ran 1.37-1.50x faster on 2 cores)")


def _run(inputs: list[Path], out: Path | None, seg: Any, scene: str | None, format: str | None, chunk_size: int,
         progress: bool, console: Any, tiles: Any) -> None:
    from rich.console import Console
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn
    from rich.table import Table

    from ..segment import segment_file

    many = len(inputs) > 1
    with Progress(TextColumn("{task.description}"), BarColumn(), TextColumn("{task.completed:,.0f} points"),
                  TextColumn("{task.fields[rate]}"), TimeElapsedColumn(), console=Console(stderr=True),
                  disable=not progress, transient=True) as bar:
        for src in inputs:
            task = bar.add_task(src.name, total=None, rate="")

            def advance(n: int, task: int = task) -> None:
                bar.advance(task, n)
                elapsed = bar.tasks[task].elapsed or 1e-9
                bar.update(task, rate=f"{bar.tasks[task].completed / elapsed:,.0f} pts/s")

            summary = segment_file(src, out, seg=seg, scene=scene, format=format, chunk_size=chunk_size,
                                   many=many, on_points=advance, engine=tiles)
            table = Table(title=f"{summary['output']} ({summary['model']['name']}, {summary['backend']}, "
                                f"{summary['engine']} engine)")
            table.add_column("class")
            table.add_column("points", justify="right")
            table.add_column("%", justify="right")
            acc = summary.get("accuracy")
            ious = {c["name"]: c["iou"] for c in acc["per_class"]} if acc else {}
            if acc:
                table.add_column("IoU vs input labels %", justify="right")
            total = max(summary["points"], 1)
            for c in summary["classes"]:
                row = [c["name"], f"{c['points']:,}", f"{100 * c['points'] / total:.2f}"]
                if acc:
                    iou = ious.get(c["name"])
                    row.append("–" if iou is None else f"{100 * iou:.2f}")
                table.add_row(*row)
            console.print(table)
            from ..segment.process_engine import default_workers

            for hint in (_slow_survey_hint(summary, seg.frame_stride), _engine_hint(summary, default_workers())):
                if hint:
                    console.print(hint)
            line = (f"{summary['points']:,} points in {summary['seconds']['total']:.1f} s "
                    f"({summary['points_per_second']:,.0f} points/s); summary {summary['output']}.json")
            if acc:
                line += (f"\naccuracy against the input's labels: OA {100 * acc['overall_accuracy']:.2f} %, "
                         f"mIoU {100 * acc['miou']:.2f} %")
            console.print(line)


def _stream(source: str, out: Path | None, model: str, backend: str, batch_size: int, seed: int,
            threads: int | None, realtime: bool, speed: float, emit_every: int, tta: bool = False,
            knn: str = "grid", kernels: str = "fused", refine: bool | None = None) -> None:
    import json

    from rich.console import Console

    from ..segment import Segmenter
    from ..segment.stream import open_source, stream_to_file

    if out is None or out.suffix.lower() not in (".las", ".laz"):
        raise ParameterError("--stream writes a LAS or LAZ file: give -o OUT.las or OUT.laz")
    seg = Segmenter(model=model, scene="catenary", backend=backend, batch_size=batch_size, seed=seed, threads=threads,
                    tta=tta, knn=knn, kernels=kernels, refine=refine)
    summary = stream_to_file(open_source(source, realtime=realtime, speed=speed), out, seg, emit_every)
    lat = summary["latency_ms"]
    Console(highlight=False).print(
        f"{summary['frames']:,} frames, {summary['points']:,} points → {out} in {summary['seconds']:.1f} s "
        f"({summary['frames_per_second']:.1f} frames/s); latency per frame median {lat['median']} ms, "
        f"p95 {lat['p95']} ms, max {lat['max']} ms")
    from ..core._atomic import atomic_path

    with atomic_path(Path(f"{out}.json")) as tmp:
        tmp.write_text(json.dumps(summary, indent=2), encoding="utf-8")
