"""would_see: the rays a survey would have put on each unbuilt element, had it been built."""

import numpy as np
import pytest

from lidarinspect.core.errors import ParameterError
from lidarinspect.core.mesh import LabelledMesh
from lidarinspect.sim.building_survey import simulate_building_survey
from lidarinspect.sim.vlp16 import VLP16
from lidarinspect.sim.would_see import would_see

SENSOR = VLP16(azimuth_step_deg=0.4, range_sigma=0.0)


def test_would_see_counts_the_rays_a_built_element_would_take():
    sv = simulate_building_survey(7, stage=0.5, rooms=2, sensor=SENSOR, keyframe_every=10, design_spacing=0.05)
    rays = would_see(sv, SENSOR)
    assert set(rays) == {k for k, t in sv.truth.items() if t["fraction"] < 1}
    missing = [k for k, t in sv.truth.items() if t["fraction"] == 0]
    assert missing and all(v >= 0 for v in rays.values())
    # scan the as-built scene with the most-seen missing element added: it takes exactly those rays
    eid = max(missing, key=lambda k: rays[k])
    element = next(e for e in sv.building.elements if e.id == eid)
    scene = LabelledMesh.merge([sv.as_built.mesh, element.mesh])
    cloud = SENSOR.scan(scene, sv.poses["true"], times=sv.poses["t"], merge=True, seed=0)
    got = int((np.asarray(cloud.fields["element_id"]) == eid).sum())
    assert rays[eid] > 100 and got == pytest.approx(rays[eid], rel=0.01)
    with pytest.raises(ParameterError):
        would_see(object())
