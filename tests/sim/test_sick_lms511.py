"""SICK LMS511 model: scan configs, geometry of eq. 7, noise, range limits, footprint, mixed pixels, odometry."""

from __future__ import annotations

import numpy as np
import pytest

from lidarinspect.core.errors import ParameterError
from lidarinspect.io.frames import frames_to_cloud
from lidarinspect.sim.mesh import LabelledMesh
from lidarinspect.sim.primitives import box, tube
from lidarinspect.sim.sick_lms511 import VALID_SCAN_CONFIGS, OdometryNoise, SickLMS511
from lidarinspect.sim.track import Track

QUIET = {"systematic": False, "statistical": False, "scan_skew": False, "intensity_noise": 0.0}


def ceiling(height: float, label: int = 6, element: int = 0, x=(-60.0, 60.0)) -> LabelledMesh:
    """A flat slab whose underside is ``height`` above the rails, over the whole test track."""
    return box([x[0], height, -5.0], [x[1], height + 0.1, 30.0], label, element)


def expected_ceiling_range(sensor: SickLMS511, height: float) -> np.ndarray:
    return (height - sensor.mount_height) / np.sin(sensor.angles)


# -- configuration ------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("hz", "res", "beams"),
    [(25, 0.1667, 541), (50, 0.3333, 271), (100, 0.6667, 136), (35, 0.25, 361), (75, 0.5, 181)],
)
def test_valid_configurations(hz: float, res: float, beams: int) -> None:
    s = SickLMS511(angular_resolution_deg=res, scan_hz=hz)
    assert s.n_beams == beams
    assert s.angles_deg[0] == pytest.approx(45.0) and s.angles_deg[-1] == pytest.approx(135.0)
    assert np.allclose(np.diff(s.angles_deg), {0.1667: 1 / 6, 0.3333: 1 / 3, 0.6667: 2 / 3}.get(res, res))


@pytest.mark.parametrize(
    ("hz", "res"), [(50, 0.1667), (100, 0.3333), (75, 0.25), (100, 0.5), (30, 0.5), (25, 0.2), (25, 0.1)]
)
def test_impossible_configurations_raise(hz: float, res: float) -> None:
    with pytest.raises(ParameterError, match="LMS511"):
        SickLMS511(angular_resolution_deg=res, scan_hz=hz)


def test_config_table_and_other_bad_options() -> None:
    assert (25.0, 0.1667) in VALID_SCAN_CONFIGS and (50.0, 0.3333) in VALID_SCAN_CONFIGS
    assert (50.0, 0.1667) not in VALID_SCAN_CONFIGS
    for kwargs in (
        {"fov_deg": 200},
        {"fov_deg": 0},
        {"max_range": 100},
        {"max_range": 0},
        {"mount_height": -1},
    ):
        with pytest.raises(ParameterError):
            SickLMS511(**kwargs)
    s = SickLMS511()
    mesh = ceiling(5.0)
    for bad in (
        {"speed_mps": 0},
        {"speed_mps": -1},
        {"seed": -3},
        {"odometry_noise": -1},
        {"odometry_noise": "x"},
    ):
        args = {"speed_mps": 1.0, "seed": 0, **bad}
        with pytest.raises(ParameterError):
            s.scan(mesh, Track(5.0), args["speed_mps"], args["seed"], args.get("odometry_noise"))
    with pytest.raises(ParameterError):
        s.scan("not a mesh", Track(5.0), 1.0, 0)


def test_datasheet_error_model() -> None:
    assert SickLMS511.systematic_error(3.0) == pytest.approx(0.025)
    assert SickLMS511.systematic_error(15.0) == pytest.approx(0.035)
    assert SickLMS511.statistical_sigma(3.0) == pytest.approx(0.007)
    assert SickLMS511.statistical_sigma(15.0) == pytest.approx(0.009)
    assert SickLMS511.beam_diameter(30.0) == pytest.approx(0.013 + 0.0046 * 30)  # ~150 mm at 30 m (HR)


# -- geometry -----------------------------------------------------------------------------
def test_ranges_and_eq7_on_a_ceiling_without_noise() -> None:
    s = SickLMS511(**QUIET)
    frames = s.scan(ceiling(5.0), Track(10.0), 1.0, seed=0, odometry_noise=0, end=2.0)
    assert frames.n_frames == 51 and frames.n_beams == 541 and frames.schema == "catenary"
    want = expected_ceiling_range(s, 5.0)
    assert np.all(np.isfinite(frames.ranges))
    assert np.abs(frames.ranges - want[None, :]).max() <= 0.0012  # 1 mm output steps + footprint mixing
    cloud = frames_to_cloud(frames)
    x, y, z = cloud.points.T
    assert np.abs(y - 4.2).max() < 0.002
    assert np.abs(x + 4.2 / np.tan(cloud.fields["angle"])).max() < 0.002
    assert np.allclose(np.unique(z), np.arange(51) * 0.04)
    assert np.all(cloud.fields["label"] == 6) and np.all(cloud.fields["element_id"] == 0)
    assert np.allclose(frames.timestamp, np.arange(51) / 25.0)


def test_range_noise_follows_the_datasheet() -> None:
    s = SickLMS511(scan_skew=False)
    frames = s.scan(ceiling(5.0), Track(20.0), 1.0, seed=4, odometry_noise=0, end=10.0)
    resid = frames.ranges - expected_ceiling_range(s, 5.0)[None, :]
    bias = resid.mean(axis=0)  # per-beam systematic part
    spread = resid.std(axis=0)  # statistical part
    assert np.abs(bias).max() <= 0.0255 + 3 * 0.007 / np.sqrt(frames.n_frames)
    assert np.abs(bias).max() > 0.015  # a real bias, not zero
    assert 0.0055 < np.median(spread) < 0.0085  # 7 mm 1σ at 4-6 m (HR)
    again = s.scan(ceiling(5.0), Track(20.0), 1.0, seed=4, odometry_noise=0, end=10.0)
    assert np.array_equal(frames.ranges, again.ranges, equal_nan=True)
    other = s.scan(ceiling(5.0), Track(20.0), 1.0, seed=5, odometry_noise=0, end=10.0)
    assert not np.array_equal(frames.ranges, other.ranges, equal_nan=True)


def test_no_return_beyond_max_range_or_into_the_sky() -> None:
    s = SickLMS511(max_range=35.0, **QUIET)
    frames = s.scan(ceiling(30.0), Track(5.0), 1.0, seed=0, odometry_noise=0, end=1.0)
    want = expected_ceiling_range(s, 30.0)  # 29.2 m straight up .. 41.3 m at 45°
    got = np.isfinite(frames.ranges)
    assert np.nanmax(frames.ranges) <= 35.0
    assert np.all(got[:, want < 34.9]) and not np.any(got[:, want > 35.1])
    assert np.all(frames.label[~got] == 255) and np.all(frames.element_id[~got] == -1)
    sky = s.scan(LabelledMesh.empty(), Track(5.0), 1.0, seed=0, end=1.0)
    assert np.all(np.isnan(sky.ranges)) and np.all(sky.label == 255) and np.all(sky.element_id == -1)


def test_weak_far_targets_are_not_detected() -> None:
    s = SickLMS511(range_at_10pct_m=20.0, **QUIET)  # a dark 30 m ceiling is beyond reach
    frames = s.scan(ceiling(30.0, label=7), Track(5.0), 1.0, seed=0, end=1.0)
    assert not np.isfinite(frames.ranges).any()


def test_intensity_falls_with_incidence_angle() -> None:
    s = SickLMS511(**QUIET)
    frames = s.scan(ceiling(5.0), Track(5.0), 1.0, seed=0, odometry_noise=0, end=1.0)
    mid = frames.intensity[:, s.n_beams // 2].mean()
    edge = frames.intensity[:, 0].mean()
    assert mid == pytest.approx(255 * 0.5, rel=0.02)  # remission 0.5 (aluminium), normal incidence
    assert edge / mid == pytest.approx(np.cos(np.radians(45)), rel=0.03)


def test_curved_track_scan_plane_is_perpendicular_to_the_track() -> None:
    track = Track(100.0, radius=1000.0, curve_start=20.0, curve_length=60.0)
    s_line = np.arange(-2.0, 102.0, 0.5)
    wire = tube(track.to_world(s_line, 0.2, 5.3), 0.006, 0, 1)
    s = SickLMS511(**QUIET)
    cloud = frames_to_cloud(s.scan(wire, track, 2.0, seed=0, odometry_noise=0))
    x, y, z = cloud.points.T
    assert len(cloud) > 2000
    assert np.abs(np.median(x) - 0.2) < 0.005 and np.abs(x - 0.2).max() < 0.03  # straightened
    assert np.abs(y + s.mount_height - 5.3 + 0.006).max() < 0.01


# -- footprint and mixed pixels -----------------------------------------------------------
@pytest.mark.parametrize("dz", [0.01, 0.015, 0.025, 0.03])
def test_footprint_sees_a_thin_rod_between_scan_planes(dz: float) -> None:
    # scan planes every 40 mm at 0, 0.04, ...: a 5 mm rod across the track lies 10-15 mm from the
    # nearest one, inside the footprint (radius 17 mm at 4.7 m, plus the rod's 2.5 mm) but far from
    # the beam centre, which misses it
    z0 = 1.0 + dz
    rod = tube(np.array([[-1.0, 5.5, z0], [1.0, 5.5, z0]]), 0.0025, 1, 3, sections=6)
    track = Track(3.0)
    seen = SickLMS511(**QUIET).scan(rod, track, 1.0, seed=0, odometry_noise=0)
    assert np.count_nonzero(seen.label == 1) >= 50
    assert set(np.unique(seen.element_id[seen.label == 1])) == {3}
    ideal = SickLMS511(footprint=False, **QUIET).scan(rod, track, 1.0, seed=0, odometry_noise=0)
    assert np.count_nonzero(ideal.label == 1) == 0  # a single ideal ray per beam misses it


def test_droppers_near_the_vertical_are_seen_at_grazing_incidence() -> None:
    # a dropper 0.3 m off the centreline is almost parallel to the beams (3-4°); across the
    # 40 mm frame pitch it is seen in the frame(s) whose footprint centre is close enough
    hits = 0
    for dz in (0.0, 0.005, 0.01, 0.035):
        z0 = 1.0 + dz
        dropper = tube(np.array([[0.3, 5.0, z0], [0.3, 6.2, z0]]), 0.0025, 1, 3, sections=6)
        frames = SickLMS511(**QUIET).scan(dropper, Track(3.0), 1.0, seed=0, odometry_noise=0)
        hits += np.count_nonzero(frames.label == 1) > 0
        ranges = frames.ranges[frames.label == 1]
        assert np.all((ranges > 4.2) & (ranges < 5.45))
    assert hits == 4


@pytest.mark.parametrize("mixed", [True, False])
def test_mixed_pixels_at_an_edge(mixed: bool) -> None:
    near = box([-20.0, 5.0, -5.0], [1.0, 5.1, 30.0], 5, 0)  # y = 5.0 left of x = 1
    far = box([1.0, 5.3, -5.0], [20.0, 5.4, 30.0], 6, 1)  # y = 5.3 right of it
    s = SickLMS511(mixed_pixels=mixed, **QUIET)
    cloud = frames_to_cloud(
        s.scan(LabelledMesh.merge([near, far]), Track(3.0), 1.0, seed=0, odometry_noise=0)
    )
    h = cloud.points[:, 1] + s.mount_height
    between = (h > 5.005) & (h < 5.295)
    if mixed:
        assert between.any()
        assert np.all(cloud.fields["label"][between] == 5)  # label of the nearer surface
    else:
        assert not between.any()


# -- odometry -----------------------------------------------------------------------------
def test_odometry_exact_and_noisy() -> None:
    s = SickLMS511(**QUIET)
    mesh = ceiling(5.0)
    exact = s.scan(mesh, Track(60.0), 2.0, seed=1, odometry_noise=0)
    true = np.arange(exact.n_frames) * 2.0 / 25.0
    assert np.array_equal(exact.distance, true)
    noisy = s.scan(mesh, Track(60.0), 2.0, seed=1)
    assert not np.array_equal(noisy.distance, true)
    assert np.abs(noisy.distance - true).max() < 0.01 * 60 + 0.05
    assert np.all(np.diff(noisy.distance) > 0) and noisy.distance[0] == 0.0
    scaled = s.scan(
        mesh, Track(60.0), 2.0, seed=1, odometry_noise=OdometryNoise(scale_sigma=0.01, walk_sigma=0.0)
    )
    ratio = scaled.distance[1:] / true[1:]
    assert np.allclose(ratio, ratio[0]) and ratio[0] != 1.0
    assert OdometryNoise.coerce(2.0) == OdometryNoise(0.002, 0.002)


def test_returns_per_frame_bounded_by_beams() -> None:
    s = SickLMS511(angular_resolution_deg=0.5, scan_hz=50)
    frames = s.scan(ceiling(5.0), Track(5.0), 1.0, seed=2)
    assert frames.n_beams == 181
    assert np.isfinite(frames.ranges).sum(axis=1).max() <= 181


@pytest.mark.parametrize("mixed", [True, False])
def test_label_share_is_the_labelled_elements_part_of_the_echo(mixed: bool) -> None:
    from types import SimpleNamespace

    from lidarinspect.sim import _lms511_beams as beams

    sensor = SickLMS511(mixed_pixels=mixed, **QUIET)
    mesh = SimpleNamespace(label=np.array([4, 0]), element=np.array([7, 9]))  # two faces, two elements
    w = np.array([0.2, 0.4, 0.4])
    dist = np.array([[5.0, 5.1, 5.1], [np.inf, np.inf, np.inf], [6.0, 6.0, 6.0]])
    face = np.array([[0, 1, 1], [-1, -1, -1], [1, 1, 1]])
    up = np.array([0.0, 1.0, 0.0])
    normals = np.array([-up, -up])
    beam_dir = np.tile(up, (3, 1))
    share = beams.label_share(sensor, dist, face, normals, beam_dir, w, mesh)
    _, label, element, _ = beams.combine(sensor, dist, face, normals, beam_dir, w, mesh)
    assert label[0] == 4 and element[0] == 7  # the nearest surface names the point
    e_near = 0.2 * beams.REMISSION[4] / 5.0**2
    e_far = 0.8 * beams.REMISSION[0] / 5.1**2
    assert share[0] == pytest.approx(e_near / (e_near + e_far) if mixed else 1.0)
    if mixed:
        assert share[0] < 0.5  # most of that beam's energy came from element 9
    assert np.isnan(share[1]) and label[1] == 255
    assert share[2] == pytest.approx(1.0)


def test_dominant_label_rule_names_the_element_that_gave_most_of_the_echo() -> None:
    from types import SimpleNamespace

    from lidarinspect.sim import _lms511_beams as beams

    mesh = SimpleNamespace(label=np.array([4, 0, 1]), element=np.array([7, 9, 3]))
    w = np.array([0.2, 0.4, 0.4])
    # beam 0: weak near element 7, strong element 9 behind; beam 1: element 3 in front with 0.6 of
    # the weight, element 9 behind; beam 2: one range, element 9 with more weight than element 7;
    # beam 3: element 9 alone
    dist = np.array([[5.0, 5.1, 5.1], [5.0, 5.0, 5.2], [5.0, 5.0, 5.0], [6.0, 6.0, 6.0]])
    face = np.array([[0, 1, 1], [2, 2, 1], [1, 1, 0], [1, 1, 1]])
    up = np.array([0.0, 1.0, 0.0])
    normals = np.array([-up, -up, -up])
    beam_dir = np.tile(up, (4, 1))
    nearest = SickLMS511(**QUIET)
    dominant = SickLMS511(label_rule="dominant", **QUIET)
    args = (dist, face, normals, beam_dir, w, mesh)
    r_n, lab_n, el_n, i_n = beams.combine(nearest, *args)
    r_d, lab_d, el_d, i_d = beams.combine(dominant, *args)
    assert list(el_n) == [7, 3, 9, 9] and list(lab_n) == [4, 1, 0, 0]
    assert list(el_d) == [9, 3, 9, 9] and list(lab_d) == [0, 1, 0, 0]
    np.testing.assert_array_equal(r_n, r_d)  # the rule moves labels, never points or intensities
    np.testing.assert_array_equal(i_n, i_d)
    share = beams.label_share(dominant, *args)
    assert share[0] > 0.5 and share[1] > 0.5 and share[3] == pytest.approx(1.0)
    # a tie: element 7 at 5.1 m with a weight that makes up for 1/r² against element 3 at 5 m (equal
    # remission): the nearer element wins, though element 7's sub-ray comes first
    tie_w = np.array([0.5 * 5.1**2 / 5.0**2, 0.5])
    tie = beams.combine(dominant, np.array([[5.1, 5.0]]), np.array([[0, 2]]), normals, beam_dir[:1], tie_w, mesh)
    assert tie[2][0] == 3
    unequal = beams.combine(dominant, np.array([[5.1, 5.0]]), np.array([[0, 2]]), normals, beam_dir[:1],
                            tie_w * [1.01, 1.0], mesh)
    assert unequal[2][0] == 7  # 1 % more weight: element 7 gave more


def test_label_rule_is_checked_and_recorded() -> None:
    with pytest.raises(ParameterError, match="label_rule"):
        SickLMS511(label_rule="majority")
    assert SickLMS511(label_rule="dominant").to_dict()["label_rule"] == "dominant"
    assert SickLMS511().to_dict()["label_rule"] == "nearest"


def test_remission_spread_scales_each_elements_intensity_by_its_own_factor() -> None:
    # four ceiling strips (one element each, all aluminium class 6) across the track, 20 cm apart
    strips = LabelledMesh.merge([ceiling(5.0, element=e, x=(-4.0 + 2 * e + 0.1, -2.0 + 2 * e - 0.1)) for e in range(4)])
    plain = SickLMS511(**QUIET).scan(strips, Track(5.0), 1.0, seed=3, odometry_noise=0, end=1.0)
    spread = SickLMS511(**QUIET, remission_spread=0.5).scan(strips, Track(5.0), 1.0, seed=3, odometry_noise=0, end=1.0)
    again = SickLMS511(**QUIET, remission_spread=0.5).scan(strips, Track(5.0), 1.0, seed=3, odometry_noise=0, end=1.0)
    np.testing.assert_array_equal(spread.intensity, again.intensity)  # one seed, one draw per element
    both = np.isfinite(plain.ranges) & np.isfinite(spread.ranges) & (plain.element_id == spread.element_id)
    np.testing.assert_allclose(spread.ranges[both], plain.ranges[both], atol=1e-9)  # geometry unchanged
    ratio = spread.intensity[both] / plain.intensity[both]
    el = spread.element_id[both]
    factors = np.array([np.median(ratio[el == e]) for e in range(4)])
    for e in range(4):  # one factor per element ...
        np.testing.assert_allclose(ratio[el == e], factors[e], rtol=1e-4)
    assert np.log(factors).std() > 0.1 and factors.max() / factors.min() > 1.3  # ... and they differ
    other = SickLMS511(**QUIET, remission_spread=0.5).scan(strips, Track(5.0), 1.0, seed=4, odometry_noise=0, end=1.0)
    assert not np.allclose(other.intensity[both], spread.intensity[both])  # another survey, other draws
    default = SickLMS511(**QUIET, remission_spread=0.0).scan(strips, Track(5.0), 1.0, seed=3, odometry_noise=0, end=1.0)
    np.testing.assert_array_equal(default.intensity, plain.intensity)  # σ = 0 is the class table
    assert SickLMS511(remission_spread=0.3).to_dict()["remission_spread"] == 0.3
    for bad in (-0.1, 2.5):
        with pytest.raises(ParameterError, match="remission_spread"):
            SickLMS511(remission_spread=bad)
