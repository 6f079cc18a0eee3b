"""Scan objects the design does not have: clusters of far points, and misplaced elements among them."""

from __future__ import annotations

from typing import Any

import numpy as np

from ..core.schema import IGNORE, S3DIS
from ._clusters import voxel_components

__all__ = ["extra_objects"]

_SEARCH = 5.0  # m: how far from its design place a misplaced element is looked for
_SIZE = 0.35  # relative tolerance on the footprint / height when matching a cluster to an element


def extra_objects(
    xyz: np.ndarray, labels: np.ndarray | None, far: np.ndarray, dist: np.ndarray, elements: list[dict[str, Any]],
    voxel: float = 0.1, min_points: int = 50,
) -> tuple[list[dict[str, Any]], np.ndarray]:
    """Clusters of the ``far`` scan points with at least ``min_points`` points.

    Each gets its points, centroid, bounding box, median distance to the design, majority
    class (with scan labels) and ``kind``: ``'out_of_place'`` (with ``element``: the id of a
    missing element of that class and a similar size within 5 m, and ``offset_m``) or
    ``'extra'``. Returns the clusters and a per-point cluster id (-1: none).

    Shapes:
        xyz: (n, 3); labels: (n,) or None; far, dist: (n,)
    """
    cluster = np.full(len(xyz), -1, np.int32)
    idx = np.flatnonzero(far)
    if len(idx) < min_points:
        return [], cluster
    comp = voxel_components(xyz[idx], voxel)
    sizes = np.bincount(comp)
    out: list[dict[str, Any]] = []
    used: set[int] = set()
    for c in np.argsort(-sizes):
        if sizes[c] < min_points:
            break
        members = idx[comp == c]
        p = xyz[members]
        lo, hi = p.min(0), p.max(0)
        row: dict[str, Any] = {"id": len(out), "points": int(len(members)), "centroid": [round(float(v), 3) for v in p.mean(0)],
                               "bbox_min": [round(float(v), 3) for v in lo], "bbox_max": [round(float(v), 3) for v in hi],
                               "distance_to_design_m": round(float(np.median(dist[members])), 3), "kind": "extra"}
        if labels is not None:
            lab = np.bincount(labels[members].astype(np.int64), minlength=256)
            cls = int(lab.argmax())
            row.update({"class": cls, "class_name": S3DIS.name_of(cls) if cls != IGNORE else "unlabelled",
                        "class_share": round(float(lab[cls] / len(members)), 3)})
            match = _misplaced(cls, lo, hi, elements, used)
            if match is not None:
                used.add(match["id"])
                centre = (np.asarray(match["bbox_min"]) + np.asarray(match["bbox_max"])) / 2
                row.update(kind="out_of_place", element=match["id"], element_name=match["name"],
                           offset_m=[round(float(v), 3) for v in (lo + hi) / 2 - centre])
        cluster[members] = row["id"]
        out.append(row)
    return out, cluster


def _misplaced(cls: int, lo: np.ndarray, hi: np.ndarray, elements: list[dict[str, Any]], used: set[int]) -> dict | None:
    size = hi - lo
    centre = (lo + hi) / 2
    best, best_d = None, _SEARCH
    for e in elements:
        if e["class"] != cls or e["status"] != "missing" or e["id"] in used:
            continue
        elo, ehi = np.asarray(e["bbox_min"]), np.asarray(e["bbox_max"])
        esize = ehi - elo
        foot_ok = abs(max(size[:2]) - max(esize[:2])) <= _SIZE * max(esize[:2]) + 0.1
        h_ok = abs(size[2] - esize[2]) <= _SIZE * esize[2] + 0.1
        d = float(np.linalg.norm(centre[:2] - (elo + ehi)[:2] / 2))
        if foot_ok and h_ok and d < best_d:
            best, best_d = e, d
    return best
