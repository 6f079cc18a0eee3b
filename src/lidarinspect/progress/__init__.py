"""Construction progress (seed 001, ConstructEye): what is built, what is missing, what is out of place.

Design → :mod:`.reference` (meshes, URDF / SDF, IFC, labelled clouds → labelled reference
cloud) → :mod:`.register` (FPFH + RANSAC, point-to-plane ICP) → scan labels (the scan's own,
the shipped indoor model, or none) → :mod:`.compare` (per class, per element, completion %,
deviation, extra objects; :mod:`.visibility` decides what the robot could see) →
:mod:`.report` (JSON, Markdown, HTML with plots). :func:`run_progress` does all of it.
"""

from ._design import DesignModel, class_from_name
from .compare import CompareOptions, ProgressResult, compare
from .pipeline import NO_TRAJECTORY_WARNING, ProgressRun, run_progress, run_warnings
from .reference import (
    Reference,
    load_reference,
    reference_from_cloud,
    reference_from_design,
    sample_mesh,
    save_reference,
)
from .register import (
    STRUCTURE,
    Registration,
    register,
    rigid_transform,
    structure_mask,
    transform_error,
)
from .visibility import load_trajectory, observable, point_frames, seen_through, trajectory_times

__all__ = [
    "DesignModel",
    "class_from_name",
    "Reference",
    "load_reference",
    "reference_from_cloud",
    "reference_from_design",
    "sample_mesh",
    "save_reference",
    "Registration",
    "register",
    "rigid_transform",
    "transform_error",
    "structure_mask",
    "STRUCTURE",
    "CompareOptions",
    "ProgressResult",
    "compare",
    "load_trajectory",
    "trajectory_times",
    "point_frames",
    "observable",
    "seen_through",
    "ProgressRun",
    "run_progress",
    "run_warnings",
    "NO_TRAJECTORY_WARNING",
]
