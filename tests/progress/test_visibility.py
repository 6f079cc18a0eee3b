"""Visibility (field of view, range, line of sight) and the height-profile completion of one element."""

import numpy as np
import pytest

from lidarinspect.core.errors import ParameterError, ReadError
from lidarinspect.progress import (
    load_trajectory,
    observable,
    point_frames,
    seen_through,
    trajectory_times,
)
from lidarinspect.progress._elements import element_status


def _wall(x: float) -> np.ndarray:
    y, z = np.meshgrid(np.arange(-2, 2, 0.05), np.arange(0, 3, 0.05))
    return np.column_stack([np.full(y.size, x), y.ravel(), z.ravel()])


def test_a_wall_hides_what_is_behind_it_and_the_field_of_view_limits_the_height():
    sensor = np.array([[0.0, 0.0, 0.8]])
    near = _wall(3.0)  # scanned: it occupies the view
    far = _wall(6.0)
    assert not observable(far, sensor, near).any()  # behind the scanned wall
    seen = observable(near, sensor, near)
    slope = (near[:, 2] - 0.8) / np.hypot(near[:, 0], near[:, 1])
    inside = np.abs(slope) <= np.tan(np.radians(15)) - 0.01
    outside = np.abs(slope) >= np.tan(np.radians(15)) + 0.01
    assert seen[inside].mean() > 0.95 and not seen[outside].any()
    assert observable(far, sensor, np.empty((0, 3)))[np.abs((far[:, 2] - 0.8) / 6) < 0.2].all()  # nothing in between
    assert not observable(far, sensor, np.empty((0, 3)), max_range=5.0).any()
    with pytest.raises(ParameterError):
        observable(far, np.empty((0, 3)), near)


def test_a_surface_is_seen_only_from_in_front_of_it():
    wall = _wall(3.0)
    sensor = np.array([[0.0, 0.0, 0.8]])
    facing = np.tile([-1.0, 0.0, 0.0], (len(wall), 1))  # the face towards the sensor
    free = observable(wall, sensor, np.empty((0, 3)))
    assert free.sum() > 100
    assert np.array_equal(observable(wall, sensor, np.empty((0, 3)), normals=facing), free)
    assert not observable(wall, sensor, np.empty((0, 3)), normals=-facing).any()  # its back face: never
    with pytest.raises(ParameterError):
        observable(wall, sensor, np.empty((0, 3)), normals=facing[:3])


def test_trajectory_files(tmp_path):
    poses = np.array([[1.0, 2.0, 0.0], [2.0, 2.0, np.pi / 2]])
    s2b = np.eye(4)
    s2b[:3, 3] = [0.1, 0.0, 0.8]
    np.savez(tmp_path / "scan.poses.npz", true=poses, sensor_to_base=s2b, origin=np.array([10.0, 0, 0]))
    pos = load_trajectory(tmp_path / "scan.poses.npz")
    assert np.allclose(pos, [[11.1, 2.0, 0.8], [12.0, 2.1, 0.8]])
    np.savetxt(tmp_path / "t.csv", pos, delimiter=",")
    assert np.allclose(load_trajectory(tmp_path / "t.csv"), pos)
    (tmp_path / "bad.csv").write_text("1,2\n")
    with pytest.raises(ReadError):
        load_trajectory(tmp_path / "bad.csv")
    with pytest.raises(ReadError):
        load_trajectory(tmp_path / "none.npz")


def _profile(built: float, seen_top: float = 3.0, h: float = 3.0):
    z = np.linspace(0, h, 3001)
    return z, z <= built * h, z <= seen_top


def test_height_profile_completion():
    z, cov, seen = _profile(0.4)
    row = element_status(z, cov, np.ones_like(cov), bin_height=0.05)
    assert row["status"] == "partial" and row["completion"] == pytest.approx(0.4, abs=0.02)
    z, cov, seen = _profile(1.0, seen_top=1.8)  # complete, its top out of the field of view
    cov &= seen
    row = element_status(z, cov, seen, bin_height=0.05)
    assert row["status"] == "built" and row["completion"] == 1.0
    row = element_status(z, np.zeros_like(cov), seen, bin_height=0.05)
    assert row["status"] == "missing" and row["completion"] == 0.0
    row = element_status(z, np.zeros_like(cov), np.zeros_like(cov), bin_height=0.05)
    assert row["status"] == "unobserved" and row["completion"] is None
    z, cov, _ = _profile(0.6)
    gap = (z > 0.5) & (z < 1.0)  # occluded in the middle (a bookcase in front), seen above
    row = element_status(z, cov & ~gap, ~gap, bin_height=0.05)
    assert row["completion"] == pytest.approx(0.6, abs=0.02)


def test_one_absent_band_at_the_edge_of_view_does_not_cut_an_element():
    z, cov, seen = _profile(1.0, seen_top=1.4)  # complete door, seen up to 1.4 m
    cov &= z < 1.35  # the last 5 cm band seen: too few points labelled door
    row = element_status(z, cov, seen, bin_height=0.05)
    assert row["status"] == "built" and row["completion"] == 1.0
    row = element_status(z, cov, seen, bin_height=0.05, absent_bins=1)  # the old rule cut it there
    assert row["completion"] == pytest.approx(1.35 / 3.0, abs=0.02)
    z, cov, seen = _profile(0.4, seen_top=1.3)  # partial: 10 cm of absence above 1.2 m suffices
    assert element_status(z, cov, seen, bin_height=0.05)["completion"] == pytest.approx(0.4, abs=0.02)
    z, cov, seen = _profile(0.0)
    assert element_status(z, cov, z < 0.06, bin_height=0.05)["status"] == "missing"  # nothing present: one band suffices


def test_rays_through_a_plane_see_it_rays_ending_on_it_or_in_front_do_not():
    y, z = np.meshgrid(np.arange(-0.5, 0.5, 0.1), np.arange(0.3, 1.3, 0.1))
    plane = np.column_stack([np.full(y.size, 3.0), y.ravel(), z.ravel()])  # a design surface at x = 3
    normals = np.tile([-1.0, 0.0, 0.0], (len(plane), 1))
    sensor = np.array([[0.0, 0.0, 0.8]])
    u = (plane - sensor) / np.linalg.norm(plane - sensor, axis=1, keepdims=True)
    hit = np.zeros(len(plane), np.int64)
    def seen(ends):
        return seen_through(plane, normals, sensor, ends, hit, radius=0.05, margin=0.1)
    d3 = np.linalg.norm(plane - sensor, axis=1, keepdims=True)
    assert seen(sensor + u * (d3 * 5 / 3)).all()  # went on to a wall at x = 5: nothing at x = 3
    assert not seen(plane + u * 0.01).any()  # ended on the plane (within range noise): it is there
    assert not seen(sensor + u * (d3 * 2 / 3)).any()  # ended in front: occluded, no evidence
    grazing = plane + np.array([0.02, 0.3, 0.0])  # ends only 2 cm behind the plane (less than the margin)
    assert not seen(grazing).any()
    assert not seen_through(plane, normals, sensor, sensor + u * 5, np.full(len(plane), -1)).any()  # origin unknown
    with pytest.raises(ParameterError):
        seen_through(plane, normals, sensor, plane, np.zeros(3, np.int64))


def test_point_frames_from_an_index_field_or_timestamps(tmp_path):
    assert np.array_equal(point_frames({"scan": np.array([0, 2, 1], np.int32)}, 3), [0, 2, 1])
    assert point_frames({"scan": np.array([0, 5], np.int32)}, 3) is None  # indexes no row of this trajectory
    times = np.array([0.0, 0.5, 1.0])
    got = point_frames({"timestamp": np.array([0.05, 0.55, 1.09, -1.0])}, 3, times)
    assert np.array_equal(got, [0, 1, 2, -1])
    assert point_frames({"timestamp": np.array([0.1])}, 3) is None  # no times, no match
    np.savez(tmp_path / "scan.poses.npz", t=times, true=np.zeros((3, 3)))
    assert np.array_equal(trajectory_times(tmp_path / "scan.poses.npz"), times)
    assert trajectory_times(tmp_path / "x.csv") is None
