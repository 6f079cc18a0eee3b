"""Per-element completion from the height profile of covered and observable design points.

An element's design points are cut into horizontal bins of ``bin_height``. A bin is
*present* when at least ``bin_present`` of its observable points (and 2 points) are covered
by scan points, *absent* when it has ≥ 3 observable points and is not present, and
*unobserved* otherwise. Elements are built bottom-up (a wall rises in courses), so the built
height is the bottom of the lowest absent bin above the highest present bin — or the
element's top when fewer than ``absent_bins`` bins above the highest present bin were seen
absent (the scanner did not look higher, so a complete wall whose top is out of the field of
view stays complete; one thin band at the edge of what was seen, a few mislabelled points
short of present, is no evidence that the rest is missing).
Completion = share of the element's design points (= of its surface area) below the built
height. Without observability (no trajectory) every point counts as observable, which makes
the built height the top of the highest present bin.

Status: ``missing`` (completion < ``missing_below``), ``built`` (≥ ``built_above``),
``partial`` in between, ``unobserved`` (fewer than ``min_observable`` observable points).
"""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["element_status"]


def _bins(z: np.ndarray, height: float) -> tuple[np.ndarray, np.ndarray]:
    lo = float(z.min())
    n = max(1, int(np.ceil((float(z.max()) - lo) / height + 1e-9)))
    b = np.minimum(((z - lo) / height).astype(np.int64), n - 1)
    return b, lo + height * np.arange(n + 1)


def element_status(
    z: np.ndarray, covered: np.ndarray, seen: np.ndarray, *, bin_height: float, bin_present: float = 0.25,
    built_above: float = 0.95, missing_below: float = 0.05, min_observable: int = 20, absent_bins: int = 2,
) -> dict[str, Any]:
    """Completion and status of one element from its design points (see the module doc).

    Shapes:
        z, covered, seen: (n,) — height, covered by scan points, observable
    """
    n = len(z)
    seen = seen | covered
    row: dict[str, Any] = {"design_points": int(n), "covered_points": int(covered.sum()), "observable_points": int(seen.sum())}
    row["coverage"] = round(float(covered.mean()), 4) if n else 0.0
    row["observed_share"] = round(float(seen.mean()), 4) if n else 0.0
    if n == 0 or seen.sum() < min_observable:
        row.update(status="unobserved", completion=None, built_height=None)
        return row
    b, edges = _bins(z, bin_height)
    nb = len(edges) - 1
    cov_b = np.bincount(b, weights=covered, minlength=nb)
    obs_b = np.bincount(b, weights=seen, minlength=nb)
    present = (cov_b >= 2) & (cov_b >= bin_present * obs_b)
    absent = (obs_b >= 3) & ~present
    hp = int(np.flatnonzero(present).max()) if present.any() else -1
    above = np.flatnonzero(absent[hp + 1 :]) + hp + 1
    if hp >= 0 and len(above) < absent_bins:
        above = above[:0]
    if hp < 0 and not len(above):
        row.update(status="unobserved", completion=None, built_height=None)
        return row
    cut = float(edges[above.min()]) if hp >= 0 and len(above) else (float(edges[0]) if hp < 0 else float(edges[-1]) + 1.0)
    completion = 0.0 if hp < 0 else (float(np.mean(z < cut)) if len(above) else 1.0)
    status = "missing" if completion < missing_below else ("built" if completion >= built_above else "partial")
    row.update(status=status, completion=round(completion, 4),
               built_height=round(min(cut, float(z.max())) - float(z.min()), 4))
    return row
