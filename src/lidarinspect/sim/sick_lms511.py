"""A SICK LMS511-20100 PRO 2D LiDAR on a rail robot: frames of ranges cast against a labelled mesh.

Seed 000 (§4.1–4.2): the robot carries one LMS511-20100 PRO scanning a 90° sector centred
on the vertical, in a plane perpendicular to the rails, at 25 Hz; the distance travelled
``d_i`` comes from odometry and eq. 7 turns frames into 3D points.

Device values (LMS511-20100 PRO is the high-resolution, "HR", variant of the LMS5xx PRO):

===========================  ===================================================  ===========================
quantity                     value used                                           source
===========================  ===================================================  ===========================
scan frequency / resolution  25, 35, 50, 75, 100 Hz; 0.1667, 0.25, 0.3333, 0.5,    LMS5xx operating instructions
                             0.6667, 1° with f / Δθ <= 150 Hz/° (25↔0.1667,        (8013796, "direction
                             50↔0.3333, 75↔0.5, 100↔0.6667 and coarser); no         measurement"; scan-config
                             interlaced modes                                     telegram mLMPsetscancfg)
aperture                     up to 190° (-5°..185°); here ``fov_deg`` centred on   same
                             90° (eq. 7 angles), default 90° = 45°..135°
working range                0–80 m (``max_range`` <= 80)                         LMS511 PRO data sheet
detection limit              a full beam on 10 % remission at normal incidence     data-sheet scanning range at
                             is detected to ``range_at_10pct_m`` = 40 m            10 % remission (assumed 40 m)
beam diameter                13 mm at the front screen + 4.6 mrad × range (HR)     LMS500 operating instructions
                                                                                  8013796/UL20/2010-09-27 §3.5.2
systematic error (HR)        ±25 mm (1–10 m), ±35 mm (10–20 m); 20–30 m: ±50 mm   SICK support knowledge base
                             (the SR value, HR not quoted)                        "Measurement Errors LMSxxx"
statistical error (HR)       7 mm (1–10 m), 9 mm (10–20 m); 20–30 m: 14 mm (SR)   same (taken as 1σ)
range output                 1 mm steps                                           LMDscandata DIST in mm
===========================  ===================================================  ===========================

Noise model. *Systematic*: a per-beam bias ``u_j · sys(r)`` with ``u_j ~ U(-1, 1)`` drawn
once per scan run (the unit's angle-dependent calibration error; constant over the
run, so frame averaging does not remove it) and ``sys(r)`` interpolated between the band
centres above (5.5 m, 15 m, 25 m; constant outside). *Statistical*: ``N(0, σ(r)²)`` per
return, ``σ`` interpolated the same way. Ranges are then rounded to 1 mm.

Beam footprint and mixed pixels. Each beam is sampled by sub-rays across its footprint
(origins spread over the 13 mm exit aperture, directions over the 4.6 mrad divergence):
three across the scan direction in every frame; in frames whose footprint can touch a
*thin* object (an element less than 0.5 m long along the track: droppers, steady and
registration arms, cantilevers, insulators, masts; found from the mesh) a 3 × 9 grid
that also spans the footprint along the track, so a 5 mm dropper between two scan
planes 40 mm apart is still seen, as by the real sensor. Sub-ray weights follow a
Gaussian beam profile. The *first echo* is the nearest hit plus all hits within
``echo_separation_m`` (0.6 m, about one pulse length; farther surfaces would be a
separate echo, which the first-echo output drops). Its energy
``Σ w · remission · cos(incidence) / r²`` decides detection. With ``mixed_pixels=True``
the range is the energy-weighted mean of the first-echo sub-ray ranges (a beam straddling
an edge reports a range between the two surfaces: the "mixed pixel" of real scanners);
the label and element id are those of the *nearest* sub-ray hit (the nearer surface), a
choice that keeps thin objects' labels (``label_rule="nearest"``, the default). With
``label_rule="dominant"`` they are those of the element that gave the echo most energy, so a
point lying almost on the messenger because a dropper clamp only grazed its footprint is
labelled messenger, as someone annotating the cloud by where its points lie would. With ``mixed_pixels=False`` only the sub-rays on
the nearest *object* (element) are averaged, so no range falls between two objects. The point lies on the beam's nominal direction, so thin objects
appear up to half a footprint wide, as in real data. ``footprint=False`` casts a single
ideal ray per beam.

Intensity (RSSI-like, 0–255 float32): ``255 · Σ_first echo w · remission(label) ·
|cos(incidence)|`` times ``1 + intensity_noise · N(0, 1)``; remission per class from
:data:`REMISSION` (rough 905 nm values: copper/bronze wires 0.3–0.35, aluminium tubes
0.5, painted or galvanised steel masts 0.25, brown porcelain insulators 0.2, clutter 0.3).
With ``remission_spread=σ > 0`` each element's remission is its class value times
``exp(σ · N(0, 1))``, one draw per element (weathering, paint, material batches: two
droppers of one line need not return alike); the draws come from their own generator
seeded by the scan seed, so σ = 0 (the default) gives exactly the scan it always gave.

Motion. Frame ``i`` is taken at ``t_i = i / scan_hz`` at true chainage
``start + speed · t_i``; beam ``j`` fires ``(a_j - a_0) / (2π · scan_hz)`` later
(the mirror turns once per frame), so with ``scan_skew=True`` its origin is moved that far
along the track (≤ 1 cm at 1 m/s, 25 Hz; eq. 7 ignores it, as the real robot's does).
The scan plane is perpendicular to the track tangent at the sensor, which sits
``mount_height`` above the rail plane and ``lateral_offset`` left of the centreline.
``Frames.distance`` is the *odometry* travel since the first frame:
``(s_i - s_0)(1 + ε) + W_i`` with a scale error ``ε ~ N(0, scale_sigma²)`` (wheel
diameter) and a random walk ``W`` of ``walk_sigma`` m/√m (slip, joints); see
:class:`OdometryNoise`; ``odometry_noise=0`` gives the exact travel.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from ..core.errors import ParameterError
from ..io.frames import Frames
from . import _lms511_beams as beams
from ._lms511_beams import REMISSION
from .mesh import LabelledMesh
from .raycast import Raycaster
from .track import Track

__all__ = ["SickLMS511", "OdometryNoise", "REMISSION", "VALID_SCAN_CONFIGS", "LABEL_RULES", "describe_odometry"]

_FREQUENCIES = (25.0, 35.0, 50.0, 75.0, 100.0)
_RESOLUTIONS = {0.1667: 1 / 6, 0.25: 0.25, 0.3333: 1 / 3, 0.5: 0.5, 0.6667: 2 / 3, 1.0: 1.0}
_RATE_LIMIT = 150.0  # Hz per degree of resolution
#: How a point's label is chosen when its footprint's first echo mixes elements.
LABEL_RULES = ("nearest", "dominant")
#: Every accepted (scan_hz, angular_resolution_deg) pair.
VALID_SCAN_CONFIGS = tuple(
    (f, r) for f in _FREQUENCIES for r in _RESOLUTIONS if f / _RESOLUTIONS[r] <= _RATE_LIMIT + 1e-6
)

_BAND_R = np.array([5.5, 15.0, 25.0])
_SYSTEMATIC = np.array([0.025, 0.035, 0.050])
_STATISTICAL = np.array([0.007, 0.009, 0.014])
_RAYS_PER_CHUNK = 3_300_000


@dataclass(frozen=True)
class OdometryNoise:
    """Odometry error: relative scale error (1σ, one draw per run) and random walk (m per √m)."""

    scale_sigma: float = 0.001
    walk_sigma: float = 0.001

    @classmethod
    def coerce(cls, value: Any) -> OdometryNoise:
        """``None`` → the default; a number k → k × the default (0 = exact); an OdometryNoise as is."""
        if value is None:
            return cls()
        if isinstance(value, OdometryNoise):
            noise = value
        elif isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, bool):
            k = float(value)
            noise = cls(cls.scale_sigma * k, cls.walk_sigma * k) if k >= 0 else cls(-1.0, -1.0)
        else:
            raise ParameterError(
                f"odometry_noise must be None, a number >= 0 or OdometryNoise, got {value!r}"
            )
        if not (noise.scale_sigma >= 0 and noise.walk_sigma >= 0):
            raise ParameterError(f"odometry noise must be >= 0, got {value!r}")
        return noise


class SickLMS511:
    """The LMS511-20100 PRO model; see the module docstring for every value and its source.

    Args:
        angular_resolution_deg: 0.1667, 0.25, 0.3333, 0.5, 0.6667 or 1.
        scan_hz: 25, 35, 50, 75 or 100; the pair must satisfy f / Δθ <= 150 Hz/°.
        fov_deg: scanned sector centred on the vertical (eq. 7 angle 90°), <= 190.
        max_range: no return beyond this range (m, <= 80).
        mount_height: sensor above the rail-top plane (m).
        lateral_offset: sensor left of the track centreline (m).
        systematic, statistical: switch the two range-error parts.
        mixed_pixels, footprint, scan_skew: see the module docstring.
        label_rule: ``"nearest"`` (the nearest surface in the footprint) or ``"dominant"`` (the
            element that gave the first echo most energy); see the module docstring.
        echo_separation_m: surfaces closer than this form one (mixed) echo.
        range_at_10pct_m: detection range of a full beam on 10 % remission.
        intensity_noise: relative 1σ of the intensity.
        remission_spread: per-element log-normal σ of the remission (0 = the class table).
    """

    def __init__(
        self,
        angular_resolution_deg: float = 0.1667,
        scan_hz: float = 25,
        fov_deg: float = 90.0,
        max_range: float = 80.0,
        mount_height: float = 0.8,
        lateral_offset: float = 0.0,
        *,
        systematic: bool = True,
        statistical: bool = True,
        mixed_pixels: bool = True,
        footprint: bool = True,
        scan_skew: bool = True,
        echo_separation_m: float = 0.6,
        range_at_10pct_m: float = 40.0,
        intensity_noise: float = 0.03,
        label_rule: str = "nearest",
        remission_spread: float = 0.0,
    ) -> None:
        res_key = next((k for k in _RESOLUTIONS if abs(float(angular_resolution_deg) - k) < 2e-4), None)
        if res_key is None:
            raise ParameterError(
                f"the LMS511 has no angular resolution {angular_resolution_deg!r}°; "
                f"use one of {', '.join(f'{k:g}' for k in _RESOLUTIONS)}"
            )
        hz = float(scan_hz)
        if hz not in _FREQUENCIES:
            raise ParameterError(f"the LMS511 scans at 25, 35, 50, 75 or 100 Hz, got {scan_hz!r}")
        if hz / _RESOLUTIONS[res_key] > _RATE_LIMIT + 1e-6:
            allowed = [f"{r:g}" for f, r in VALID_SCAN_CONFIGS if f == hz]
            raise ParameterError(
                f"the LMS511 cannot scan {hz:g} Hz at {res_key:g}° (at most 150 measurements per degree and "
                f"second, interlaced modes not modelled); at {hz:g} Hz use {', '.join(allowed)}°, "
                f"or scan {res_key:g}° at <= {_RATE_LIMIT * _RESOLUTIONS[res_key]:g} Hz"
            )
        fov = float(fov_deg)
        if not 0 < fov <= 190:
            raise ParameterError(f"fov_deg must be in (0, 190] (the LMS511 aperture), got {fov_deg!r}")
        if not 0 < float(max_range) <= 80:
            raise ParameterError(f"max_range must be in (0, 80] m (LMS511 working range), got {max_range!r}")
        if not 0 <= float(mount_height) <= 5:
            raise ParameterError(f"mount_height must be 0..5 m above the rails, got {mount_height!r}")
        if not abs(float(lateral_offset)) <= 2:
            raise ParameterError(
                f"lateral_offset must be within ±2 m of the centreline, got {lateral_offset!r}"
            )
        if not (echo_separation_m > 0 and range_at_10pct_m > 0 and intensity_noise >= 0):
            raise ParameterError("echo_separation_m and range_at_10pct_m must be > 0, intensity_noise >= 0")
        if not 0 <= float(remission_spread) <= 2:
            raise ParameterError(
                f"remission_spread is a log-normal σ in [0, 2] (0.3 ≈ ±35 % between elements), got {remission_spread!r}"
            )
        if label_rule not in LABEL_RULES:
            raise ParameterError(f"label_rule must be one of {', '.join(LABEL_RULES)}, got {label_rule!r}")
        self.angular_resolution_deg = res_key
        self.scan_hz = hz
        self.fov_deg = fov
        self.max_range = float(max_range)
        self.mount_height = float(mount_height)
        self.lateral_offset = float(lateral_offset)
        self.systematic = bool(systematic)
        self.statistical = bool(statistical)
        self.mixed_pixels = bool(mixed_pixels)
        self.footprint = bool(footprint)
        self.scan_skew = bool(scan_skew)
        self.echo_separation_m = float(echo_separation_m)
        self.range_at_10pct_m = float(range_at_10pct_m)
        self.intensity_noise = float(intensity_noise)
        self.label_rule = label_rule
        self.remission_spread = float(remission_spread)
        step = _RESOLUTIONS[res_key]
        n = int(math.floor(fov / step + 1e-6))
        self.angles_deg = 90.0 - n * step / 2 + step * np.arange(n + 1)

    # -- description -----------------------------------------------------------------------
    @property
    def n_beams(self) -> int:
        return int(self.angles_deg.size)

    @property
    def angles(self) -> np.ndarray:
        """(B,) beam angles in radians (eq. 7 convention: 90° = straight up)."""
        return np.radians(self.angles_deg)

    def __repr__(self) -> str:
        return (
            f"SickLMS511({self.scan_hz:g} Hz, {self.angular_resolution_deg:g}°, {self.n_beams} beams over "
            f"{self.fov_deg:g}°, max_range={self.max_range:g} m, mount_height={self.mount_height:g} m)"
        )

    def to_dict(self) -> dict[str, Any]:
        keys = (
            "angular_resolution_deg",
            "scan_hz",
            "fov_deg",
            "max_range",
            "mount_height",
            "lateral_offset",
            "systematic",
            "statistical",
            "mixed_pixels",
            "footprint",
            "scan_skew",
            "echo_separation_m",
            "range_at_10pct_m",
            "intensity_noise",
            "label_rule",
            "remission_spread",
        )
        return {
            "model": "SICK LMS511-20100 PRO (HR)",
            "n_beams": self.n_beams,
            **{k: getattr(self, k) for k in keys},
        }

    @staticmethod
    def beam_diameter(r: Any) -> np.ndarray:
        """Footprint diameter (m) at range ``r`` (m): 13 mm + 4.6 mrad · r."""
        return beams.APERTURE + beams.DIVERGENCE * np.asarray(r, np.float64)

    @staticmethod
    def systematic_error(r: Any) -> np.ndarray:
        """Typical systematic error bound (m) at range ``r``."""
        return np.interp(np.asarray(r, np.float64), _BAND_R, _SYSTEMATIC)

    @staticmethod
    def statistical_sigma(r: Any) -> np.ndarray:
        """1σ statistical error (m) at range ``r``."""
        return np.interp(np.asarray(r, np.float64), _BAND_R, _STATISTICAL)

    def _element_gain(self, mesh: LabelledMesh, seed: int) -> np.ndarray | None:
        """(max element id + 1,) remission factor per element, or None when ``remission_spread`` is 0."""
        if self.remission_spread == 0 or mesh.element.size == 0:
            return None
        n = int(max(mesh.element.max(), 0)) + 1
        draws = np.random.default_rng([int(seed), 0x5E11]).standard_normal(n)
        return np.exp(self.remission_spread * draws).astype(np.float32)

    # -- scanning --------------------------------------------------------------------------
    def scan(
        self,
        scene_mesh: LabelledMesh,
        track: Track,
        speed_mps: float,
        seed: int,
        odometry_noise: Any = None,
        *,
        start: float = 0.0,
        end: float | None = None,
        schema: str = "catenary",
    ) -> Frames:
        """Drive along ``track`` from chainage ``start`` to ``end`` (default: its length) and scan.

        Returns :class:`~lidarinspect.io.frames.Frames` with ``ranges`` (NaN = no return),
        ``distance`` (odometry travel), ``timestamp``, ``intensity``, ``label`` (255 = none)
        and ``element_id`` (-1 = none) per beam, and ``schema``.
        """
        if not isinstance(scene_mesh, LabelledMesh):
            raise ParameterError(f"scene_mesh must be a LabelledMesh, got {type(scene_mesh).__name__}")
        if not isinstance(track, Track):
            raise ParameterError(f"track must be a Track, got {type(track).__name__}")
        v = float(speed_mps)
        if not (math.isfinite(v) and 0 < v <= 30):
            raise ParameterError(f"speed_mps must be in (0, 30] m/s, got {speed_mps!r}")
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
            raise ParameterError(f"seed must be a non-negative integer, got {seed!r}")
        noise = OdometryNoise.coerce(odometry_noise)
        end = track.length if end is None else float(end)
        if not end > start:
            raise ParameterError(f"end ({end}) must be beyond start ({start})")
        ds = v / self.scan_hz
        n_frames = int(math.floor((end - start) / ds + 1e-9)) + 1
        n_beams = self.n_beams
        rng = np.random.default_rng(seed)
        bias_u = rng.uniform(-1.0, 1.0, n_beams)
        eps = rng.standard_normal() * noise.scale_sigma
        walk = rng.standard_normal(max(n_frames - 1, 0)) * noise.walk_sigma * math.sqrt(ds)

        t = np.arange(n_frames) / self.scan_hz
        s_true = start + v * t
        travel = s_true - start
        distance = travel * (1.0 + eps) + np.concatenate([[0.0], np.cumsum(walk)])

        caster = Raycaster(scene_mesh)
        tri = scene_mesh.vertices[scene_mesh.faces]
        normals = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        normals /= np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-300)
        normals = normals.astype(np.float32)
        ranges = np.full((n_frames, n_beams), np.nan)
        label = np.full((n_frames, n_beams), 255, np.uint8)
        element = np.full((n_frames, n_beams), -1, np.int32)
        intensity = np.zeros((n_frames, n_beams), np.float32)
        element_gain = self._element_gain(scene_mesh, seed)
        refine = (
            beams.frames_near_thin(scene_mesh, track, s_true, self.beam_diameter(beams.REFINE_RANGE) / 2)
            if self.footprint
            else np.zeros(n_frames, bool)
        )
        for along, frames_idx in ((False, np.flatnonzero(~refine)), (True, np.flatnonzero(refine))):
            pattern = beams.pattern(along) if self.footprint else (np.zeros(1), np.zeros(1), np.ones(1))
            per_chunk = max(1, _RAYS_PER_CHUNK // (n_beams * len(pattern[0])))
            for c in range(0, len(frames_idx), per_chunk):
                idx = frames_idx[c : c + per_chunk]
                r, lab, el, inten = beams.cast_frames(
                    self, caster, normals, track, s_true[idx], v, pattern, element_gain
                )
                ranges[idx], label[idx], element[idx], intensity[idx] = r, lab, el, inten

        # range errors and output steps, on the returns only (in frame-major order, so one seed
        # and one scene give the same draws)
        fi, bj = np.nonzero(np.isfinite(ranges))
        rr = ranges[fi, bj]
        if self.systematic:
            rr = rr + bias_u[bj] * self.systematic_error(rr)
        if self.statistical:
            rr = rr + rng.standard_normal(rr.size) * self.statistical_sigma(rr)
        rr = np.round(rr * 1000.0) / 1000.0
        keep = (rr > 0) & (rr <= self.max_range)
        ranges[fi, bj] = np.where(keep, rr, np.nan)
        gain = 1.0 + self.intensity_noise * rng.standard_normal(rr.size)
        intensity[fi, bj] = np.where(keep, np.clip(intensity[fi, bj] * gain, 0, 255), 0)
        label[fi[~keep], bj[~keep]] = 255
        element[fi[~keep], bj[~keep]] = -1
        return Frames(
            ranges,
            self.angles,
            distance,
            timestamp=t,
            intensity=intensity.astype(np.float32),
            label=label,
            element_id=element,
            schema=schema,
        )


def describe_odometry(noise: Any) -> dict[str, float]:
    """JSON-able form of an ``odometry_noise`` argument."""
    return asdict(OdometryNoise.coerce(noise))
