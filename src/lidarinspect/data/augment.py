"""Training augmentations, composable in the PyTorch Geometric manner.

An augmentation is a small object called as ``aug(points, labels, index, rng)`` that
returns ``(points, labels, index)``: ``points`` (N, C) float32 whose first three columns
are x, y, z (the geometric ones act on those only), ``labels`` (N,) and ``index`` (N,)
kept aligned with the points. Randomness comes only from ``rng`` (a
``numpy.random.Generator``), so the same generator state gives the same result. ``N``
never changes. Inputs are not modified.

>>> aug = Compose([RandomRotate(axis="z"), RandomScale(0.9, 1.1), Jitter(0.01, 0.05)])
>>> pts, lab, idx = aug(pts, lab, idx, np.random.default_rng(0))     # doctest: +SKIP

For catenary clouds made with eq. 7 (x across, y up, z along the track) the vertical
axis is 'y'; for buildings it is 'z'.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from typing import Any, ClassVar

import numpy as np

from ..core.errors import ParameterError

__all__ = ["Augmentation", "Compose", "RandomRotate", "RandomFlip", "Jitter", "RandomScale", "RandomDropout"]

_AXES = {"x": 0, "y": 1, "z": 2}
Triple = tuple[np.ndarray, np.ndarray, np.ndarray]


def _number(owner: str, name: str, value: Any, lo: float = -math.inf, hi: float = math.inf) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ParameterError(f"{owner}: {name} must be a number, got {value!r}")
    v = float(value)
    if not (math.isfinite(v) and lo <= v <= hi):
        raise ParameterError(f"{owner}: {name} must be a finite number in [{lo}, {hi}], got {value!r}")
    return v


class Augmentation:
    """Base class: subclasses list their parameters in ``params`` and implement ``forward``."""

    params: ClassVar[tuple[str, ...]] = ()

    def __call__(self, points: np.ndarray, labels: np.ndarray, index: np.ndarray, rng: np.random.Generator) -> Triple:
        points = np.asarray(points)
        if points.ndim != 2 or points.shape[1] < 3:
            raise ParameterError(f"{type(self).__name__}: points must be (N, C >= 3), got shape {points.shape}")
        if len(labels) != len(points) or len(index) != len(points):
            raise ParameterError(f"{type(self).__name__}: points, labels and index must have the same length")
        if not isinstance(rng, np.random.Generator):
            raise ParameterError(f"{type(self).__name__}: rng must be a numpy.random.Generator, got {type(rng).__name__}")
        return self.forward(points, np.asarray(labels), np.asarray(index), rng)

    def forward(self, points: np.ndarray, labels: np.ndarray, index: np.ndarray, rng: np.random.Generator) -> Triple:  # pragma: no cover
        raise NotImplementedError

    def __repr__(self) -> str:
        return f"{type(self).__name__}({', '.join(f'{p}={getattr(self, p)!r}' for p in self.params)})"


class Compose(Augmentation):
    """Apply augmentations in order; each may be any callable with the augmentation signature."""

    params = ("augmentations",)

    def __init__(self, augmentations: Iterable[Callable[..., Triple]]) -> None:
        if isinstance(augmentations, Augmentation) or not isinstance(augmentations, Iterable):
            raise ParameterError("Compose takes a list of augmentations, e.g. Compose([RandomRotate(), Jitter()])")
        self.augmentations = list(augmentations)
        for i, a in enumerate(self.augmentations):
            if not callable(a):
                raise ParameterError(f"Compose: item {i} ({a!r}) is not callable")

    def forward(self, points, labels, index, rng):  # type: ignore[no-untyped-def]
        for a in self.augmentations:
            points, labels, index = a(points, labels, index, rng)
        return points, labels, index

    def __repr__(self) -> str:
        return "Compose([" + ", ".join(repr(a) for a in self.augmentations) + "])"


class RandomRotate(Augmentation):
    """Rotate xyz about ``axis`` ('x', 'y' or 'z') by an angle uniform in [-degrees, degrees].

    The coordinate along ``axis`` is unchanged.
    """

    params = ("axis", "degrees")

    def __init__(self, axis: str = "z", degrees: float = 180.0) -> None:
        if axis not in _AXES:
            raise ParameterError(f"RandomRotate: axis must be 'x', 'y' or 'z' (the vertical axis), got {axis!r}")
        self.axis = axis
        self.degrees = _number("RandomRotate", "degrees", degrees, 0.0, 180.0)

    def forward(self, points, labels, index, rng):  # type: ignore[no-untyped-def]
        angle = math.radians(rng.uniform(-self.degrees, self.degrees))
        a = _AXES[self.axis]
        i, j = (a + 1) % 3, (a + 2) % 3  # right-handed: x->y about z, y->z about x, z->x about y
        c, s = math.cos(angle), math.sin(angle)
        out = points.copy()
        out[:, i] = c * points[:, i] - s * points[:, j]
        out[:, j] = s * points[:, i] + c * points[:, j]
        return out, labels, index


class RandomFlip(Augmentation):
    """Mirror xyz across the plane ``axis`` = 0 (negate that coordinate) with probability ``p``.

    For eq. 7 catenary clouds, ``axis='x'`` swaps the two sides of the track (a mast on the left
    becomes one on the right, the stagger zig-zag mirrors): a layout the railway builds as well.
    """

    params = ("axis", "p")

    def __init__(self, axis: str = "x", p: float = 0.5) -> None:
        if axis not in _AXES:
            raise ParameterError(f"RandomFlip: axis must be 'x', 'y' or 'z', got {axis!r}")
        self.axis = axis
        self.p = _number("RandomFlip", "p", p, 0.0, 1.0)

    def forward(self, points, labels, index, rng):  # type: ignore[no-untyped-def]
        out = points.copy()
        if rng.random() < self.p:
            out[:, _AXES[self.axis]] *= -1
        return out, labels, index


class Jitter(Augmentation):
    """Add Gaussian noise N(0, sigma²) clipped to [-clip, clip] to xyz."""

    params = ("sigma", "clip")

    def __init__(self, sigma: float = 0.01, clip: float = 0.05) -> None:
        self.sigma = _number("Jitter", "sigma", sigma, 0.0)
        self.clip = _number("Jitter", "clip", clip, 0.0)

    def forward(self, points, labels, index, rng):  # type: ignore[no-untyped-def]
        noise = np.clip(rng.normal(0.0, self.sigma, (len(points), 3)), -self.clip, self.clip)
        out = points.copy()
        out[:, :3] += noise.astype(points.dtype)
        return out, labels, index


class RandomScale(Augmentation):
    """Scale xyz by a factor uniform in [low, high] (one per axis with ``anisotropic=True``)."""

    params = ("low", "high", "anisotropic")

    def __init__(self, low: float = 0.8, high: float = 1.25, anisotropic: bool = False) -> None:
        self.low = _number("RandomScale", "low", low, 0.0)
        self.high = _number("RandomScale", "high", high, self.low)
        if self.low <= 0:
            raise ParameterError(f"RandomScale: low must be > 0, got {low!r}")
        self.anisotropic = bool(anisotropic)

    def forward(self, points, labels, index, rng):  # type: ignore[no-untyped-def]
        factor = rng.uniform(self.low, self.high, 3 if self.anisotropic else 1)
        out = points.copy()
        out[:, :3] *= factor.astype(points.dtype)
        return out, labels, index


class RandomDropout(Augmentation):
    """Drop a random share (uniform in [0, max_ratio]) of the points, as in PointNet++.

    Dropped points are replaced by copies of randomly chosen kept points (with their
    labels and indices), so ``N`` stays fixed and everything stays aligned.
    """

    params = ("max_ratio",)

    def __init__(self, max_ratio: float = 0.875) -> None:
        self.max_ratio = _number("RandomDropout", "max_ratio", max_ratio, 0.0, 0.99)

    def forward(self, points, labels, index, rng):  # type: ignore[no-untyped-def]
        n = len(points)
        drop = rng.random(n) < rng.uniform(0.0, self.max_ratio)
        kept = np.flatnonzero(~drop)
        if kept.size == 0 or kept.size == n:
            return points.copy(), labels.copy(), index.copy()
        take = np.arange(n)
        take[drop] = kept[rng.integers(0, kept.size, int(drop.sum()))]
        return points[take], labels[take], index[take]
