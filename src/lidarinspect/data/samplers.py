"""Which samples a training epoch draws: every one, or only a share of the "common" windows.

Most windows of a catenary survey hold nothing but the two wires (52 % of the 0.5 km training
scenes' 300-point windows: spans between droppers and masts), which a model labels right after a
few epochs (IoU > 99 %), while the errors sit at the masts (arms, cantilever, insulator, pole) and
droppers. :class:`CommonShareSampler` draws every window that holds a rarer class, and a fresh random
``share`` of the others, each epoch: the same steps then see the hard windows more often.

A class is *common* when it holds at least ``COMMON_CLASS_SHARE`` of the split's labelled points
(the contact and catenary wires: 50 % and 26 %; the pole, 12 %, is not); a sample is common when
every labelled point of its window or block is of a common class.

>>> sampler = CommonShareSampler(train, share=0.25, num_classes=8, seed=0)   # doctest: +SKIP
>>> sampler.set_epoch(3); loader = DataLoader(train, batch_size=16, sampler=sampler)  # doctest: +SKIP
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
from torch.utils.data import Sampler

from ..core.errors import ParameterError
from ..core.schema import IGNORE
from ._base import PointDataset

__all__ = ["COMMON_CLASS_SHARE", "CommonShareSampler", "sample_class_counts", "common_samples"]

#: a class holding at least this share of a split's labelled points is common
COMMON_CLASS_SHARE = 0.2


def sample_class_counts(ds: PointDataset, num_classes: int) -> np.ndarray:
    """(S, K) int64: labelled points of each class in each sample's window or block (255 ignored).

    Shapes: S = ``len(ds)``, K = ``num_classes``.
    """
    per_item = np.zeros((len(ds._items), num_classes), dtype=np.int64)
    for item, (scene_i, params) in enumerate(ds._items):
        scene = ds._scene(scene_i)
        label = scene.label[ds._window(scene, params)[0]].astype(np.int64)
        per_item[item] = np.bincount(label[(label != IGNORE) & (label < num_classes)], minlength=num_classes)
    return per_item[np.array([item for item, _ in ds._samples], dtype=np.int64)].reshape(len(ds), num_classes)


def common_samples(counts: np.ndarray, min_share: float = COMMON_CLASS_SHARE) -> tuple[np.ndarray, np.ndarray]:
    """(common classes (K,) bool, common samples (S,) bool) of a :func:`sample_class_counts` table.
    A sample with no labelled point is not common (it is never dropped)."""
    totals = counts.sum(0)
    common = totals >= min_share * max(int(totals.sum()), 1)
    held = counts > 0
    return common, held.any(1) & ~(held & ~common).any(1)


class CommonShareSampler(Sampler[int]):
    """Every sample holding a rarer class, plus ``share`` of the common ones drawn afresh per epoch.

    The draw and the order are functions of ``(seed, epoch)`` alone (:meth:`set_epoch`), so a
    resumed run draws as an uninterrupted one. ``share`` 1 draws every sample (shuffled).
    """

    def __init__(self, ds: PointDataset, share: float, num_classes: int, seed: int = 0, epoch: int = 0) -> None:
        if not 0 < share <= 1:
            raise ParameterError(f"CommonShareSampler: share must be in (0, 1], got {share!r}")
        self.share = float(share)
        self.seed = int(seed)
        self.epoch = int(epoch)
        self.common_classes, common = common_samples(sample_class_counts(ds, num_classes))
        self._rare = np.flatnonzero(~common)
        self._common = np.flatnonzero(common)
        self._take = int(round(self.share * len(self._common)))

    def set_epoch(self, epoch: int) -> None:
        self.epoch = int(epoch)

    def __len__(self) -> int:
        return len(self._rare) + self._take

    def __iter__(self) -> Iterator[int]:
        rng = np.random.default_rng([self.seed, self.epoch, 0xC0])
        drawn = rng.choice(self._common, self._take, replace=False) if self._take else self._common[:0]
        order = rng.permutation(np.concatenate([self._rare, drawn]))
        return iter(order.tolist())

    def __repr__(self) -> str:
        return (f"CommonShareSampler(share={self.share}, rare={len(self._rare)}, common={len(self._common)}, "
                f"epoch={self.epoch})")
