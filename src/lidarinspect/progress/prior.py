"""The design as a prior on the model's scan labels (scan-vs-BIM segmentation).

The indoor model labels each scan point from its neighbourhood alone, and flat vertical faces
look alike: a column's face is often called wall (the shipped model's column IoU is ~27 %),
which makes a built column look partial. After registration the design says which classes
can be near each point, so :func:`design_prior_labels` combines the two by Bayes' rule:

    label = argmax_c  mean log p_model(c | point) + log prior(c)

with prior(c) = 1 for the classes of the design points within ``tolerance`` of the point and
1 / ``odds`` for every other class (points with no design point that near keep the model's
label). The model still decides between the design's classes where several meet (a column
against a wall, a board on a wall) and overrules the design where it is more than ``odds``
times surer of another class; only points within ``tolerance`` of a design surface are
touched, so unplanned objects away from the design keep the model's labels (extras and
out-of-place elements are found as before). An element that is not built gets scan points that
near only where it touches what is built (a missing wall's end on its column); the
comparison's attribution margin (:class:`.compare.CompareOptions` ``margin``) keeps those from
covering it. With the prior the labels near the design follow the design unless the model is
sure: the indoor model matters less there, so its own figures are reported beside these.

Shapes: scan_xyz (n, 3) design coordinates; logp (n, K) summed log-probabilities over
``votes`` (n,) samples (:class:`lidarinspect.segment.Prediction`) → (n,) uint8 labels.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..core.errors import ParameterError, PointCloudError
from ..core.schema import IGNORE
from .reference import Reference

__all__ = ["DEFAULT_ODDS", "design_prior_labels"]

#: prior odds of the design's classes near a point against any other class, chosen on seeds 9211
#: and 9212 (not the benchmark's 9201 / 9202) from 10, 30 and 100: worst completion error of a
#: column 10.0, 8.6 and 0.0 pp over five cases, missing-element recall 0.994, 0.994 and 0.988
DEFAULT_ODDS = 100.0


def design_prior_labels(scan_xyz: Any, logp: Any, votes: Any, class_ids: Any, ref: Reference, *,
                        odds: float = DEFAULT_ODDS, tolerance: float = 0.05) -> np.ndarray:
    """Model labels with the design's classes near each point ``odds`` times as likely a priori
    (see the module doc). ``class_ids`` (K,): the schema id of each column of ``logp``."""
    from scipy.spatial import cKDTree

    if not odds >= 1 or not tolerance > 0:
        raise ParameterError(f"need odds >= 1 and tolerance > 0, got {odds}, {tolerance}")
    xyz = np.asarray(scan_xyz, np.float64)
    lp = np.asarray(logp, np.float64)
    v = np.asarray(votes).reshape(-1)
    ids = np.asarray(class_ids, np.int64).reshape(-1)
    if xyz.ndim != 2 or xyz.shape[1] != 3 or lp.shape != (len(xyz), len(ids)) or len(v) != len(xyz):
        raise PointCloudError(f"need scan_xyz (n, 3), logp (n, {len(ids)}) and votes (n,), got shapes "
                              f"{xyz.shape}, {lp.shape}, {v.shape}")
    rlab = np.asarray(ref.cloud.label, np.int64)
    column = np.full(256, -1, np.int64)
    column[ids] = np.arange(len(ids))
    mean = lp / np.maximum(v, 1)[:, None]
    cand = np.zeros(mean.shape, bool)
    for c in np.unique(rlab):  # every class with a design point that near (not only the nearest few)
        if column[c] >= 0 and len(xyz):  # a design class the model does not know cannot be favoured
            dc, _ = cKDTree(ref.cloud.points[rlab == c]).query(xyz, distance_upper_bound=tolerance, workers=-1)
            cand[:, column[c]] = np.isfinite(dc)
    has = cand.any(1)
    mean[has] += np.where(cand[has], 0.0, -np.log(odds))
    labels = ids[np.argmax(mean, axis=1)] if len(xyz) else np.zeros(0, np.int64)
    return np.where(v > 0, labels, IGNORE).astype(np.uint8)
