"""Track geometry and the catenary scene generator: parameters, determinism, geometry vs. truth."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from lidarinspect.core.errors import ParameterError
from lidarinspect.sim.catenary import PARAM_SPECS, CatenaryParams, generate_catenary
from lidarinspect.sim.track import Track

CONTACT, DROPPER, STEADY, REGISTRATION, MESSENGER, POLE, CANTILEVER, INSULATOR = range(8)


# -- track --------------------------------------------------------------------------------
@pytest.mark.parametrize("direction", [1, -1])
def test_track_frame_and_projection(direction: int) -> None:
    track = Track(600.0, 1200.0, curve_start=100.0, curve_length=300.0, direction=direction)
    s = np.linspace(-20.0, 620.0, 2000)
    p, t, n = track.frame(s)
    assert p.shape == t.shape == n.shape == (2000, 3)
    assert np.allclose(np.linalg.norm(t, axis=1), 1) and np.allclose(np.linalg.norm(n, axis=1), 1)
    assert np.allclose(n, np.cross([0.0, 1.0, 0.0], t))  # left normal = up x tangent
    assert np.allclose(p[:, 1], 0) and np.allclose(t[:, 1], 0)
    numeric = (track.position(s + 1e-4) - track.position(s - 1e-4)) / 2e-4
    assert np.allclose(numeric, t, atol=1e-6)
    # the curve bends towards the side of ``direction``; curvature 1/R inside it only
    assert np.sign(track.position(400.0)[0]) == direction
    assert track.curvature(250.0) == pytest.approx(direction / 1200.0) and track.curvature(50.0) == 0.0
    rng = np.random.default_rng(0)
    lat, h = rng.uniform(-4, 4, s.size), rng.uniform(0, 9, s.size)
    s2, lat2, h2 = track.project(track.to_world(s, lat, h))
    assert np.allclose(s2, s, atol=1e-9) and np.allclose(lat2, lat, atol=1e-9) and np.allclose(h2, h)


def test_straight_track_and_bad_tracks() -> None:
    track = Track(100.0)
    assert track.is_straight and track.to_dict()["radius"] is None
    assert np.allclose(track.position([0.0, 50.0]), [[0, 0, 0], [0, 0, 50]])
    assert np.allclose(track.left_normal(3.0), [1, 0, 0]) and np.allclose(track.tangent(3.0), [0, 0, 1])
    for bad in ({"length": 0}, {"length": 100, "radius": 500.0}, {"length": 100, "radius": float("nan")}):
        with pytest.raises(ParameterError):
            Track(**bad)
    with pytest.raises(ParameterError, match="90 degrees"):
        Track(5000.0, 1000.0, curve_start=0.0, curve_length=4000.0)
    drawn = Track(500.0, 2000.0, seed=3)
    assert drawn.to_dict() == Track(500.0, 2000.0, seed=3).to_dict()
    assert 50 <= drawn.curve_start <= 200 and 150 <= drawn.curve_length <= 300


# -- parameters ---------------------------------------------------------------------------
def test_params_ranges_and_draws() -> None:
    with pytest.raises(ParameterError, match="span_m"):
        CatenaryParams(span_m=80.0)
    with pytest.raises(ParameterError, match="mast_side"):
        CatenaryParams(mast_side="middle")
    with pytest.raises(ParameterError):
        CatenaryParams(insulator_sheds=6.5)
    with pytest.raises(ParameterError, match="unknown"):
        CatenaryParams.from_dict({"spam": 1})
    free = CatenaryParams().resolve(np.random.default_rng(1))
    fixed = CatenaryParams(contact_height_m=5.3).resolve(np.random.default_rng(1))
    assert fixed["contact_height_m"] == 5.3
    assert {k: v for k, v in free.items() if k != "contact_height_m"} == {
        k: v for k, v in fixed.items() if k != "contact_height_m"
    }
    assert set(free) == set(PARAM_SPECS)
    for name, value in free.items():
        spec = PARAM_SPECS[name]
        if spec.kind == "choice":
            assert value in spec.draw_from
        else:
            assert spec.lo <= value <= spec.hi
    assert (
        free["curve_probability"] == 0 and free["overbridge_probability"] == 0 and free["trees_per_100m"] == 0
    )


def test_bad_generator_arguments() -> None:
    for length, seed in ((5.0, 0), (float("inf"), 0), ("100", 0), (100.0, -1), (100.0, 1.5)):
        with pytest.raises(ParameterError):
            generate_catenary(length, seed)
    with pytest.raises(ParameterError):
        generate_catenary(100.0, 0, params={"span_m": 50})


# -- scenes -------------------------------------------------------------------------------
def test_same_seed_same_scene_other_seed_other_scene() -> None:
    a, b, c = generate_catenary(150.0, 5), generate_catenary(150.0, 5), generate_catenary(150.0, 6)
    for key in ("vertices", "faces", "label", "element"):
        assert np.array_equal(getattr(a.mesh, key), getattr(b.mesh, key))
    assert a.params == b.params and a.to_dict() == b.to_dict()
    assert a.params != c.params
    assert len(a.mesh.vertices) != len(c.mesh.vertices) or not np.array_equal(
        a.mesh.vertices, c.mesh.vertices
    )


def test_a_tension_section_starting_at_the_last_support_is_not_a_one_point_wire() -> None:
    # seed 1009 changes tension section at the last mast of a 500 m line: that section has
    # no span, so it must not become a wire (it used to raise "tube path must be (k>=2, 3)")
    scene = generate_catenary(500.0, 1009)
    contact = scene.mesh.vertices[scene.mesh.faces[scene.mesh.label == CONTACT].ravel()]
    assert len(contact) > 0 and np.ptp(contact[:, 2]) > 450.0


def test_one_km_scene_is_moderate_and_complete() -> None:
    scene = generate_catenary(1000.0, 2)
    assert 30_000 < len(scene.mesh) < 300_000
    assert set(np.unique(scene.mesh.label)) == set(range(8))  # no clutter by default
    # every element id is one object of one class, with a name
    el, first = np.unique(scene.mesh.element, return_index=True)
    assert np.array_equal(el, np.arange(len(el)))
    for e in el[::7]:
        assert np.unique(scene.mesh.label[scene.mesh.element == e]).size == 1
    assert set(scene.names) == set(el.tolist())
    json.dumps(scene.to_dict())  # JSON-able truth


def wire_axis(scene, label: int) -> np.ndarray:
    """Axis points (k, 3) of every tube of a wire class (8 vertices per ring, no caps), sorted by z."""
    pts = []
    for e in np.unique(scene.mesh.element[scene.mesh.label == label]):
        sub = scene.mesh.select(scene.mesh.element == e)
        pts.append(sub.vertices.reshape(-1, 8, 3).mean(axis=1))
    axis = np.concatenate(pts)
    return axis[np.argsort(axis[:, 2])]


@pytest.mark.parametrize("seed", [0, 3])
def test_geometry_obeys_parameters(seed: int) -> None:
    scene = generate_catenary(400.0, seed)
    p = scene.params
    tab = scene.support_table()
    spans = np.diff(tab["chainage"])
    assert np.all((spans >= 45 - 1e-9) & (spans <= 65 + 1e-9))
    assert np.all(np.abs(spans - p["span_m"]) <= p["span_jitter_m"] + 1e-9)
    assert tab["chainage"][0] < 0 < tab["chainage"][1] == pytest.approx(p["first_support_m"])
    assert tab["chainage"][-1] > 400.0
    assert np.allclose(np.abs(tab["mast_lateral"]), p["mast_offset_m"])
    assert np.all(np.abs(tab["contact_height"] - p["contact_height_m"]) <= p["contact_height_tol_m"] + 1e-12)
    assert np.all(np.abs(np.abs(tab["stagger"]) - p["stagger_m"]) <= p["stagger_tol_m"] + 1e-12)
    assert np.all(np.sign(tab["stagger"][1:]) == -np.sign(tab["stagger"][:-1]))  # alternating on a straight
    r_c, r_m = p["contact_diameter_m"] / 2, p["messenger_diameter_m"] / 2
    assert np.allclose(tab["messenger_height"] - tab["contact_height"], p["system_height_m"] + r_c - r_m)
    # the meshes sit where the truth says: contact-wire underside and stagger at each support
    contact = scene.mesh.select(scene.mesh.label == CONTACT).vertices
    for s, h, st in zip(tab["chainage"], tab["contact_height"], tab["stagger"], strict=True):
        ring = contact[np.abs(contact[:, 2] - s) < 0.01]  # the ring of the sample at the support
        assert ring.size and h <= ring[:, 1].min() <= h + r_c * (1 - math.cos(math.pi / 8)) + 1e-9
        assert ring[:, 0].mean() == pytest.approx(st, abs=1e-9)
    # mast heights and pole positions
    poles = scene.mesh.select(scene.mesh.label == POLE)
    assert poles.bounds[1, 1] == pytest.approx(p["mast_height_m"])
    assert np.allclose(tab["mast_xyz"][:, 0], tab["mast_lateral"]) and np.allclose(
        tab["mast_xyz"][:, 2], tab["chainage"]
    )


def test_messenger_sags_as_a_catenary_and_droppers_follow_the_wires() -> None:
    scene = generate_catenary(300.0, 8)
    p = scene.params
    r_c, r_m = p["contact_diameter_m"] / 2, p["messenger_diameter_m"] / 2
    contact, messenger = wire_axis(scene, CONTACT), wire_axis(scene, MESSENGER)
    d = scene.droppers
    c_at = np.interp(d["chainage"], contact[:, 2], contact[:, 1])
    m_at = np.interp(d["chainage"], messenger[:, 2], messenger[:, 1])
    assert np.allclose(d["bottom"], c_at + r_c, atol=2e-4)  # linear interpolation between 0.5 m samples
    assert np.allclose(d["top"], m_at - r_m, atol=2e-4)
    assert np.allclose(d["length"], d["top"] - d["bottom"])
    assert d["length"].min() >= p["min_dropper_m"] - 1e-9
    assert d["length"].max() <= p["system_height_m"] + 1e-9
    # dropper meshes span exactly the truth
    for j in range(0, len(d["element"]), 5):
        sub = scene.mesh.select(scene.mesh.element == d["element"][j])
        assert np.all(sub.label == DROPPER)
        assert sub.bounds[0, 1] == pytest.approx(d["bottom"][j], abs=1e-9)
        assert sub.bounds[1, 1] == pytest.approx(d["top"][j], abs=1e-9)
    # dropper spacing and the first dropper's distance from the support
    chain = scene.support_table()["chainage"]
    for k, span in enumerate(scene.spans):
        u = d["chainage"][d["span"] == k] - chain[k]
        assert u[0] == pytest.approx(
            min(p["first_dropper_m"], span["length"] / 3), abs=1e-3
        )  # along the chord
        gaps = np.diff(u)
        assert np.all(gaps >= 0.5 * p["dropper_spacing_m"]) and np.all(gaps <= 1.5 * p["dropper_spacing_m"])
        # mid-span sag of the messenger is a (cosh(L / 2a) - 1) for the span's catenary parameter
        a, length = span["catenary_parameter"], span["length"]
        assert a >= min(p["messenger_tension_n"] / p["line_weight_npm"], a)
        assert span["messenger_sag"] == pytest.approx(a * (math.cosh(length / (2 * a)) - 1), abs=0.01)
        assert span["messenger_sag"] > 0.2


def test_mast_sides_and_cantilever_parts() -> None:
    both = generate_catenary(200.0, 1, CatenaryParams(mast_side="both"))
    assert len(both.bare_masts) == len(both.supports)
    for sup, bare in zip(both.supports, both.bare_masts, strict=True):
        assert bare["side"] == -sup.side
        assert np.all(both.mesh.label[both.mesh.element == bare["element"]] == POLE)
    alt = generate_catenary(200.0, 1, CatenaryParams(mast_side="alternate")).support_table()
    assert np.all(alt["side"][1:] == -alt["side"][:-1])
    left = generate_catenary(200.0, 1, CatenaryParams(mast_side="left", mast_profile="round"))
    assert all(s.side == 1 for s in left.supports)
    for sup in left.supports:
        el = sup.elements
        labels = {
            n: np.unique(left.mesh.label[left.mesh.element == el[n]]).tolist()
            for n in ("pole", "cantilever", "registration_arm", "steady_arm")
        }
        assert labels == {
            "pole": [POLE],
            "cantilever": [CANTILEVER],
            "registration_arm": [REGISTRATION],
            "steady_arm": [STEADY],
        }
        for ins in el["insulators"]:
            assert np.all(left.mesh.label[left.mesh.element == ins] == INSULATOR)
        # the steady arm's clamp holds the contact wire: its lowest point is at the wire
        arm = left.mesh.select(left.mesh.element == el["steady_arm"]).bounds
        assert abs(arm[0, 1] - sup.contact_height) < 0.03 and arm[0, 0] <= sup.stagger + 0.03


def test_curved_track_scene() -> None:
    scene = generate_catenary(300.0, 4, CatenaryParams(curve_probability=1.0, curve_radius_m=1500.0))
    track = scene.track
    assert not track.is_straight and track.radius == 1500.0
    tab = scene.support_table()
    s, lat, _ = track.project(tab["mast_xyz"])
    assert np.allclose(s, tab["chainage"]) and np.allclose(np.abs(lat), scene.params["mast_offset_m"])
    inside = (tab["chainage"] >= track.curve_start) & (tab["chainage"] <= track.curve_end)
    assert inside.any()
    assert np.all(np.sign(tab["stagger"][inside]) == -track.direction)  # pulled to the outside of the curve
    # wires run as straight chords in plan: between supports they stay within stagger + sagitta
    p = scene.params
    longest = max(sp["length"] for sp in scene.spans)
    bound = p["stagger_m"] + p["stagger_tol_m"] + longest**2 / (8 * track.radius) + 0.01
    assert np.all(np.abs(scene.droppers["lateral"]) < bound)
    on_curve = (scene.droppers["chainage"] > track.curve_start + 65) & (
        scene.droppers["chainage"] < track.curve_end - 65
    )
    if on_curve.any():  # mid-span chords lie inside the curve
        assert np.any(np.sign(scene.droppers["lateral"][on_curve]) == track.direction)


def test_clutter_is_optional_and_labelled_255() -> None:
    plain = generate_catenary(200.0, 9)
    assert not np.any(plain.mesh.label == 255) and plain.clutter == []
    busy = generate_catenary(200.0, 9, CatenaryParams(overbridge_probability=1.0, trees_per_100m=4.0))
    kinds = [c["kind"] for c in busy.clutter]
    assert kinds.count("overbridge") == 1 and kinds.count("tree") >= 1
    assert np.any(busy.mesh.label == 255)
    bridge = next(c for c in busy.clutter if c["kind"] == "overbridge")
    assert bridge["soffit"] > max(s.messenger_height for s in busy.supports)
    # clutter draws do not move the catenary
    assert busy.support_table()["chainage"].tolist() == plain.support_table()["chainage"].tolist()
    assert np.array_equal(busy.droppers["length"], plain.droppers["length"])
