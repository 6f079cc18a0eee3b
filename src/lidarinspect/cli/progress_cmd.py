"""`lidarinspect progress` (scan vs design → report) and `lidarinspect reference` (design → labelled cloud)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from .segment_cmd import BLOCK_STRIDE_HELP, parse_block_stride

__all__ = ["progress", "reference"]


def progress(
    scan: Annotated[Path, typer.Option("--scan", help="The as-built scan (any readable format).")],
    design: Annotated[Path, typer.Option("--design", help="The design: .ifc, .urdf, .sdf, a mesh (.stl .obj .ply .glb .gltf) "
                                         "or a labelled reference cloud (.npy, .las, ...).")],
    out: Annotated[Path, typer.Option("-o", "--out", help="Report folder (progress.json, report.md/.html, plots, deviation.ply).")],
    no_register: Annotated[bool, typer.Option("--no-register", help="The scan is already in design coordinates.")] = False,
    scan_labels: Annotated[str, typer.Option(help="Scan classes from: auto (the scan's labels, else the model), model, file, none.")] = "auto",
    reference_labels: Annotated[str, typer.Option(help="Reference classes from: design (its own), model (seed 001).")] = "design",
    model: Annotated[str, typer.Option(help="Indoor model for --scan-labels/--reference-labels model.")] = "auto",
    backend: Annotated[str, typer.Option(help="Inference backend (torch, torch-compile, torch-aot, onnxruntime, openvino, auto).")] = "torch",
    trajectory: Annotated[str, typer.Option(help="Sensor positions for the visibility analysis: a file (.npz poses, "
                                            ".npy/.csv x y z), 'auto' (<scan>.poses.npz beside the scan) or 'none'.")] = "auto",
    spacing: Annotated[float, typer.Option(help="Reference sampling spacing for mesh / IFC / URDF designs, m.")] = 0.02,
    units: Annotated[str | None, typer.Option(help="Length unit of mesh files that do not say (mm for SolidWorks).")] = None,
    tolerance: Annotated[float, typer.Option(help="Coverage tolerance, m.")] = 0.05,
    fov: Annotated[str, typer.Option(help="The scanner's vertical field of view 'lo:hi' in degrees (VLP-16: -15:15).")] = "-15:15",
    max_range: Annotated[float, typer.Option(help="The scanner's range for the visibility analysis, m.")] = 100.0,
    match: Annotated[str, typer.Option(help="Coverage needs scan points of the element's class (class), not (geometry), "
                                     "or only near other elements (hybrid).")] = "class",
    deviation: Annotated[str, typer.Option(help="Deviation: plane (to the design surface) or c2c (nearest design point).")] = "plane",
    voxel: Annotated[float, typer.Option(help="Registration voxel (FPFH / RANSAC), m.")] = 0.1,
    block_stride: Annotated[str, typer.Option(help=BLOCK_STRIDE_HELP)] = "auto",
    design_prior: Annotated[float, typer.Option(help="Model labels: the design's classes within --tolerance of a point "
                                                "are this many times as likely a priori (Bayes; 0: the model alone).")] = 100.0,
    init: Annotated[str | None, typer.Option(help="Rough pose scan → design 'x,y,z,yaw_deg' instead of the global search.")] = None,
    save_reference: Annotated[Path | None, typer.Option(help="Also write the reference cloud here (.npy or any format).")] = None,
    ros_bag: Annotated[Path | None, typer.Option("--ros-bag", help="Also write the result for ROS: /progress/report "
                                                 "(std_msgs/String, the JSON) and /progress/cloud (PointCloud2, the "
                                                 "deviation heat map); .bag = ROS 1, else a ROS 2 bag (.mcap: MCAP).")] = None,
) -> None:
    """Compare an as-built scan with its design: registration, per-class and per-element status, completion %,
    deviation, extra objects; writes a JSON result and a Markdown / HTML report."""
    from rich.console import Console

    from ..core.errors import ParameterError
    from ..progress import CompareOptions, rigid_transform, run_progress, run_warnings
    from ..progress import save_reference as _save_ref
    from ..progress.report import write_report

    rough = None
    if init is not None:
        try:
            x, y, z, yaw = (float(v) for v in init.split(","))
        except ValueError:
            raise ParameterError(f"--init must be 'x,y,z,yaw_deg' (four numbers), got {init!r}") from None
        rough = rigid_transform(yaw, (x, y, z))
    try:
        fov_lo, fov_hi = (float(v) for v in fov.split(":"))
    except ValueError:
        raise ParameterError(f"--fov must be 'lo:hi' in degrees, got {fov!r}") from None
    if not -90 <= fov_lo < fov_hi <= 90:
        raise ParameterError(f"--fov needs -90 <= lo < hi <= 90, got {fov!r}")
    opts = CompareOptions(tolerance=tolerance, match=match, deviation=deviation, extra_distance=max(0.2, 2 * tolerance),
                          fov_deg=(fov_lo, fov_hi), max_range=max_range)
    run = run_progress(scan, design, register_scan=not no_register, init=rough, scan_labels=scan_labels,
                       reference_labels=reference_labels, model=model, backend=backend,
                       trajectory=None if trajectory == "none" else trajectory, spacing=spacing, units=units,
                       options=opts, voxel=voxel, block_stride=parse_block_stride(block_stride), design_prior=design_prior)
    paths = write_report(run, out)
    if save_reference is not None:
        _save_ref(run.reference, save_reference)
    if ros_bag is not None:
        from ..io.bag import write_report_bag
        from ..progress.report import heatmap_cloud

        write_report_bag(heatmap_cloud(run), paths["json"].read_text(encoding="utf-8"), ros_bag)
    con = Console(highlight=False)
    d = run.to_dict()
    c = d["completion"]
    if d["registration"]:
        r = d["registration"]
        con.print(f"registration: fitness {r['fitness']:.3f}, inlier RMSE {r['inlier_rmse'] * 100:.2f} cm, "
                  f"rotation {r['rotation_deg']:.2f}°, translation {r['translation_m']:.3f} m")
    con.print(f"completion {c['completion_pct']}% — elements built {c['built']}, partial {c['partial']}, "
              f"missing {c['missing']}, unobserved {c['unobserved']}; extra objects {len(d['extras'])}")
    for row in d["classes"]:
        if row["reference_points"]:
            con.print(f"  {row['class_name']:<9} {'present' if row['present'] else 'MISSING':<8} completion "
                      f"{row['completion_pct'] if row['completion_pct'] is not None else 'n/a'}%  "
                      f"(built {row['built']}, partial {row['partial']}, missing {row['missing']})")
    dev = d["deviation"]
    con.print(f"deviation ({dev['method']}): mean {dev['mean']} m, p95 {dev['p95']} m; report: {paths['html']}")
    for warning in run_warnings(d["inputs"]):
        con.print(f"note: {warning}")


def reference(
    design: Annotated[Path, typer.Argument(help="Design: .ifc, .urdf, .sdf, mesh file or labelled cloud.")],
    out: Annotated[Path, typer.Option("-o", "--out", help="Reference cloud to write (.npy as in seed 001, or any format).")],
    spacing: Annotated[float, typer.Option(help="Sampling spacing, m (one point per spacing²).")] = 0.02,
    units: Annotated[str | None, typer.Option(help="Length unit of mesh files that do not say.")] = None,
    default_class: Annotated[str | None, typer.Option(help="S3DIS class for mesh elements whose name suggests none.")] = None,
) -> None:
    """Turn a design into a labelled reference cloud (label, element_id, normal) + <stem>.elements.json."""
    from rich.console import Console

    from ..progress import load_reference, save_reference

    ref = load_reference(design, spacing=spacing, units=units, default_class=default_class)
    save_reference(ref, out)
    classes: dict[str, int] = {}
    for e in ref.elements.values():
        classes[e["class_name"]] = classes.get(e["class_name"], 0) + 1
    Console(highlight=False).print(
        f"{out}: {len(ref.cloud):,} points, {len(ref.elements)} elements "
        f"({', '.join(f'{k} {v}' for k, v in sorted(classes.items()))})"
        + (f"; unmapped: {ref.unmapped}" if ref.unmapped else ""))
