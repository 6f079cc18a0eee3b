"""The ``lidarinspect`` command line (typer + rich).

Every :class:`~lidarinspect.core.errors.LidarInspectError` becomes one readable line on
stderr and the error's exit code; nothing heavier than NumPy is imported at start-up.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Annotated, Any

import typer

from ..core.errors import LidarInspectError, ParameterError

app = typer.Typer(
    name="lidarinspect",
    help="LiDAR inspection toolkit: read, convert, filter and inspect point clouds from inspection robots.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)

def _register_subcommands() -> None:
    from .compile_cmd import compile_model
    from .context_cmd import train_context
    from .evaluate_cmd import evaluate
    from .export_cmd import export
    from .models_cmd import models
    from .progress_cmd import progress, reference
    from .ros_cmd import ros_node, ros_segment
    from .segment_cmd import segment
    from .simulate import app as simulate_app
    from .train_cmd import train
    from .view_cmd import view

    app.add_typer(simulate_app, name="simulate")
    app.command(name="models")(models)
    app.command(name="train")(train)
    app.command(name="train-context")(train_context)
    app.command(name="evaluate")(evaluate)
    app.command(name="segment")(segment)
    app.command(name="export")(export)
    app.command(name="compile")(compile_model)
    app.command(name="progress")(progress)
    app.command(name="reference")(reference)
    app.command(name="ros-node")(ros_node)
    app.command(name="ros-segment")(ros_segment)
    app.command(name="view")(view)


_Topic = Annotated[str | None, typer.Option("--topic", help="Bag topic (PointCloud2 or LaserScan).")]
_Schema = Annotated[str | None, typer.Option("--schema", help="Class schema the labels use: catenary, s3dis.")]
_Format = Annotated[str | None, typer.Option("--format", help="Input format name (see `lidarinspect formats`).")]
_Drop = Annotated[bool, typer.Option("--drop-nonfinite", help="Drop points with NaN/inf coordinates instead of failing.")]
_Odom = Annotated[str | None, typer.Option("--odom-topic", help="Odometry topic giving travel distance (LaserScan bags).")]
_Speed = Annotated[float | None, typer.Option("--speed", help="Constant robot speed in m/s for the travel distance d_i.")]
_Ticks = Annotated[float | None, typer.Option("--ticks-per-metre", help="Encoder ticks per metre (SICK telegrams with encoder data).")]
_Average = Annotated[int | None, typer.Option("--average", help="Average each beam over ±K neighbouring frames (seed 000 §4.2).")]


def _console(stderr: bool = False) -> Any:
    from rich.console import Console

    return Console(stderr=stderr, highlight=False)


def _reader_options(
    topic: str | None, odom_topic: str | None, speed: float | None, average: int | None, ticks: float | None = None
) -> dict[str, Any]:
    opts = {"topic": topic, "odom_topic": odom_topic, "speed": speed, "average": average, "ticks_per_metre": ticks}
    return {k: v for k, v in opts.items() if v is not None}


@app.command()
def info(
    path: Annotated[Path, typer.Argument(help="Point cloud file or folder (ROS 2 bag, S3DIS room).")],
    topic: _Topic = None,
    schema: _Schema = None,
    format: _Format = None,
    drop_nonfinite: _Drop = False,
    odom_topic: _Odom = None,
    speed: _Speed = None,
    average: _Average = None,
    ticks_per_metre: _Ticks = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print the summary as JSON.")] = False,
    chunk_size: Annotated[int, typer.Option(help="Points per chunk while scanning.")] = 2_000_000,
) -> None:
    """Count, bounds, fields and class histogram of a point cloud."""
    from ..io import detect_format
    from ._summary import summarize

    fmt = detect_format(path, format)
    opts = _reader_options(topic, odom_topic, speed, average, ticks_per_metre)
    summary = summarize(path, fmt.name, schema, "drop" if drop_nonfinite else "error", opts, chunk_size, progress=not as_json)
    if as_json:
        typer.echo(json.dumps(summary, indent=2))
        return
    from ._summary import render

    render(summary, _console())


@app.command()
def convert(
    src: Annotated[Path, typer.Argument(help="Input file or folder.")],
    dst: Annotated[Path, typer.Argument(help="Output file; the format follows the extension.")],
    topic: _Topic = None,
    schema: _Schema = None,
    format: _Format = None,
    to: Annotated[str | None, typer.Option("--to", help="Output format name, overriding the extension.")] = None,
    drop_nonfinite: _Drop = False,
    odom_topic: _Odom = None,
    speed: _Speed = None,
    average: _Average = None,
    ticks_per_metre: _Ticks = None,
) -> None:
    """Convert between formats (LAS/LAZ, PLY, PCD, E57, NPY/NPZ, text, frames, SICK, ROS bags)."""
    from .. import io

    opts = _reader_options(topic, odom_topic, speed, average, ticks_per_metre)
    with _spinner(f"reading {src}"):
        cloud = io.read(src, format, schema=schema, nonfinite="drop" if drop_nonfinite else "error", **opts)
    with _spinner(f"writing {dst}"):
        io.write(cloud, dst, to)
    _console().print(f"wrote {len(cloud):,} points to {dst}")


@app.command(name="filter")
def filter_cmd(
    src: Annotated[Path, typer.Argument(help="Input file.")],
    dst: Annotated[Path, typer.Argument(help="Output file.")],
    passthrough: Annotated[list[str] | None, typer.Option("--passthrough", help="AXIS:MIN:MAX, keep points inside (repeatable; axis x/y/z or a field).")] = None,
    crop: Annotated[str | None, typer.Option("--crop", help="xmin,ymin,zmin,xmax,ymax,zmax (absolute coordinates).")] = None,
    sor: Annotated[str | None, typer.Option("--sor", help="K:STD statistical outlier removal, e.g. 16:2.0.")] = None,
    ror: Annotated[str | None, typer.Option("--ror", help="RADIUS:MIN_NEIGHBOURS radius outlier removal, e.g. 0.1:4.")] = None,
    voxel: Annotated[float | None, typer.Option("--voxel", help="Voxel size in metres (labels by majority vote).")] = None,
    random: Annotated[int | None, typer.Option("--random", help="Keep N random points.")] = None,
    fps: Annotated[int | None, typer.Option("--fps", help="Keep N farthest-point samples.")] = None,
    seed: Annotated[int, typer.Option(help="Seed for --random / --fps.")] = 0,
    topic: _Topic = None,
    schema: _Schema = None,
    format: _Format = None,
    drop_nonfinite: _Drop = False,
) -> None:
    """Filter a cloud. Steps run in this order: non-finite removal, pass-through, crop, SOR, ROR, voxel, random, FPS."""
    from .. import io
    from .. import preprocess as pp

    steps: list[Any] = []
    if drop_nonfinite:
        steps.append(pp.RemoveNonFinite())
    steps += [pp.parse_passthrough(p) for p in passthrough or []]
    if crop:
        steps.append(pp.parse_crop(crop))
    if sor:
        steps.append(pp.parse_sor(sor))
    if ror:
        steps.append(pp.parse_ror(ror))
    if voxel is not None:
        steps.append(pp.VoxelDownsample(voxel))
    if random is not None:
        steps.append(pp.RandomSample(random, seed=seed))
    if fps is not None:
        steps.append(pp.FarthestPointSample(fps, seed=seed))
    if not steps:
        raise ParameterError("no filter given; use --passthrough, --crop, --sor, --ror, --voxel, --random or --fps")
    pipeline = pp.Compose(steps)
    opts = _reader_options(topic, None, None, None)
    console = _console()
    with _spinner(f"reading {src}"):
        cloud = io.read(src, format, schema=schema, nonfinite="keep" if drop_nonfinite else "error", **opts)
    with _spinner(f"{pipeline!r}"):
        out = pipeline(cloud)
    with _spinner(f"writing {dst}"):
        io.write(out, dst)
    console.print(f"{pipeline!r}\nkept {len(out):,} of {len(cloud):,} points → {dst}")


@app.command()
def formats() -> None:
    """List the supported formats and their extensions."""
    from rich.table import Table

    from ..io import FORMATS

    table = Table("format", "extensions", "read", "write", "stream", "description")
    for f in FORMATS.values():
        table.add_row(
            f.name, " ".join(f.extensions) or "(folder)", "yes" if f.reader else "-", "yes" if f.writer else "-",
            "yes" if f.streams else "-", f.description,
        )
    _console().print(table)


@app.command()
def schemas(name: Annotated[str | None, typer.Argument(help="Show one schema's classes.")] = None) -> None:
    """List the class schemas (or one schema's classes, ids, colours and ASPRS codes)."""
    from rich.table import Table

    from ..core.schema import get_schema, list_schemas

    console = _console()
    for sname in [name] if name else list_schemas():
        s = get_schema(sname)
        table = Table("id", "class", "colour", "ASPRS", title=f"{s.name}: {s.description}")
        for c in s.classes:
            hexc = "#{:02x}{:02x}{:02x}".format(*c.color)
            table.add_row(str(c.id), c.name, f"[on {hexc}]    [/] {hexc}", str(c.asprs))
        table.add_row("255", "unlabelled", "", "1")
        console.print(table)


_register_subcommands()


class _spinner:
    """A rich status spinner on stderr (silent when stderr is not a terminal)."""

    def __init__(self, text: str) -> None:
        self.text = text
        self._status: Any = None

    def __enter__(self) -> _spinner:
        if sys.stderr.isatty():
            self._status = _console(stderr=True).status(self.text)
            self._status.__enter__()
        return self

    def __exit__(self, *exc: object) -> None:
        if self._status is not None:
            self._status.__exit__(*exc)


def main(argv: list[str] | None = None) -> int:
    """Entry point: run the app, turning lidarinspect errors into one line and an exit code.

    Usage errors are reported by typer itself (exit code 2); a closed pipe (``| head``) ends quietly.
    """
    try:
        app(args=argv, standalone_mode=True)
    except LidarInspectError as exc:
        from rich.text import Text

        _console(stderr=True).print(Text("error: ", style="bold red") + Text(str(exc)), soft_wrap=True)
        return exc.exit_code
    except KeyboardInterrupt:
        _console(stderr=True).print("interrupted")
        return 130
    except BrokenPipeError:
        return 0
    except SystemExit as exc:
        code = exc.code
        return code if isinstance(code, int) else (0 if code is None else 1)
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
