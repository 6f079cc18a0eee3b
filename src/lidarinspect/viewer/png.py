"""Static pictures of clouds coloured by class (matplotlib, imported lazily).

``render_png(cloud, path, view=...)`` draws one or more panels:

- ``"yz"``: the seed-000 D1 overview — lateral/height across the track (x–y of eq. 7) is
  not what D1 shows; D1 shows the y–z plane (height over travel distance), so ``"yz"``
  plots z (along the track) horizontally and y (height) vertically;
- ``"xy"``: a cross-section (eq. 7 x lateral, y up), the scanner's own view;
- ``"top"``: plan view (x horizontal, y vertical), for buildings (z up);
- ``"3d"``: an oblique 3D scatter; for eq. 7 clouds (``up="y"``) it shows a detail
  section of ``detail_m`` metres along the track around the first pole (seed 000 D2).

Points are coloured by ``label`` through the cloud's schema (255 grey) and a legend lists
the classes present with their point counts.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..core._atomic import atomic_path
from ..core.errors import MissingField, ParameterError
from ..core.pointcloud import PointCloud

__all__ = ["render_png"]

_AXES = {"yz": (2, 1, "z: along track (m)", "y: height (m)"), "xy": (0, 1, "x: lateral (m)", "y: height (m)"),
         "top": (0, 1, "x (m)", "y (m)"), "xz": (0, 2, "x (m)", "z (m)")}


def render_png(
    cloud: PointCloud,
    path: str | Path,
    views: Sequence[str] = ("yz", "3d"),
    title: str | None = None,
    max_points: int = 400_000,
    up: str = "y",
    seed: int = 0,
    point_size: float = 0.6,
    detail_m: float = 30.0,
) -> Path:
    """Write a PNG of ``cloud`` coloured by class; returns the path.

    Args:
        views: panels to draw, from ``"yz"``, ``"xy"``, ``"top"``, ``"xz"``, ``"3d"``.
        max_points: random subsample for drawing (the legend counts all points).
        up: the vertical axis for the 3D panel (``"y"`` for eq. 7 clouds, ``"z"`` for buildings).
    """
    cloud.require("label")
    if cloud.schema is None:
        raise MissingField("render_png needs a class schema for the colours; read with --schema", cloud.source)
    bad = [v for v in views if v not in _AXES and v != "3d"]
    if bad or not views:
        raise ParameterError(f"unknown view(s) {bad}; choose from {sorted(_AXES) + ['3d']}")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rng = np.random.default_rng(seed)
    n = len(cloud)
    idx = np.sort(rng.choice(n, max_points, replace=False)) if n > max_points else np.arange(n)
    pts = cloud.points[idx]
    labels = cloud.fields["label"][idx]
    colors = cloud.schema.label_colors(labels).astype(np.float32) / 255.0
    fig = plt.figure(figsize=(7 * len(views), 5.5), dpi=110)
    for k, view in enumerate(views):
        if view == "3d":
            ax: Any = fig.add_subplot(1, len(views), k + 1, projection="3d")
            order = (0, 2, 1) if up == "y" else (0, 1, 2)
            sel = _detail(pts, labels, cloud, detail_m) if up == "y" else slice(None)
            ax.scatter(*(pts[sel, i] for i in order), c=colors[sel], s=point_size * 3, depthshade=False, linewidths=0)
            ax.set_xlabel("x"), ax.set_ylabel("z" if up == "y" else "y"), ax.set_zlabel(up)
            _equal_3d(ax, pts[sel][:, list(order)])
        else:
            a, b, xl, yl = _AXES[view]
            ax = fig.add_subplot(1, len(views), k + 1)
            ax.scatter(pts[:, a], pts[:, b], c=colors, s=point_size, linewidths=0)
            ax.set_xlabel(xl), ax.set_ylabel(yl)
            if view != "yz":
                ax.set_aspect("equal", adjustable="datalim")
        ax.set_title(view)
    counts = cloud.schema.histogram(cloud.fields["label"])
    handles = [
        plt.Line2D([], [], marker="o", ls="", color=np.array(c.color) / 255.0, label=f"{c.name} ({counts[c.name]:,})")
        for c in cloud.schema.classes if counts[c.name]
    ]
    if counts.get("unlabelled"):
        handles.append(plt.Line2D([], [], marker="o", ls="", color=(0.78, 0.78, 0.78), label=f"unlabelled ({counts['unlabelled']:,})"))
    fig.legend(handles=handles, loc="lower center", ncol=min(len(handles), 5), frameon=False)
    fig.suptitle(title or f"{Path(str(cloud.source or 'cloud')).name}: {n:,} points")
    fig.tight_layout(rect=(0, 0.08, 1, 0.95))
    path = Path(path)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png")
    plt.close(fig)
    return path


def _detail(pts: np.ndarray, labels: np.ndarray, cloud: PointCloud, length: float) -> np.ndarray:
    """Points within ``length`` metres along z around the first pole (or the start)."""
    z = pts[:, 2]
    names = cloud.schema.names if cloud.schema else []
    pole = names.index("pole") if "pole" in names else None
    centre = float(np.median(z[labels == pole][:50])) if pole is not None and np.any(labels == pole) else float(z.min()) + length / 2
    return np.abs(z - centre) <= length / 2


def _equal_3d(ax: Any, pts: np.ndarray) -> None:
    lo, hi = pts.min(0), pts.max(0)
    ax.set_box_aspect(tuple(np.maximum(hi - lo, 1e-3)))
