"""`lidarinspect simulate catenary|building`: labelled surveys + a dataset manifest."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Annotated, Any

import typer

from ..core.errors import ParameterError

app = typer.Typer(help="Simulate labelled robot surveys (catenary with a SICK LMS511, buildings with a VLP-16).", no_args_is_help=True)

_Out = Annotated[Path, typer.Option("-o", "--out", help="Output folder (created); a manifest.json is added or updated.")]
_Seed = Annotated[int, typer.Option(help="Seed of the first scene; scene i uses seed + i.")]
_Scenes = Annotated[int, typer.Option(help="Number of scenes (each its own seed).")]
_Split = Annotated[str | None, typer.Option(help="Force the split (train/val/test); default: derived from each scene's seed.")]
_Overwrite = Annotated[bool, typer.Option("--overwrite", help="Regenerate scenes already in the folder's manifest.")]
_Png = Annotated[bool, typer.Option("--png/--no-png", help="Also write a class-coloured PNG per scene.")]


def _check(scenes: int, split: str | None, out: Path, names: list[str], overwrite: bool) -> None:
    """Validate options and refuse, before any work, to clobber scenes already in the manifest."""
    from ..io.manifest import existing_ids

    if scenes < 1:
        raise ParameterError(f"--scenes must be ≥ 1, got {scenes}")
    if split not in (None, "train", "val", "test"):
        raise ParameterError(f"--split must be train, val or test, got {split!r}")
    clash = sorted(set(names) & existing_ids(out)) if out.is_dir() and not overwrite else []
    if clash:
        raise ParameterError(f"{out}: scenes {clash} already exist; pass --overwrite to regenerate them or pick another --seed")


def _summary_table(title: str, rows: list[dict[str, Any]], schema: Any) -> Any:
    """Scenes (points, seconds) and the class histogram over all of them, as one rich group."""
    import numpy as np
    from rich.console import Group
    from rich.table import Table

    scenes = Table("scene", "split", "points", "seconds", title=title)
    for r in rows:
        scenes.add_row(r["id"], r["split"], f"{r['points']:,}", f"{r['seconds']:.1f}")
    hist = schema.histogram(np.concatenate([r["labels"] for r in rows]))
    total = max(sum(hist.values()), 1)
    classes = Table("class", "points", "%", title="points per class (all scenes)")
    for name, n in hist.items():
        classes.add_row(name, f"{n:,}", f"{100 * n / total:.2f}")
    return Group(scenes, classes)


@app.command()
def catenary(
    out: _Out,
    km: Annotated[float, typer.Option(help="Length of each survey in km.")] = 1.0,
    seed: _Seed = 0,
    scenes: _Scenes = 1,
    speed: Annotated[float, typer.Option(help="Robot speed in m/s (25 Hz scans).")] = 1.0,
    average: Annotated[int, typer.Option(help="Frame averaging ±K (seed 000 §4.2) in the LAS output.")] = 0,
    split: _Split = None,
    label_rule: Annotated[str, typer.Option(help="Label of a point whose footprint mixes elements: 'nearest' "
                                            "surface (default) or 'dominant' (most echo energy).")] = "nearest",
    remission_spread: Annotated[float, typer.Option(help="Per-element log-normal σ of the remission behind "
                                                    "`intensity` (0 = one value per class; 0.3 ≈ ±35 %).")] = 0.0,
    png: _Png = False,
    overwrite: _Overwrite = False,
) -> None:
    """Catenary surveys: `<name>.las` (labels, element ids), raw `<name>.frames.npz`, `<name>.params.json`."""
    from ..core.schema import CATENARY
    from ..io.manifest import SceneEntry, split_for_seed, update_manifest
    from ..sim.sick_lms511 import SickLMS511
    from ..sim.survey import simulate_catenary_survey, write_catenary_survey
    from .main import _console

    _check(scenes, split, out, [f"catenary-s{seed + i}" for i in range(scenes)], overwrite)
    if km <= 0:
        raise ParameterError(f"--km must be positive, got {km}")
    sensor = SickLMS511(label_rule=label_rule, remission_spread=remission_spread)
    out.mkdir(parents=True, exist_ok=True)
    rows, entries = [], []
    console = _console()
    for i in range(scenes):
        s = seed + i
        name = f"catenary-s{s}"
        t0 = time.perf_counter()
        with console.status(f"simulating {name}: {km:g} km at {speed:g} m/s"):
            survey = simulate_catenary_survey(km * 1000.0, s, speed_mps=speed, average=average, sensor=sensor)
            paths = write_catenary_survey(survey, out, name)
            if png:
                from ..viewer.png import render_png

                render_png(survey.cloud, out / f"{name}.png", views=("yz", "xy", "3d"), title=f"{name}: {km:g} km, {len(survey.cloud):,} points")
        sp = split or split_for_seed(s)
        entries.append(SceneEntry(
            id=name, cloud=paths["las"].name, split=sp, seed=s, points=len(survey.cloud),
            frames=paths["frames"].name, params=paths["params"].name, length_m=km * 1000.0,
            meta={"speed_mps": speed, "average": average, "label_rule": label_rule,
                  **({"remission_spread": remission_spread} if remission_spread else {})},
        ))
        rows.append({"id": name, "split": sp, "points": len(survey.cloud), "seconds": time.perf_counter() - t0,
                     "labels": survey.cloud.fields["label"]})
    update_manifest(out, entries, "catenary", "catenary", generator={"name": "lidarinspect.sim.survey", "sensor": "SICK LMS511"}, replace=overwrite)
    console.print(_summary_table(f"catenary surveys → {out}", rows, CATENARY))


@app.command()
def building(
    out: _Out,
    stage: Annotated[str, typer.Option(help="Construction stage 0..1 or a named stage (see sim.building).")] = "0.6",
    seed: _Seed = 0,
    scenes: _Scenes = 1,
    rooms: Annotated[int, typer.Option(help="Rooms per building.")] = 3,
    drift: Annotated[bool, typer.Option("--drift/--no-drift", help="Merge scans with drifting odometry poses.")] = False,
    tilt: Annotated[float, typer.Option(help="Upward tilt of the VLP-16 in degrees (a level one barely sees the ceiling).")] = 0.0,
    mount_height: Annotated[float, typer.Option(help="VLP-16 height above the floor in metres.")] = 0.8,
    split: _Split = None,
    png: _Png = False,
    overwrite: _Overwrite = False,
) -> None:
    """Building surveys, one folder per scene: as-built `<name>.las`, full `design.las`, `<name>.truth.json`."""
    from ..core.schema import S3DIS
    from ..io.manifest import SceneEntry, split_for_seed, update_manifest
    from ..sim.building_survey import simulate_building_survey, write_building_survey
    from ..sim.vlp16 import VLP16
    from .main import _console

    _check(scenes, split, out, [f"building-s{seed + i}" for i in range(scenes)], overwrite)
    try:
        stage_value: float | str = float(stage)
    except ValueError:
        stage_value = stage
    out.mkdir(parents=True, exist_ok=True)
    rows, entries = [], []
    console = _console()
    for i in range(scenes):
        s = seed + i
        name = f"building-s{s}"
        folder = out / name
        folder.mkdir(exist_ok=True)
        t0 = time.perf_counter()
        with console.status(f"simulating {name}: {rooms} rooms, stage {stage}"):
            sensor = VLP16(mount_xyz=(0.0, 0.0, mount_height), mount_rpy_deg=(0.0, -tilt, 0.0))
            survey = simulate_building_survey(s, stage=stage_value, rooms=rooms, drift=drift, sensor=sensor)
            paths = write_building_survey(survey, folder, name)
            if png:
                from ..viewer.png import render_png

                render_png(survey.scan, folder / f"{name}.png", views=("top", "3d"), up="z", title=f"{name}: stage {stage}")
        sp = split or split_for_seed(s)
        rel = {k: str(p.relative_to(out)) for k, p in paths.items()}
        entries.append(SceneEntry(
            id=name, cloud=rel["scan"], split=sp, seed=s, points=len(survey.scan), design=rel["design"],
            truth=rel["truth"], rooms=rooms, meta={"stage": stage_value, "drift": drift, "tilt_deg": tilt, "mount_height": mount_height},
        ))
        rows.append({"id": name, "split": sp, "points": len(survey.scan), "seconds": time.perf_counter() - t0,
                     "labels": survey.scan.fields["label"]})
    update_manifest(out, entries, "building", "s3dis", generator={"name": "lidarinspect.sim.building_survey", "sensor": "Velodyne VLP-16"}, replace=overwrite)
    console.print(_summary_table(f"building surveys → {out}", rows, S3DIS))
