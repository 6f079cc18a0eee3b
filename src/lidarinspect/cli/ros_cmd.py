"""`lidarinspect ros-node`: the live ROS 1 progress node (seed 001's ROS pipeline)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from .segment_cmd import BLOCK_STRIDE_HELP, parse_block_stride

__all__ = ["ros_node"]


def ros_node(
    design: Annotated[Path, typer.Option("--design", help="The design: .ifc, .urdf, .sdf, a mesh or a labelled reference cloud.")],
    cloud_topic: Annotated[str, typer.Option(help="PointCloud2 topic of the scan (RTAB-Map's map by default).")] = "/rtabmap/cloud_map",
    name: Annotated[str, typer.Option(help="Node name: topics ~result, ~report, ~cloud and the service ~compare live under it.")] = "lidarinspect_progress",
    on_cloud: Annotated[bool, typer.Option("--on-cloud", help="Compare on every cloud received, not only when ~compare is called.")] = False,
    accumulate: Annotated[bool, typer.Option("--accumulate", help="Compare all clouds received so far (per-scan topics), not the latest.")] = False,
    no_register: Annotated[bool, typer.Option("--no-register", help="The clouds are already in design coordinates.")] = False,
    scan_labels: Annotated[str, typer.Option(help="Scan classes from: auto (a 'label' field, else the model), model, file, none.")] = "auto",
    reference_labels: Annotated[str, typer.Option(help="Reference classes from: design (its own), model (seed 001).")] = "design",
    model: Annotated[str, typer.Option(help="Indoor model for --scan-labels model.")] = "auto",
    backend: Annotated[str, typer.Option(help="Inference backend.")] = "torch",
    trajectory: Annotated[Path | None, typer.Option(help="Sensor positions in the cloud's frame (.npz poses, .npy/.csv x y z) for the visibility analysis.")] = None,
    odom_topic: Annotated[str | None, typer.Option(help="Else a nav_msgs/Odometry topic (in the cloud's frame): the robot's path as it drives.")] = None,
    sensor_offset: Annotated[str, typer.Option(help="The scanner's mount 'x,y,z' in the robot's base frame, m (with --odom-topic).")] = "0,0,0",
    sweeps: Annotated[bool, typer.Option("--sweeps", help="Each cloud is one scanner sweep (not a map), taken at the latest "
                                         "--odom-topic pose: the comparison then uses each point's ray.")] = False,
    spacing: Annotated[float, typer.Option(help="Reference sampling spacing, m.")] = 0.02,
    units: Annotated[str | None, typer.Option(help="Length unit of mesh files that do not say.")] = None,
    tolerance: Annotated[float, typer.Option(help="Coverage tolerance, m.")] = 0.05,
    match: Annotated[str, typer.Option(help="Coverage needs the element's class (class), not (geometry), or only near other elements (hybrid).")] = "class",
    output: Annotated[Path | None, typer.Option("-o", "--output", help="Also write each report into this folder.")] = None,
    frame_id: Annotated[str, typer.Option(help="frame_id of the published messages (the design's frame).")] = "map",
    block_stride: Annotated[str, typer.Option(help=BLOCK_STRIDE_HELP)] = "auto",
    design_prior: Annotated[float, typer.Option(help="Model labels: prior odds of the design's classes near each point "
                                                "(0: the model alone); see lidarinspect progress.")] = 100.0,
) -> None:
    """Run a ROS 1 node: subscribe to a scan, compare it with the design on each ~compare service call (or every
    cloud), publish lidarinspect_msgs/ProgressReport on ~result, the JSON on ~report and the heat map on ~cloud."""
    from rich.console import Console

    from ..core.errors import ParameterError
    from ..progress import CompareOptions
    from ..service.ros_node import ProgressNode

    try:
        offset = tuple(float(v) for v in sensor_offset.split(","))
    except ValueError:
        raise ParameterError(f"--sensor-offset must be 'x,y,z' in metres, got {sensor_offset!r}") from None
    if len(offset) != 3:
        raise ParameterError(f"--sensor-offset must be 'x,y,z' in metres, got {sensor_offset!r}")
    opts = CompareOptions(tolerance=tolerance, match=match, extra_distance=max(0.2, 2 * tolerance))
    node = ProgressNode(design, name=name, cloud_topic=cloud_topic, register_scan=not no_register,
                        scan_labels=scan_labels, reference_labels=reference_labels, model=model, backend=backend,
                        trajectory=trajectory, odom_topic=odom_topic, sensor_offset=offset,
                        spacing=spacing, units=units, options=opts, on_cloud=on_cloud, accumulate=accumulate,
                        output=output, frame_id=frame_id, block_stride=parse_block_stride(block_stride),
                        design_prior=design_prior, sweeps=sweeps)
    node.start()
    con = Console(highlight=False)
    con.print(f"{node.resolved('~')}: ready: design {design} ({len(node.reference.cloud):,} reference points, "
              f"{node.reference_seconds:.1f} s); subscribed to {cloud_topic}; service {node.resolved('~compare')}; "
              f"publishing {node.resolved('~result')}, {node.resolved('~report')}, {node.resolved('~cloud')}")
    node.spin()
    con.print(f"{node.name}: shut down after {node.comparisons} comparison(s)")


def ros_segment(
    scan_topic: Annotated[str, typer.Option(help="sensor_msgs/LaserScan topic of the 2D scanner.")] = "/scan",
    odom_topic: Annotated[str, typer.Option(help="nav_msgs/Odometry topic: its path length is the travel distance d_i.")] = "/odom",
    speed: Annotated[float | None, typer.Option(help="Constant speed in m/s instead of odometry.")] = None,
    model: Annotated[str, typer.Option(help="A catenary model: pretrained name or checkpoint.")] = "auto",
    backend: Annotated[str, typer.Option(help="Inference backend.")] = "torch",
    emit_every: Annotated[int, typer.Option(help="Label a trailing window every N frames (latency vs. work).")] = 2,
    output: Annotated[Path | None, typer.Option("-o", "--output", help="Also write the labelled frames to this LAS / LAZ file.")] = None,
    name: Annotated[str, typer.Option(help="Node name: the labelled frames go to ~labelled.")] = "lidarinspect_segment",
    frame_id: Annotated[str, typer.Option(help="frame_id of the labelled clouds (eq. 7 coordinates).")] = "track",
    max_wait: Annotated[float, typer.Option(help="Seconds a scan waits for odometry at its stamp.")] = 0.5,
) -> None:
    """Run a ROS 1 node that labels LaserScan frames as they arrive (catenary model, bounded history) and
    publishes each labelled frame as a PointCloud2 on ~labelled."""
    from rich.console import Console

    from ..segment import Segmenter
    from ..service.ros_segment import SegmentNode

    node = SegmentNode(Segmenter(model=model, scene="catenary", backend=backend), name=name, scan_topic=scan_topic,
                       odom_topic=odom_topic, speed=speed, emit_every=emit_every, output=output, frame_id=frame_id,
                       max_wait=max_wait)
    node.start()
    con = Console(highlight=False)
    travel = f"{speed} m/s" if speed is not None else odom_topic
    con.print(f"{node.resolved('~')}: ready: model {node.stream.ckpt.model_name}; scans from {scan_topic}, "
              f"travel from {travel}; publishing {node.resolved('~labelled')}")
    s = node.run()
    lat = s["latency_ms"]
    con.print(f"{name}: shut down: {s['frames']} frames, {s['points']:,} points labelled, {node.published} clouds "
              f"published; latency per frame median {lat['median']} ms, p95 {lat['p95']} ms, max {lat['max']} ms; "
              f"most scans queued for the model {node.backlog}"
              + (f"; wrote {output}" if output is not None else ""))
