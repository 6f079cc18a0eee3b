"""Which unbuilt elements the survey could have seen: the truth behind "unobserved".

A progress comparison can only call an element missing if the scanner looked where it would
stand. For a simulated survey that is known exactly: cast the survey's rays (same poses,
same sensor, no noise) once against the as-built scene and once against each unbuilt
element alone; a ray "would see" the element when it reaches the element's surface before
the as-built scene and within the sensor's range. An element that would take only a handful
of rays cannot be told apart from one the robot never looked at — the honest answer for it
is *unobserved*, and ``benchmarks/progress_bench.py`` scores it so (fewer than 10 rays).
"""

from __future__ import annotations

from typing import Any

from ..core.errors import ParameterError
from .raycast import Raycaster
from .vlp16 import VLP16

__all__ = ["would_see"]


def would_see(survey: Any, sensor: VLP16 | None = None, *, backend: str = "embree") -> dict[int, int]:
    """Rays that would hit each element that is not completely built, had it been built in
    full with everything else as built.

    ``survey``: a :class:`~lidarinspect.sim.building_survey.BuildingSurvey`; ``sensor``: the
    VLP-16 it used (default :class:`VLP16`). Returns ``{element id: rays}`` for every element
    whose truth ``fraction`` is below 1.
    """
    for attr in ("building", "as_built", "poses", "truth"):
        if not hasattr(survey, attr):
            raise ParameterError(f"would_see needs a BuildingSurvey; {type(survey).__name__} has no {attr!r}")
    sensor = sensor if sensor is not None else VLP16()
    o, d = sensor.world_rays(survey.poses["true"])
    built = Raycaster(survey.as_built.mesh, backend).cast(o, d).distance
    todo = [e for e in survey.building.elements if survey.truth[e.id]["fraction"] < 1]
    out: dict[int, int] = {}
    for e in todo:
        t = Raycaster(e.mesh, backend).cast(o, d).distance
        seen = (t < built - 1e-3) & (t >= sensor.min_range) & (t <= sensor.max_range)
        out[e.id] = int(seen.sum())
    return out
