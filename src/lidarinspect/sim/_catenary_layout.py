"""Layout of the catenary generator: track choice, support positions and truth, wires, droppers, clutter.

Used by :mod:`lidarinspect.sim.catenary` (which documents the model); meshes come from
:mod:`._catenary_parts`. Functions take the resolved parameter dict ``p`` and a random
generator of their own stream.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from . import _catenary_parts as parts
from ._catenary_params import PARAM_SPECS
from .mesh import LabelledMesh
from .track import Track

__all__ = ["make_track", "layout_supports", "build_wires", "build_clutter"]


def make_track(length: float, p: dict[str, Any], rng: np.random.Generator) -> Track:
    curved = rng.uniform() < p["curve_probability"]
    track_seed = int(rng.integers(2**31))
    if not curved:
        return Track(length)
    return Track(length, p["curve_radius_m"], seed=track_seed)


def layout_supports(
    length: float, track: Track, p: dict[str, Any], rng: np.random.Generator
) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    lo, hi = PARAM_SPECS["span_m"].lo, PARAM_SPECS["span_m"].hi
    n_max = int(math.ceil((length + 2 * hi) / lo)) + 3
    spans = np.clip(p["span_m"] + rng.uniform(-1, 1, n_max) * p["span_jitter_m"], lo, hi)
    # support 0 lies one span before the first support inside the survey; span k joins k and k + 1
    chain = p["first_support_m"] - spans[0] + np.concatenate([[0.0], np.cumsum(spans[:-1])])
    n = int(np.searchsorted(chain, length, side="right")) + 1  # one support beyond the end
    chain = chain[:n]
    h_dev = rng.uniform(-1, 1, n_max)[:n] * p["contact_height_tol_m"]
    st_dev = rng.uniform(-1, 1, n_max)[:n] * p["stagger_tol_m"]
    first_sign = 1 if rng.uniform() < 0.5 else -1
    first_side = 1 if rng.uniform() < 0.5 else -1
    section_offset = rng.uniform(0, p["tension_length_m"])
    mode = p["mast_side"]
    idx = np.arange(n)
    alt = np.where(idx % 2 == 0, first_side, -first_side)
    side = {"left": np.ones(n, int), "right": -np.ones(n, int)}.get(mode, alt)
    sign = np.where(idx % 2 == 0, first_sign, -first_sign)
    outside = -track.direction if not track.is_straight else 0
    in_curve = (chain >= track.curve_start) & (chain <= track.curve_end) & (outside != 0)
    sign = np.where(in_curve, outside, sign)
    stagger = sign * p["stagger_m"] + st_dev
    r_c, r_m = p["contact_diameter_m"] / 2, p["messenger_diameter_m"] / 2
    h_c = p["contact_height_m"] + h_dev
    y_cw = h_c + r_c
    y_m = y_cw + p["system_height_m"]
    section = np.floor((chain - chain[0] + section_offset) / p["tension_length_m"]).astype(int)
    section -= section[0]
    supports: list[dict[str, Any]] = []
    extra: list[dict[str, Any]] = []
    for k in range(n):
        mast_lat = float(side[k] * p["mast_offset_m"])
        mast = track.to_world(chain[k], mast_lat, 0.0)
        supports.append(
            {
                "index": k,
                "chainage": float(chain[k]),
                "side": int(side[k]),
                "mast_xyz": mast.tolist(),
                "mast_lateral": mast_lat,
                "contact_height": float(h_c[k]),
                "stagger": float(stagger[k]),
                "messenger_height": float(y_m[k] - r_m),
                "messenger_lateral": float(stagger[k]),
                "system_height": float(p["system_height_m"]),
                "section": int(section[k]),
                "x_cw": float(stagger[k]),
                "y_cw": float(y_cw[k]),
                "x_m": float(stagger[k]),
                "y_m": float(y_m[k]),
            }
        )
        if mode == "both":
            extra.append(
                {"index": k, "chainage": float(chain[k]), "side": int(-side[k]), "mast_lateral": -mast_lat}
            )
    return supports, extra


def build_wires(
    track: Track, supports: list[dict[str, Any]], p: dict[str, Any], ids: parts.Ids
) -> tuple[list[LabelledMesh], list[dict[str, Any]], dict[str, np.ndarray]]:
    r_c, r_m, r_d = p["contact_diameter_m"] / 2, p["messenger_diameter_m"] / 2, p["dropper_diameter_m"] / 2
    step = p["wire_step_m"]
    contact_pts: dict[int, list[np.ndarray]] = {}
    messenger_pts: dict[int, list[np.ndarray]] = {}
    meshes: list[LabelledMesh] = []
    spans: list[dict[str, Any]] = []
    drop: dict[str, list[float]] = {
        k: [] for k in ("chainage", "span", "lateral", "bottom", "top", "length", "element")
    }
    for k in range(len(supports) - 1):
        a, b = supports[k], supports[k + 1]
        pa = track.to_world(a["chainage"], a["x_cw"], 0.0)
        pb = track.to_world(b["chainage"], b["x_cw"], 0.0)
        span = float(np.hypot(*(pb - pa)[[0, 2]]))
        sag_room = p["system_height_m"] + p["presag_ratio"] * span - r_m - r_c - p["min_dropper_m"] - 0.05
        a_par = max(p["messenger_tension_n"] / p["line_weight_npm"], span**2 / (8 * max(sag_room, 0.05)))
        n = max(2, int(math.ceil(span / step)) + 1)
        t = np.linspace(0.0, 1.0, n)
        presag = p["presag_ratio"] * span
        y_c = a["y_cw"] + t * (b["y_cw"] - a["y_cw"]) - 4 * presag * t * (1 - t)
        y_m = parts.catenary_heights(t * span, span, a["y_m"], b["y_m"], a_par)
        horiz = pa[None, :] + t[:, None] * (pb - pa)[None, :]
        sec = a["section"]
        first = 0 if sec not in contact_pts else 1  # do not repeat the shared support point
        contact_pts.setdefault(sec, []).append(
            np.column_stack([horiz[first:, 0], y_c[first:], horiz[first:, 2]])
        )
        messenger_pts.setdefault(sec, []).append(
            np.column_stack([horiz[first:, 0], y_m[first:], horiz[first:, 2]])
        )
        if b["section"] != sec:  # the next section starts at support b
            contact_pts.setdefault(b["section"], []).append(np.array([[pb[0], b["y_cw"], pb[2]]]))
            messenger_pts.setdefault(b["section"], []).append(np.array([[pb[0], b["y_m"], pb[2]]]))
        mid_sag = float(
            0.5 * (a["y_m"] + b["y_m"])
            - parts.catenary_heights(np.array([span / 2]), span, a["y_m"], b["y_m"], a_par)[0]
        )
        spans.append(
            {
                "from": k,
                "to": k + 1,
                "length": span,
                "catenary_parameter": a_par,
                "messenger_sag": mid_sag,
                "contact_presag": presag,
                "section": sec,
            }
        )
        # droppers
        d0 = min(p["first_dropper_m"], span / 3)
        count = max(2, int(round((span - 2 * d0) / p["dropper_spacing_m"])) + 1)
        u = np.linspace(d0, span - d0, count)
        tu = u / span
        yc = a["y_cw"] + tu * (b["y_cw"] - a["y_cw"]) - 4 * presag * tu * (1 - tu)
        ym = parts.catenary_heights(u, span, a["y_m"], b["y_m"], a_par)
        origins = pa[None, :] + tu[:, None] * (pb - pa)[None, :]
        s_d, lat_d, _ = track.project(origins)  # exact chainage / lateral of the chord points
        for j in range(count):
            origin = origins[j]
            _, tan, nor = track.frame(np.array([s_d[j]]))
            frame = parts.SupportFrame(origin, tan[0], nor[0])
            eid = ids.new(f"dropper {k}.{j}")
            bottom, top = float(yc[j] + r_c), float(ym[j] - r_m)
            meshes.append(parts.build_dropper(frame, 0.0, bottom, top, r_d, eid))
            for key, val in zip(drop, (s_d[j], k, lat_d[j], bottom, top, top - bottom, eid), strict=True):
                drop[key].append(float(val))
    for sec in sorted(contact_pts):
        if sum(len(c) for c in contact_pts[sec]) < 2:  # a section that would start at the last support
            continue
        eid = ids.new(f"contact wire, tension section {sec}")
        meshes.append(parts.wire_tube(np.concatenate(contact_pts[sec]), r_c, parts.CONTACT, eid))
        eid = ids.new(f"catenary (messenger) wire, tension section {sec}")
        meshes.append(parts.wire_tube(np.concatenate(messenger_pts[sec]), r_m, parts.MESSENGER, eid))
    droppers = {
        k: np.asarray(v, dtype=np.int64 if k in ("span", "element") else np.float64) for k, v in drop.items()
    }
    return meshes, spans, droppers


def build_clutter(
    length: float,
    track: Track,
    supports: list[dict[str, Any]],
    p: dict[str, Any],
    ids: parts.Ids,
    rng_bridge: np.random.Generator,
    rng_trees: np.random.Generator,
    meshes: list[LabelledMesh],
) -> list[dict[str, Any]]:
    clutter: list[dict[str, Any]] = []
    chain = np.array([s["chainage"] for s in supports])
    if rng_bridge.uniform() < p["overbridge_probability"]:
        width = float(rng_bridge.uniform(8.0, 15.0))
        for s in rng_bridge.uniform(0.15, 0.85, 20) * length:  # first spot clear of the masts
            if np.min(np.abs(chain - s)) > width / 2 + 3.0:
                top_wire = max(sp["y_m"] for sp in supports) + p["messenger_diameter_m"] / 2
                soffit = top_wire + p["overbridge_clearance_m"]
                meshes.append(
                    parts.build_overbridge(parts.SupportFrame.at(track, float(s)), soffit, width, ids)
                )
                clutter.append({"kind": "overbridge", "chainage": float(s), "width": width, "soffit": soffit})
                break
    n_trees = int(rng_trees.poisson(p["trees_per_100m"] * length / 100.0))
    for _ in range(n_trees):
        s, side, lat, trunk, crown = (
            rng_trees.uniform(0, length),
            rng_trees.choice([-1, 1]),
            rng_trees.uniform(5.0, 10.0),
            rng_trees.uniform(1.5, 4.0),
            rng_trees.uniform(1.5, 3.5),
        )
        eid = ids.new("clutter: tree")
        meshes.append(
            parts.build_tree(
                parts.SupportFrame.at(track, float(s)), float(side * lat), float(trunk), float(crown), eid
            )
        )
        clutter.append(
            {
                "kind": "tree",
                "chainage": float(s),
                "lateral": float(side * lat),
                "height": float(trunk + 2 * crown),
                "element": eid,
            }
        )
    return clutter
