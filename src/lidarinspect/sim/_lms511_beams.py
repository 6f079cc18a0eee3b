"""Beam geometry of the LMS511 model: sub-ray patterns over the footprint, casting, first-echo mixing.

Used by :mod:`lidarinspect.sim.sick_lms511`, which documents the model. ``sensor`` is a
:class:`~lidarinspect.sim.sick_lms511.SickLMS511` (its angles, mount, switches and limits).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from .mesh import LabelledMesh
from .raycast import Raycaster
from .track import Track

__all__ = [
    "REMISSION",
    "APERTURE",
    "DIVERGENCE",
    "THIN",
    "REFINE_RANGE",
    "pattern",
    "frames_near_thin",
    "cast_frames",
    "combine",
    "label_share",
]

APERTURE = 0.013  # m, beam diameter at the front screen
DIVERGENCE = 0.0046  # rad, full angle (HR)
THIN = 0.5  # m: elements shorter than this along the track get along-track footprint sampling
REFINE_RANGE = 20.0  # m: footprint size used to find the frames near thin elements

#: Remission (diffuse-equivalent reflectivity at 905 nm) per catenary class id; 255 = clutter.
REMISSION = np.full(256, 0.30, np.float32)
REMISSION[:8] = [0.35, 0.30, 0.50, 0.50, 0.30, 0.25, 0.50, 0.20]


def pattern(along: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Sub-ray offsets (u across the scan direction, v along the track; unit-disc radii) and weights."""
    u_levels = np.array([-0.6, 0.0, 0.6])
    v_levels = np.linspace(-1.0, 1.0, 9) if along else np.array([0.0])
    u, v = (a.ravel() for a in np.meshgrid(u_levels, v_levels, indexing="ij"))
    w = np.exp(-2.0 * (u**2 + v**2))
    return u, v, w / w.sum()


def frames_near_thin(
    mesh: LabelledMesh, track: Track, s_true: np.ndarray, footprint_radius: float
) -> np.ndarray:
    """Frames whose footprint (at 20 m) may touch an element shorter than 0.5 m along the track."""
    n = len(s_true)
    out = np.zeros(n, bool)
    if not len(mesh) or n == 0:
        return out
    vert_el = np.full(len(mesh.vertices), -1, np.int64)
    vert_el[mesh.faces.ravel()] = np.repeat(mesh.element.astype(np.int64), 3)
    used = vert_el >= 0
    s_v, _, _ = track.project(mesh.vertices[used])
    el = vert_el[used]
    ids, inv = np.unique(el, return_inverse=True)
    lo = np.full(len(ids), np.inf)
    hi = np.full(len(ids), -np.inf)
    np.minimum.at(lo, inv, s_v)
    np.maximum.at(hi, inv, s_v)
    thin = (hi - lo) < THIN
    margin = footprint_radius + (s_true[1] - s_true[0] if n > 1 else 0.0)
    ds = s_true[1] - s_true[0] if n > 1 else 1.0
    i0 = np.clip(np.ceil((lo[thin] - margin - s_true[0]) / ds), 0, n).astype(np.int64)
    i1 = np.clip(np.floor((hi[thin] + margin - s_true[0]) / ds) + 1, 0, n).astype(np.int64)
    diff = np.zeros(n + 1, np.int64)
    np.add.at(diff, i0, 1)
    np.add.at(diff, i1, -1)
    return np.cumsum(diff[:n]) > 0


def cast_frames(
    sensor: Any,
    caster: Raycaster,
    normals: np.ndarray,
    track: Track,
    s: np.ndarray,
    v: float,
    pattern: tuple[np.ndarray, np.ndarray, np.ndarray],
    element_gain: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Ranges, labels, elements, intensities (F, B) for frames at true chainages ``s``
    (``element_gain``: remission factor per element id, None = the class table alone)."""
    pu, pv, pw = pattern
    a = sensor.angles
    n_f, n_b, k = len(s), len(a), len(pw)
    pos, tan, nor = (x.astype(np.float32) for x in track.frame(s))
    up = np.array([0.0, 1.0, 0.0], np.float32)
    origin = pos + np.float32(sensor.mount_height) * up + np.float32(sensor.lateral_offset) * nor  # (F, 3)
    ca, sa = np.cos(a).astype(np.float32)[None, :, None], np.sin(a).astype(np.float32)[None, :, None]
    d = -ca * nor[:, None, :] + sa * up  # (F, B, 3) beam directions (eq. 7)
    perp = sa * nor[:, None, :] + ca * up  # unit, across the beam in the scan plane
    o = np.broadcast_to(origin[:, None, :], d.shape)
    if sensor.scan_skew:
        skew = (v * (a - a[0]) / (2 * math.pi * sensor.scan_hz)).astype(np.float32)
        o = o + skew[None, :, None] * tan[:, None, :]
    ro = np.empty((n_f, n_b, k, 3), np.float32)
    rd = np.empty((n_f, n_b, k, 3), np.float32)
    half_ap, half_div = APERTURE / 2, DIVERGENCE / 2
    for j in range(k):  # loop over the few sub-rays of the pattern, not over rays
        off = np.float32(pu[j]) * perp
        if pv[j]:
            off = off + np.float32(pv[j]) * tan[:, None, :]
        ro[:, :, j] = o + np.float32(half_ap) * off
        # d, perp and tan are orthonormal, so |d + δ·off| = sqrt(1 + δ²(u² + v²))
        scale = np.float32(1.0 / math.sqrt(1.0 + half_div**2 * (pu[j] ** 2 + pv[j] ** 2)))
        rd[:, :, j] = (d + np.float32(half_div) * off) * scale
    hits = caster.cast(ro.reshape(-1, 3), rd.reshape(-1, 3))
    dist = hits.distance.reshape(n_f * n_b, k)
    face = hits.face.reshape(n_f * n_b, k)
    out_r = np.full(n_f * n_b, np.nan)
    out_l = np.full(n_f * n_b, 255, np.uint8)
    out_e = np.full(n_f * n_b, -1, np.int32)
    out_i = np.zeros(n_f * n_b, np.float32)
    any_hit = np.flatnonzero(((face >= 0) & (dist <= sensor.max_range)).any(axis=1))
    if any_hit.size:
        r, lab, el, inten = combine(
            sensor, dist[any_hit], face[any_hit], normals, d.reshape(-1, 3)[any_hit], pw, caster.mesh, element_gain
        )
        out_r[any_hit], out_l[any_hit], out_e[any_hit], out_i[any_hit] = r, lab, el, inten
    shape = (n_f, n_b)
    return out_r.reshape(shape), out_l.reshape(shape), out_e.reshape(shape), out_i.reshape(shape)


def _first_echo(
    sensor: Any, dist: np.ndarray, face: np.ndarray, normals: np.ndarray, beam_dir: np.ndarray, w: np.ndarray,
    mesh: LabelledMesh,
    element_gain: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Per beam of (n, K) sub-ray hits: ranges (inf where missed), the nearest range, face indices,
    the nearest sub-ray's face, the first-echo mask, the sub-rays' signal and energy (0 outside the echo)."""
    hit = (face >= 0) & (dist <= sensor.max_range)
    r = np.where(hit, dist, np.inf)
    fidx = np.where(hit, face, 0)
    lab = np.where(hit, mesh.label[fidx], 255)
    cos = np.abs(np.einsum("nkc,nc->nk", normals[fidx], beam_dir))
    rem = REMISSION[lab]
    if element_gain is not None:
        el = mesh.element[fidx]
        rem = rem * np.where(el >= 0, element_gain[np.maximum(el, 0)], np.float32(1.0))
    r0 = r.min(axis=1)
    k0 = np.argmin(r, axis=1)
    rows = np.arange(len(r))
    f0 = fidx[rows, k0]
    group = hit & (r <= r0[:, None] + sensor.echo_separation_m)
    if not sensor.mixed_pixels:  # only the nearest object's sub-rays: no range between two objects
        group &= mesh.element[fidx] == mesh.element[f0][:, None]
    signal = np.where(group, w[None, :] * rem * cos, 0.0)
    energy = signal / np.maximum(np.where(group, r, 1.0), 1.0) ** 2
    return r, r0, fidx, f0, group, signal, energy


def _label_face(
    sensor: Any, r: np.ndarray, fidx: np.ndarray, f0: np.ndarray, group: np.ndarray, energy: np.ndarray,
    mesh: LabelledMesh, chunk: int = 8192,
) -> np.ndarray:
    """The face whose label and element a beam's point takes: the nearest sub-ray's (``"nearest"``),
    or, with ``label_rule="dominant"``, a face of the element that gave the echo most energy (ties:
    the nearer element). Only beams whose echo mixes elements are looked at; (n,) face indices."""
    if sensor.label_rule == "nearest":
        return f0
    el = mesh.element[fidx]
    mixed = np.flatnonzero((group & (el != mesh.element[f0][:, None])).any(axis=1))
    out = f0.copy()
    for a in range(0, len(mixed), chunk):  # (m, K, K) per chunk: bounded memory
        rows = mixed[a : a + chunk]
        e, lab_el, g = energy[rows], el[rows], group[rows]
        own = (e[:, None, :] * (lab_el[:, :, None] == lab_el[:, None, :])).sum(axis=2)
        own = np.where(g, own, -1.0)
        best = own >= own.max(axis=1, keepdims=True) * (1 - 1e-9)
        k = np.argmin(np.where(best, r[rows], np.inf), axis=1)
        out[rows] = fidx[rows, k]
    return out


def combine(
    sensor: Any,
    dist: np.ndarray,
    face: np.ndarray,
    normals: np.ndarray,
    beam_dir: np.ndarray,
    w: np.ndarray,
    mesh: LabelledMesh,
    element_gain: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """First-echo range, label / element (``sensor.label_rule``) and intensity per beam from its (n, K) sub-ray hits."""
    r, r0, fidx, f0, group, signal, energy = _first_echo(sensor, dist, face, normals, beam_dir, w, mesh, element_gain)
    f_lab = _label_face(sensor, r, fidx, f0, group, energy, mesh)
    e_sum = energy.sum(axis=1)
    detected = np.isfinite(r0) & (e_sum >= 0.10 / sensor.range_at_10pct_m**2)
    with np.errstate(invalid="ignore", divide="ignore"):
        rng_out = (energy * np.where(group, r, 0.0)).sum(axis=1) / e_sum
    out_r = np.where(detected, rng_out, np.nan)
    out_l = np.where(detected, mesh.label[f_lab], 255).astype(np.uint8)
    out_e = np.where(detected, mesh.element[f_lab], -1).astype(np.int32)
    out_i = np.where(detected, 255.0 * signal.sum(axis=1), 0.0).astype(np.float32)
    return out_r, out_l, out_e, out_i


def label_share(
    sensor: Any,
    dist: np.ndarray,
    face: np.ndarray,
    normals: np.ndarray,
    beam_dir: np.ndarray,
    w: np.ndarray,
    mesh: LabelledMesh,
) -> np.ndarray:
    """Per beam (same inputs as :func:`combine`): the share of its first-echo energy that came from
    the element its label names (under ``sensor.label_rule``); 1 where the echo holds one element,
    NaN where nothing was hit. A diagnostic (``scripts/label_share.py``), not part of the scan."""
    r, _, fidx, f0, group, _, energy = _first_echo(sensor, dist, face, normals, beam_dir, w, mesh)
    f_lab = _label_face(sensor, r, fidx, f0, group, energy, mesh)
    own = (energy * (mesh.element[fidx] == mesh.element[f_lab][:, None])).sum(axis=1)
    total = energy.sum(axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(total > 0, own / total, np.nan)
