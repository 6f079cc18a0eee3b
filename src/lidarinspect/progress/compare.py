"""Scan-vs-design comparison: per class, per element, completion %, deviation, extra objects.

:func:`compare` takes a scan already in design coordinates (see :mod:`.register`), its class
labels (from the scan file, a model, or none for a geometry-only comparison) and a
:class:`~.reference.Reference`, and returns a :class:`ProgressResult`:

* **per class** — the seed-001 message fields: class name, colour, reference points, scan
  points, present / missing (present: some element of the class is built or partial — a few
  stray points a model gives a class do not make it present); plus elements built / partial /
  missing and completion %;
* **per element** — coverage (share of the element's design points with a scan point within
  ``tolerance`` that is attributed to the element — its nearest design point is the element's,
  nearer by ``margin`` than any other element's, so a bare door reveal does not count for the
  missing frame that would line it — and, with ``match='class'``, has the element's class; an
  element with fewer than ``min_scan_points`` such scan points has none), completion and status
  (:mod:`._elements`; what the robot could see comes from :mod:`.visibility` — line of sight
  from the trajectory to the front of each design surface, and, given each scan point's
  trajectory row, the rays that went through a design surface and hit something
  ``through_margin`` behind it), deviation;
* **completion %** per class and overall, area-weighted (design points are area-uniform, so
  point counts are areas); elements that were not observable are left out and reported;
* **deviation** — per scan point, the distance to the design: ``'c2c'`` (nearest design
  point, CloudCompare's C2C) or ``'plane'`` (distance to the nearest design point's tangent
  plane, the default: no sampling error on flat surfaces); per element mean / p95 / max;
* **extra objects** — clusters of scan points farther than ``extra_distance`` from every
  design point; one whose class matches a missing element of similar size nearby is reported
  ``out_of_place`` with that element and its offset.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..core.errors import ParameterError, PointCloudError
from ..core.schema import IGNORE, S3DIS
from ._elements import element_status
from ._extras import extra_objects
from .reference import Reference
from .visibility import observable, seen_through

__all__ = ["CompareOptions", "ProgressResult", "compare"]


@dataclass(frozen=True)
class CompareOptions:
    """Tolerances and thresholds of :func:`compare` (metres, shares in [0, 1])."""

    tolerance: float = 0.05
    match: str = "class"  # 'class': a covering scan point must have the element's class too; 'geometry': not;
    # 'hybrid': 'class', but where no other element's surface lies within ``distinct`` m, geometry suffices
    distinct: float = 0.15
    margin: float = 0.03  # a scan point shows its nearest element only when that surface is nearer than any other by this
    min_scan_points: int = 10  # fewer attributed (class-matching) scan points than this cover nothing
    extra_distance: float = 0.20
    deviation: str = "plane"  # or 'c2c'
    bin_height: float | None = None  # default: tolerance
    bin_present: float = 0.25
    built_above: float = 0.95
    missing_below: float = 0.05
    min_observable: int = 20
    absent_bins: int = 2  # a built height below an element's top needs this many absent bins above it
    through_margin: float = 0.1  # a ray that ends this far behind a design point's plane looked through it (0: off)
    front_only: bool = True  # line of sight counts only from in front of a design surface (outward normals)
    analysis_voxel: float = 0.1
    fov_deg: tuple[float, float] = (-15.0, 15.0)
    max_range: float = 100.0
    min_extra_points: int = 50
    extra_voxel: float = 0.1

    def __post_init__(self) -> None:
        if not self.tolerance > 0 or not self.extra_distance >= self.tolerance:
            raise ParameterError(f"need tolerance > 0 and extra_distance >= tolerance, got {self.tolerance}, {self.extra_distance}")
        if self.absent_bins < 1:
            raise ParameterError(f"absent_bins must be >= 1, got {self.absent_bins}")
        if not self.through_margin >= 0:
            raise ParameterError(f"through_margin must be >= 0 (0: off), got {self.through_margin}")
        if not 0 <= self.margin < self.tolerance or self.min_scan_points < 1:
            raise ParameterError(f"need 0 <= margin < tolerance and min_scan_points >= 1, got {self.margin}, {self.min_scan_points}")
        if self.match not in ("class", "geometry", "hybrid"):
            raise ParameterError(f"match must be 'class', 'geometry' or 'hybrid', got {self.match!r}")
        if self.deviation not in ("plane", "c2c"):
            raise ParameterError(f"deviation must be 'plane' or 'c2c', got {self.deviation!r}")


@dataclass
class ProgressResult:
    """What :func:`compare` found. ``deviation`` / ``nearest_element`` are per scan point."""

    classes: list[dict[str, Any]]
    elements: list[dict[str, Any]]
    completion: dict[str, Any]
    deviation_summary: dict[str, float]
    extras: list[dict[str, Any]]
    options: dict[str, Any]
    deviation: np.ndarray = field(repr=False)
    nearest_element: np.ndarray = field(repr=False)
    extra_cluster: np.ndarray = field(repr=False)

    def to_dict(self) -> dict[str, Any]:
        return {"completion": self.completion, "classes": self.classes, "elements": self.elements,
                "deviation": self.deviation_summary, "extras": self.extras, "options": self.options}

    def element(self, eid: int) -> dict[str, Any]:
        for e in self.elements:
            if e["id"] == eid:
                return e
        raise KeyError(eid)


def _covered(scan_xyz: np.ndarray, scan_labels: np.ndarray | None, scan_el: np.ndarray, ref_xyz: np.ndarray,
             ref_labels: np.ndarray, ref_el: np.ndarray, tol: float, match: str, min_points: int = 1) -> np.ndarray:
    """Design points with a scan point within ``tol`` that is attributed to the same element (``scan_el``)
    and, with ``match='class'`` and scan labels, has the element's class; elements with fewer than
    ``min_points`` such scan points get none (a few stray points do not build an element)."""
    from scipy.spatial import cKDTree

    out = np.zeros(len(ref_xyz), bool)
    r_order = np.argsort(ref_el, kind="stable")
    r_ids, r_starts = np.unique(ref_el[r_order], return_index=True)
    r_ends = np.append(r_starts[1:], len(r_order))
    s_order = np.argsort(scan_el, kind="stable")
    s_ids, s_starts = np.unique(scan_el[s_order], return_index=True)
    s_of = dict(zip(s_ids.tolist(), zip(s_starts.tolist(), np.append(s_starts[1:], len(s_order)).tolist(), strict=True), strict=True))
    for e, a, b in zip(r_ids.tolist(), r_starts.tolist(), r_ends.tolist(), strict=True):
        if e not in s_of:
            continue
        r_idx = r_order[a:b]
        s_idx = s_order[slice(*s_of[e])]
        if match == "class" and scan_labels is not None:
            s_idx = s_idx[scan_labels[s_idx] == ref_labels[r_idx[0]]]
        if len(s_idx) < min_points:
            continue
        d, _ = cKDTree(scan_xyz[s_idx]).query(ref_xyz[r_idx], distance_upper_bound=tol)
        out[r_idx] = np.isfinite(d)
    return out


def _attributed(scan_xyz: np.ndarray, dist: np.ndarray, nearest: np.ndarray, tree: Any, ref_el: np.ndarray,
                normals: np.ndarray | None, tol: float, margin: float, k: int = 32, chunk: int = 65536) -> np.ndarray:
    """The element each scan point shows, or -1: its nearest design point's element when that point is within
    ``tol`` and the element's surface is nearer by at least ``margin`` than any other element's. A scan point
    between two elements (a bare reveal where a door lining would be: on the wall's end face and the missing
    lining's outer face at once, ~5 cm from its inner face) shows neither. Surface distances are the distances
    to the tangent planes of the ``k`` nearest design points (with ``normals``; else to the points), so the
    design's sampling noise does not decide; elements with no design point among those ``k`` are farther.
    ``tree``: the design points' cKDTree."""
    el = np.where(dist <= tol, ref_el[nearest], -1)
    near = np.flatnonzero(el >= 0)
    if margin <= 0 or not len(near):
        return el
    ref_xyz = tree.data
    kk = min(k, len(ref_xyz))
    for lo in range(0, len(near), chunk):
        rows = near[lo : lo + chunk]
        d, j = tree.query(scan_xyz[rows], k=kk, distance_upper_bound=tol + margin, workers=-1)
        d, j = d.reshape(len(rows), -1), j.reshape(len(rows), -1)
        found = np.isfinite(d)
        jj = np.where(found, j, 0)
        if normals is not None:
            gap = np.abs(np.einsum("nkc,nkc->nk", scan_xyz[rows][:, None, :] - ref_xyz[jj], normals[jj]))
        else:
            gap = d
        own = found & (ref_el[jj] == el[rows][:, None])
        d_own = np.where(own, gap, np.inf).min(1)
        d_other = np.where(found & ~own, gap, np.inf).min(1)
        el[rows[d_other - d_own < margin]] = -1
    return el


def _ambiguous(ref_xyz: np.ndarray, ref_el: np.ndarray, tol: float) -> np.ndarray:
    """Design points within ``tol`` of another element's design point (contact faces: a bookcase's back on
    its wall, a door in its frame). A scan point there cannot tell which element it shows, so they are
    evidence for neither."""
    from scipy.spatial import cKDTree

    out = np.zeros(len(ref_xyz), bool)
    order = np.argsort(ref_el, kind="stable")
    ids, starts = np.unique(ref_el[order], return_index=True)
    ends = np.append(starts[1:], len(order))
    xs = np.argsort(ref_xyz[:, 0], kind="stable")
    x_sorted = ref_xyz[xs, 0]
    for a, b in zip(starts.tolist(), ends.tolist(), strict=True):
        idx = order[a:b]
        lo, hi = ref_xyz[idx].min(0) - tol, ref_xyz[idx].max(0) + tol
        cand = xs[np.searchsorted(x_sorted, lo[0]) : np.searchsorted(x_sorted, hi[0], side="right")]
        p = ref_xyz[cand]
        cand = cand[np.all((p[:, 1:] >= lo[1:]) & (p[:, 1:] <= hi[1:]), axis=1) & (ref_el[cand] != ref_el[idx[0]])]
        if not len(cand):
            continue
        d, j = cKDTree(ref_xyz[idx]).query(ref_xyz[cand], distance_upper_bound=tol)
        hit = np.isfinite(d)
        out[cand[hit]] = True
        out[idx[j[hit]]] = True
    return out


def _closed_normals(ref_xyz: np.ndarray, eid: np.ndarray, normals: np.ndarray, share: float = 0.05) -> np.ndarray:
    """The normals of elements whose surface encloses a volume with outward normals (a box, a wall, a
    chair of boxes): by the divergence theorem the sum of (p - centroid) . n over area-uniform
    points is 3 V / (area per point) > 0, here more than ``share`` of the sum of its absolute values;
    zero rows for the others (an open plane drawn with either side up sums to 0), which then count
    as seen from both sides."""
    _, el = np.unique(eid, return_inverse=True)
    el = el.reshape(-1)
    n_el = np.bincount(el).astype(np.float64)
    c = np.stack([np.bincount(el, weights=ref_xyz[:, k]) for k in range(3)], 1) / n_el[:, None]
    out = np.einsum("ij,ij->i", ref_xyz - c[el], normals)
    closed = np.bincount(el, weights=out) > share * np.bincount(el, weights=np.abs(out))
    return np.where(closed[el][:, None], normals, 0.0)


def _observable(ref_xyz: np.ndarray, eid: np.ndarray, sensors: np.ndarray, scan_xyz: np.ndarray,
                opt: CompareOptions, normals: np.ndarray | None = None, frames: np.ndarray | None = None) -> np.ndarray:
    """Observability of one representative per (element, analysis voxel, face direction), spread to
    its points: line of sight (:func:`.visibility.observable`) from in front of closed surfaces
    (``front_only``), then, for those it leaves unseen and where
    the scan's rays are known, rays that looked through them (:func:`.visibility.seen_through`)."""
    key = np.floor((ref_xyz - ref_xyz.min(0)) / opt.analysis_voxel).astype(np.int64)
    if normals is not None:  # one representative per face direction too: a corner's faces look different ways
        axis = np.abs(normals).argmax(1)
        key = np.column_stack([key, 2 * axis + (normals[np.arange(len(axis)), axis] > 0)])
    _, first, inverse = np.unique(np.column_stack([eid, key]), axis=0, return_index=True, return_inverse=True)
    front = _closed_normals(ref_xyz, eid, normals)[first] if normals is not None and opt.front_only else None
    seen = observable(ref_xyz[first], sensors, scan_xyz, fov_deg=opt.fov_deg, max_range=opt.max_range, normals=front)
    if frames is not None and normals is not None and opt.through_margin > 0:
        todo = first[~seen]
        seen[~seen] = seen_through(ref_xyz[todo], normals[todo], sensors, scan_xyz, frames,
                                   radius=opt.tolerance, margin=opt.through_margin, max_range=opt.max_range)
    return seen[inverse.reshape(-1)]


def _stats(v: np.ndarray) -> dict[str, float]:
    if not len(v):
        return {"points": 0, "mean": None, "p95": None, "max": None}
    return {"points": int(len(v)), "mean": round(float(v.mean()), 5), "p95": round(float(np.percentile(v, 95)), 5),
            "max": round(float(v.max()), 5)}


def compare(scan_xyz: Any, scan_labels: Any, ref: Reference, *, sensors: Any = None, frames: Any = None,
            options: CompareOptions | None = None) -> ProgressResult:
    """Compare a scan (design coordinates) with a reference (see the module doc).

    ``sensors``: (m, 3) sensor positions of the survey (:func:`.visibility.load_trajectory`);
    without them every design point counts as observable. ``frames``: (n,) int, the row of
    ``sensors`` each scan point was measured from (:func:`.visibility.point_frames`; -1 unknown),
    which lets the scan's own rays show what the robot looked through.

    Shapes:
        scan_xyz: (n, 3) float, absolute metres; scan_labels: (n,) int or None
    """
    from scipy.spatial import cKDTree

    opt = options or CompareOptions()
    sxyz = np.asarray(scan_xyz, np.float64)
    if sxyz.ndim != 2 or sxyz.shape[1] != 3 or not len(sxyz):
        raise PointCloudError(f"scan_xyz must be (n, 3) with n >= 1, got shape {sxyz.shape}")
    slab = None if scan_labels is None else np.asarray(scan_labels).reshape(-1)
    if slab is not None and len(slab) != len(sxyz):
        raise PointCloudError(f"scan_labels has {len(slab)} values for {len(sxyz)} points")
    rxyz, rlab = ref.cloud.points, np.asarray(ref.cloud.label)
    reid = np.asarray(ref.cloud.fields["element_id"], np.int64)
    normals = np.asarray(ref.cloud.fields["normal"], np.float64) if "normal" in ref.cloud.fields else None
    if sensors is not None:
        sen = np.asarray(sensors, np.float64).reshape(-1, 3)
        fr = None if frames is None else np.asarray(frames).reshape(-1)
        if fr is not None and (len(fr) != len(sxyz) or not np.issubdtype(fr.dtype, np.integer)):
            raise PointCloudError(f"frames must be {len(sxyz)} integer trajectory rows, got {fr.dtype} ({len(fr)} values)")
        seen = _observable(rxyz, reid, sen, sxyz, opt, normals, fr)
    else:
        seen = np.ones(len(rxyz), bool)
    # deviation: nearest design point of every scan point
    tree = cKDTree(rxyz)
    dist, nearest = tree.query(sxyz, workers=-1)
    dev = dist
    if opt.deviation == "plane" and "normal" in ref.cloud.fields:
        n = np.asarray(ref.cloud.fields["normal"], np.float64)[nearest]
        dev = np.abs(np.einsum("ij,ij->i", sxyz - rxyz[nearest], n))
    attributed = dist <= opt.extra_distance
    near_el = np.where(attributed, reid[nearest], -1)
    scan_el = _attributed(sxyz, dist, nearest, tree, reid, normals, opt.tolerance, opt.margin)
    how = "geometry" if opt.match == "geometry" else "class"
    covered = _covered(sxyz, slab, scan_el, rxyz, rlab, reid, opt.tolerance, how, opt.min_scan_points)
    if opt.match == "hybrid" and slab is not None:  # geometry alone suffices where no other element is near
        distinct = ~_ambiguous(rxyz, reid, opt.distinct)
        covered |= distinct & _covered(sxyz, slab, scan_el, rxyz, rlab, reid, opt.tolerance, "geometry", opt.min_scan_points)
    ambiguous = _ambiguous(rxyz, reid, opt.tolerance)
    covered &= ~ambiguous
    seen &= ~ambiguous
    elements = _element_rows(ref, rxyz, reid, covered, seen, near_el, dev, opt)
    extras, cluster = extra_objects(sxyz, slab, ~attributed, dist, elements, opt.extra_voxel, opt.min_extra_points)
    classes, completion = _class_rows(ref, rlab, slab, elements)
    dev_summary = {**_stats(dev[attributed]), "method": opt.deviation, "unattributed_points": int((~attributed).sum())}
    return ProgressResult(classes, elements, completion, dev_summary, extras,
                          {k: (list(v) if isinstance(v, tuple) else v) for k, v in opt.__dict__.items()},
                          dev.astype(np.float32), near_el.astype(np.int32), cluster)


def _element_rows(ref: Reference, rxyz: np.ndarray, reid: np.ndarray, covered: np.ndarray, seen: np.ndarray,
                  near_el: np.ndarray, dev: np.ndarray, opt: CompareOptions) -> list[dict[str, Any]]:
    order = np.argsort(reid, kind="stable")
    ids, starts = np.unique(reid[order], return_index=True)
    ends = np.append(starts[1:], len(order))
    s_order = np.argsort(near_el, kind="stable")
    s_ids, s_starts = np.unique(near_el[s_order], return_index=True)
    s_ends = np.append(s_starts[1:], len(s_order))
    scan_of = {int(i): s_order[a:b] for i, a, b in zip(s_ids, s_starts, s_ends, strict=True) if i >= 0}
    rows = []
    for i, a, b in zip(ids, starts, ends, strict=True):
        idx = order[a:b]
        meta = ref.elements.get(int(i), {"class": int(np.bincount(np.asarray(ref.cloud.label)[idx]).argmax())})
        st = element_status(rxyz[idx, 2], covered[idx], seen[idx], bin_height=opt.bin_height or opt.tolerance,
                            bin_present=opt.bin_present, built_above=opt.built_above,
                            missing_below=opt.missing_below, min_observable=opt.min_observable,
                            absent_bins=opt.absent_bins)
        lo, hi = rxyz[idx].min(0), rxyz[idx].max(0)
        cls = int(meta["class"])
        rows.append({"id": int(i), "class": cls, "class_name": S3DIS.name_of(cls) if cls != IGNORE else "unmapped",
                     "name": meta.get("name", f"element {int(i)}"), "kind": meta.get("kind", ""),
                     "area": meta.get("area"), "bbox_min": [round(float(v), 4) for v in lo],
                     "bbox_max": [round(float(v), 4) for v in hi], **st,
                     "deviation": _stats(dev[scan_of.get(int(i), np.zeros(0, np.int64))])})
    return rows


def _class_rows(ref: Reference, rlab: np.ndarray, slab: np.ndarray | None,
                elements: list[dict[str, Any]]) -> tuple[list[dict[str, Any]], dict[str, Any]]:
    ref_counts = np.bincount(rlab, minlength=256)
    scan_counts = np.bincount(slab.astype(np.int64), minlength=256) if slab is not None else None
    rows, num_all, den_all, unobs_all = [], 0.0, 0.0, 0.0
    for c in range(len(S3DIS)):
        els = [e for e in elements if e["class"] == c]
        if not ref_counts[c] and (scan_counts is None or not scan_counts[c]):
            continue
        obs = [e for e in els if e["completion"] is not None]
        num = sum(e["design_points"] * e["completion"] for e in obs)
        den = sum(e["design_points"] for e in obs)
        unobs = sum(e["design_points"] for e in els if e["completion"] is None)
        num_all, den_all, unobs_all = num_all + num, den_all + den, unobs_all + unobs
        n_scan = int(scan_counts[c]) if scan_counts is not None else None
        info = S3DIS.classes[c]
        rows.append({
            "class": c, "class_name": info.name, "color": list(info.color), "reference_points": int(ref_counts[c]),
            "scan_points": n_scan,
            "present": any(e["status"] in ("built", "partial") for e in els) if els else bool(n_scan),
            "elements": len(els), **{s: sum(1 for e in els if e["status"] == s) for s in ("built", "partial", "missing", "unobserved")},
            "completion_pct": round(100 * num / den, 2) if den else None,
            "unobserved_share": round(unobs / (den + unobs), 4) if den + unobs else 0.0,
        })
    overall = {"completion_pct": round(100 * num_all / den_all, 2) if den_all else None,
               "unobserved_share": round(unobs_all / (den_all + unobs_all), 4) if den_all + unobs_all else 0.0,
               "elements": len(elements),
               **{s: sum(1 for e in elements if e["status"] == s) for s in ("built", "partial", "missing", "unobserved")}}
    return rows, overall
