"""The machinery shared by :class:`CatenaryWindows` and :class:`RoomBlocks`.

A dataset is a list of *items* (a scene plus a window or block in it), built once at
construction. ``ds[i]`` draws exactly ``points`` of the item's points with a generator
seeded by ``(seed, epoch, i)``, so a sample depends on nothing else (not on worker ids,
not on the order of calls); :meth:`PointDataset.set_epoch` gives a new draw per epoch.

Sample dict (torch tensors unless noted)::

    points   float32 (N, C)   features, xyz first, relative to ``center``
    labels   int64 (N,)       255 = ignored
    index    int64 (N,)       indices into the scene's cloud as stored
    scene    str              scene id
    center   float64 (3,)     absolute coordinates of the local origin: xyz + center = absolute
    replaced bool             the item held fewer than N points, so some are repeated
    count    int              how many points the item holds (before sampling)
    part     int              which of the item's samples this is (always 0 unless ``cover``)

With ``cover=True`` (evaluation and segmentation) an item holding n > N points yields
ceil(n / N) samples instead of one: a random permutation of its points, seeded by
``(seed, epoch, item)``, cut into consecutive chunks of N (the last one topped up with other
points of the item), so every point of every item is in some sample.
"""

from __future__ import annotations

from numbers import Integral
from typing import Any

import numpy as np
import torch
from torch.utils.data import Dataset

from ..core.errors import ParameterError
from ..core.schema import IGNORE
from ..preprocess.features import BUILTIN_WIDTHS, model_features
from ..preprocess.tiling import cover_chunk
from ._source import Scene, as_source, load_scene

__all__ = ["PointDataset", "sample_indices", "build_features", "feature_fields"]

_BUILTIN = BUILTIN_WIDTHS


def check_int(owner: str, name: str, value: Any, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, Integral) or value < minimum:
        raise ParameterError(f"{owner}: {name} must be an integer >= {minimum}, got {value!r}")
    return int(value)


def feature_fields(owner: str, features: Any) -> tuple[str, ...]:
    """Validate ``features`` (names, 'xyz' first) and return the cloud fields they need."""
    if isinstance(features, str) or not all(isinstance(f, str) for f in features):
        raise ParameterError(f"{owner}: features must be a tuple of names such as ('xyz', 'rgb'), got {features!r}")
    names = tuple(features)
    if not names or names[0] != "xyz" or len(set(names)) != len(names):
        raise ParameterError(f"{owner}: features must start with 'xyz' and not repeat, got {names!r}")
    return tuple(n for n in names if n not in ("xyz", "room_xyz"))


def sample_indices(n: int, points: int, rng: np.random.Generator) -> tuple[np.ndarray, bool]:
    """``points`` indices into ``range(n)``: without replacement if n >= points, else all n plus
    random repeats, in random order. Returns (indices (points,) int64, replaced)."""
    if n >= points:
        return rng.choice(n, points, replace=False).astype(np.int64), False
    sel = np.concatenate([np.arange(n, dtype=np.int64), rng.integers(0, n, points - n)])
    rng.shuffle(sel)
    return sel, True


def build_features(
    scene: Scene, idx: np.ndarray, xyz: np.ndarray, names: tuple[str, ...],
    intensity_scale: float = 1.0, fill_missing: bool = False,
) -> np.ndarray:
    """The (m, C) float32 feature matrix for points ``idx`` of ``scene`` (``xyz`` already centred);
    see :func:`lidarinspect.preprocess.features.model_features`."""
    fields = {n: scene.fields[n][idx] for n in names if n in scene.fields}
    return model_features(names, xyz, fields, local=scene.xyz[idx], lo=scene.lo, hi=scene.hi,
                          intensity_scale=intensity_scale, fill_missing=fill_missing, where=f"scene '{scene.id}'")


class PointDataset(Dataset):
    """Base class: subclasses implement ``_prepare(scene)``, ``_index(scene) -> list of params``
    and ``_window(scene, params) -> (candidate indices, local centre (3,))``."""

    owner = "PointDataset"

    def __init__(
        self, source: Any, split: str, *, points: int, features: Any, augment: Any, seed: int,
        cache: bool, skip_unlabelled: bool, min_points: int, intensity_scale: float,
        fill_missing: bool, cover: bool = False,
    ) -> None:
        owner = self.owner
        self.source = as_source(source)
        self.split = split
        self.entries = self.source.split(split)
        self.points = check_int(owner, "points", points, 1)
        self.features = tuple(features) if not isinstance(features, str) else features
        self._need = feature_fields(owner, self.features)
        self.seed = check_int(owner, "seed", seed, 0)
        self.min_points = check_int(owner, "min_points", min_points, 1)
        if augment is not None and not callable(augment):
            raise ParameterError(f"{owner}: augment must be callable(points, labels, index, rng), got {augment!r}")
        self.augment = augment
        self.cache = bool(cache)
        self.skip_unlabelled = bool(skip_unlabelled)
        self.intensity_scale = float(intensity_scale)
        self.fill_missing = bool(fill_missing)
        self.epoch = 0
        self._scenes: dict[int, Scene] = {}
        self.cover = bool(cover)
        self._items: list[tuple[int, tuple]] = []
        self._samples: list[tuple[int, int]] = []
        self._build_items()

    def _build_items(self) -> None:
        """Index every scene's windows / blocks (items) and their samples (item, part)."""
        self._items = []
        for i in range(len(self.entries)):
            self._items.extend((i, p) for p in self._index(self._scene(i)))
        # one entry per sample: (item, part); parts > 0 only with cover
        self._samples = []
        for item, (i, params) in enumerate(self._items):
            parts = 1
            if self.cover:
                n = len(self._window(self._scene(i), params)[0])
                parts = max(1, -(-n // self.points))
            self._samples.extend((item, part) for part in range(parts))
        if not self.cache:
            self._scenes.clear()

    # -- subclass hooks ----------------------------------------------------------------
    def _required(self) -> tuple[str, ...]:
        """Fields every scene must have (features that cannot be zero-filled, plus subclass needs)."""
        return tuple(n for n in self._need if not (self.fill_missing and n in _BUILTIN))

    def _prepare(self, scene: Scene) -> None:  # pragma: no cover - abstract
        raise NotImplementedError

    def _index(self, scene: Scene) -> list[tuple]:  # pragma: no cover - abstract
        raise NotImplementedError

    def _window(self, scene: Scene, params: tuple) -> tuple[np.ndarray, np.ndarray]:  # pragma: no cover
        raise NotImplementedError

    def _extra(self, scene: Scene, params: tuple) -> dict[str, Any]:
        return {}

    # -- dataset protocol --------------------------------------------------------------
    def _scene(self, i: int) -> Scene:
        scene = self._scenes.get(i)
        if scene is None:
            if not self.cache:
                self._scenes.clear()  # keep at most one scene in memory
            scene = load_scene(self.source, self.entries[i], self._required(), self._need)
            self._prepare(scene)
            self._scenes[i] = scene
        return scene

    def set_epoch(self, epoch: int) -> None:
        """Draw other points (and augmentations) for every item from now on."""
        self.epoch = check_int(self.owner, "epoch", epoch, 0)

    def __len__(self) -> int:
        return len(self._samples)

    @property
    def scene_ids(self) -> list[str]:
        return [e.id for e in self.entries]

    def __getitem__(self, i: int) -> dict[str, Any]:
        if isinstance(i, bool) or not isinstance(i, Integral):
            raise TypeError(f"{self.owner} index must be an integer, got {type(i).__name__}")
        if not -len(self) <= i < len(self):
            raise IndexError(f"{self.owner} index {i} out of range ({len(self)} items)")
        item, part = self._samples[int(i) % len(self)]
        scene_i, params = self._items[item]
        scene = self._scene(scene_i)
        cand, center = self._window(scene, params)
        rng = np.random.default_rng([self.seed, self.epoch, item])
        if self.cover and len(cand) > self.points:
            sel, replaced = self._cover_part(len(cand), part, rng), False
        else:
            sel, replaced = sample_indices(len(cand), self.points, rng)
        idx = cand[sel]
        xyz = scene.xyz[idx] - center
        feats = build_features(scene, idx, xyz, self.features, self.intensity_scale, self.fill_missing)
        labels = scene.label[idx].astype(np.int64)
        if self.augment is not None:
            feats, labels, idx = self.augment(feats, labels, idx, rng)
        return {
            "points": torch.from_numpy(np.ascontiguousarray(feats, dtype=np.float32)),
            "labels": torch.from_numpy(np.ascontiguousarray(labels, dtype=np.int64)),
            "index": torch.from_numpy(np.ascontiguousarray(idx, dtype=np.int64)),
            "scene": scene.id,
            "center": torch.from_numpy(center + scene.offset),
            "replaced": replaced,
            "count": int(len(cand)),
            "part": part,
            **self._extra(scene, params),
        }

    def _cover_part(self, n: int, part: int, rng: np.random.Generator) -> np.ndarray:
        """Chunk ``part`` of a seeded permutation of ``range(n)``, topped up to ``points``."""
        return cover_chunk(n, self.points, part, rng)

    def labelled(self, scene: Scene) -> np.ndarray:
        return scene.label != IGNORE

    def __repr__(self) -> str:
        return (f"{type(self).__name__}(split={self.split!r}, scenes={len(self.entries)}, items={len(self._items)}, "
                f"samples={len(self)}, points={self.points}, features={self.features!r}, seed={self.seed}, "
                f"cover={self.cover})")
