"""Registration: a known 2 m / 10° offset is recovered; unrelated and symmetric scans fail clearly."""

import numpy as np
import pytest

from _buildings import design_model, reference, sensors, survey
from lidarinspect.core.errors import ParameterError, RegistrationError
from lidarinspect.core.mesh import LabelledMesh
from lidarinspect.core.schema import S3DIS
from lidarinspect.progress import (
    STRUCTURE,
    DesignModel,
    reference_from_design,
    register,
    rigid_transform,
    structure_mask,
    transform_error,
)
from lidarinspect.sim._building_parts import boxes_mesh
from lidarinspect.sim.building_survey import simulate_building_survey
from lidarinspect.sim.vlp16 import VLP16


def test_recovers_a_known_offset_of_2m_and_10_degrees():
    sv = survey(0.7)
    offset = rigid_transform(10.0, (2.0, 0.3, 0.1))
    moved = sv.scan.points @ offset[:3, :3].T + offset[:3, 3]
    ref = reference()
    traj = sensors(sv) @ offset[:3, :3].T + offset[:3, 3]  # the trajectory moves with its scan
    reg = register(moved, ref.cloud.points, sensors=traj, design_normals=ref.cloud.fields["normal"].astype(float))
    rot, shift = transform_error(reg.transform, np.linalg.inv(offset))
    assert rot <= 0.2 and shift <= 0.02, (rot, shift)
    assert reg.fitness > 0.9 and reg.inlier_rmse < 0.03
    back = reg.apply(moved)
    assert np.percentile(np.linalg.norm(back - sv.scan.points, axis=1), 95) < 0.03
    d = reg.to_dict()
    assert len(d["transform"]) == 4 and d["rotation_deg"] == pytest.approx(10.0, abs=0.2)


def test_an_unrelated_cloud_is_a_clear_failure_not_a_wrong_answer():
    rng = np.random.default_rng(1)
    junk = rng.uniform([0, 0, 0], [8, 8, 3], (30000, 3))
    with pytest.raises(RegistrationError, match="did not converge|ambiguous"):
        register(junk, reference().cloud.points)


def test_a_symmetric_shell_is_reported_ambiguous_and_init_resolves_it():
    boxes = np.array([[[0, 0, -0.2], [8, 5, 0]], [[0, -0.2, 0], [8, 0, 3]], [[0, 5, 0], [8, 5.2, 3]],
                      [[-0.2, 0, 0], [0, 5, 3]], [[8, 0, 0], [8.2, 5, 3]]])
    mesh = LabelledMesh.merge([boxes_mesh(b[None], 2, i, f"wall {i}") for i, b in enumerate(boxes)])
    ref = reference_from_design(DesignModel(mesh, [{"id": i, "class": 2, "name": f"wall {i}"} for i in range(5)], "box"), 0.03)
    pts = ref.cloud.points
    inner = pts[(pts[:, 0] > -0.01) & (pts[:, 0] < 8.01) & (pts[:, 1] > -0.01) & (pts[:, 1] < 5.01) & (pts[:, 2] > -0.01) & (pts[:, 2] < 2.99)]
    offset = rigid_transform(5.0, (1.0, 0.5, 0.0))
    moved = inner @ offset[:3, :3].T + offset[:3, 3]
    centre = np.array([[4.0, 2.5, 0.8]]) @ offset[:3, :3].T + offset[:3, 3]
    facing = {"sensors": centre, "design_normals": ref.cloud.fields["normal"].astype(float)}
    with pytest.raises(RegistrationError, match="ambiguous"):
        register(moved, pts, **facing)
    rough = rigid_transform(-4.0, (-0.9, -0.6, 0.0))
    reg = register(moved, pts, init=rough, **facing)
    rot, shift = transform_error(reg.transform, np.linalg.inv(offset))
    assert rot < 0.2 and shift < 0.02


def test_bad_arrays_are_refused():
    with pytest.raises(ParameterError):
        register(np.zeros((5, 3)), np.zeros((100, 3)))
    with pytest.raises(ParameterError):
        register(np.zeros((100, 2)), np.zeros((100, 3)))


def test_a_one_room_building_is_fitted_to_its_structure_not_its_missing_furniture():
    # seed 9203, 1 room, stage 0.5: matching every design point at the last ICP level left 0.371°
    sv = simulate_building_survey(9203, 0.5, 1, sensor=VLP16(azimuth_step_deg=0.4), design_spacing=0.03)
    ref = reference_from_design(design_model(sv.building), spacing=0.03)
    offset = rigid_transform(10.0, (2.0, 0.3, 0.1))
    moved = sv.scan.points @ offset[:3, :3].T + offset[:3, 3]
    traj = sensors(sv) @ offset[:3, :3].T + offset[:3, 3]
    keep = structure_mask(ref.cloud.label)
    names = {S3DIS.name_of(int(c)) for c in np.unique(np.asarray(ref.cloud.label)[keep])}
    assert names <= set(STRUCTURE) and {"wall", "floor"} <= names and not keep.all()
    kw = {"sensors": traj, "design_normals": ref.cloud.fields["normal"].astype(float)}
    reg = register(moved, ref.cloud.points, fine_design=keep, **kw)
    rot, shift = transform_error(reg.transform, np.linalg.inv(offset))
    assert rot <= 0.1 and shift <= 0.01, (rot, shift)
    assert reg.fitness > 0.95  # still scored against every design point
    assert structure_mask(np.full(500, 8)) is None  # no structure to speak of: match everything
    with pytest.raises(ParameterError):
        register(moved, ref.cloud.points, fine_design=keep[:10], **kw)


def test_a_near_square_room_turned_half_way_is_told_apart_at_the_fine_level():
    # seed 9203, 1 room (6.00 x 6.01 m), stage 0.35: only the door gap breaks the symmetry; the pose
    # turned by 180° fits the coarse levels within 0.005, the fine level by far less
    sv = simulate_building_survey(9203, 0.35, 1, sensor=VLP16(azimuth_step_deg=0.4), design_spacing=0.03)
    ref = reference_from_design(design_model(sv.building), spacing=0.03)
    offset = rigid_transform(10.0, (2.0, 0.3, 0.1))
    moved = sv.scan.points @ offset[:3, :3].T + offset[:3, 3]
    reg = register(moved, ref.cloud.points, sensors=sensors(sv) @ offset[:3, :3].T + offset[:3, 3],
                   design_normals=ref.cloud.fields["normal"].astype(float), fine_design=structure_mask(ref.cloud.label))
    rot, shift = transform_error(reg.transform, np.linalg.inv(offset))
    assert rot <= 0.2 and shift <= 0.02, (rot, shift)
