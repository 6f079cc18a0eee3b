"""Small simulated buildings shared by the progress tests (built once per test process)."""

from __future__ import annotations

from functools import cache

import numpy as np

from lidarinspect.progress import DesignModel, reference_from_design
from lidarinspect.sim.building import build_stage, generate_building
from lidarinspect.sim.building_survey import simulate_building_survey
from lidarinspect.sim.robot_path import merge_scans, plan_path
from lidarinspect.sim.vlp16 import VLP16

FAST = {"sensor": VLP16(azimuth_step_deg=0.4), "keyframe_every": 5, "design_spacing": 0.03}
SEED, ROOMS = 4242, 2


def design_model(design) -> DesignModel:
    rows = [{"id": e.id, "class": e.label, "name": e.name, "kind": e.kind} for e in design.elements]
    return DesignModel(design.mesh, rows, f"sim-{design.seed}")


@cache
def survey(stage: float):
    return simulate_building_survey(SEED, stage, ROOMS, **FAST)


@cache
def reference():
    return reference_from_design(design_model(survey(1.0).building), spacing=0.03)


def sensors(sv) -> np.ndarray:
    """Sensor positions of a simulated survey (base pose + the sensor's mount offset)."""
    pose = sv.poses["true"]
    lz = sv.poses["sensor_to_base"][2, 3]
    return np.column_stack([pose[:, 0], pose[:, 1], np.full(len(pose), lz)])


@cache
def scan_without(element: int):
    """The complete building scanned with one element removed from the as-built mesh: (scan, sensors)."""
    design = generate_building(SEED, ROOMS)
    scene, _ = build_stage(design, 1.0)
    mesh = scene.mesh.without_elements([element])
    sensor = FAST["sensor"]
    path = plan_path(design, 0.7, sensor.rate_hz).every(FAST["keyframe_every"])
    scans = sensor.scan(mesh, path.poses, times=path.t, seed=SEED)
    cloud = merge_scans(scans, path.poses, None, seed=SEED)
    lz = sensor.sensor_to_base()[2, 3]
    return cloud, np.column_stack([path.poses[:, 0], path.poses[:, 1], np.full(len(path.poses), lz)])
