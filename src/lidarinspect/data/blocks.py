"""S3DIS-style room blocks (PointNet, seed 001 §4.2.6) as a ``torch`` dataset.

Each room is cut into ``block_size`` × ``block_size`` columns in x–y (full height),
starting every ``stride`` metres, plus a last row/column that ends at the room's edge,
so that every point lies in at least one block (block edges are inclusive). Blocks with
fewer than ``min_points`` points are skipped. A sample holds exactly ``points`` points
with the features (default, PointNet's 9-dim input):

* ``xyz``: x, y relative to the block centre, z relative to the room floor (its min z);
* ``rgb``: colour / 255 (÷ 65535 for 16-bit colour);
* ``room_xyz``: (xyz - room min) / room extent, in [0, 1];

or any subset (after 'xyz') including 'intensity' and other per-point fields.
``sample["center"]`` is (block centre x, block centre y, room min z), absolute.

>>> ds = RoomBlocks("buildings/", "train")           # doctest: +SKIP
>>> ds[0]["points"].shape                            # doctest: +SKIP
torch.Size([4096, 9])
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import torch

from ..core.errors import ParameterError
from ..preprocess.tiling import block_edges
from ._base import PointDataset, check_int
from ._source import Scene

__all__ = ["RoomBlocks", "block_edges"]


class RoomBlocks(PointDataset):
    """Blocks of rooms (or any scene) sampled to ``points`` points each.

    Args:
        manifest_or_folder: a Manifest, a dataset folder / manifest path, an
            :class:`~lidarinspect.data.s3dis.S3DISFolder` or an S3DIS root folder.
        split: 'train', 'val' or 'test'.
        block_size: block edge in metres (x and y).
        stride: metres between block starts (0.5 = half-overlapping, as in PointNet).
        points: points per sample (4096); a block with fewer is sampled with replacement.
        features: any of 'xyz' (first), 'rgb', 'room_xyz', 'intensity', other fields.
        augment, seed, cache, skip_unlabelled, intensity_scale: as for CatenaryWindows
            (rotate about axis 'z' for buildings).
        min_points: blocks holding fewer points are skipped (100).
        fill_missing: a cloud without 'rgb'/'intensity' gets zeros instead of MissingField.
    """

    owner = "RoomBlocks"

    def __init__(
        self,
        manifest_or_folder: Any,
        split: str,
        block_size: float = 1.0,
        stride: float = 0.5,
        points: int = 4096,
        features: Any = ("xyz", "rgb", "room_xyz"),
        augment: Any = None,
        seed: int = 0,
        cache: bool = True,
        *,
        min_points: int = 100,
        skip_unlabelled: bool = True,
        intensity_scale: float = 1.0,
        fill_missing: bool = False,
        cover: bool = False,
    ) -> None:
        for name, value in (("block_size", block_size), ("stride", stride)):
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0 < value < math.inf:
                raise ParameterError(f"{self.owner}: {name} must be a positive number of metres, got {value!r}")
        self.block_size = float(block_size)
        self.stride = float(stride)
        check_int(self.owner, "min_points", min_points, 1)
        super().__init__(
            manifest_or_folder, split, points=points, features=features, augment=augment,
            seed=seed, cache=cache, skip_unlabelled=skip_unlabelled, min_points=min_points,
            intensity_scale=intensity_scale, fill_missing=fill_missing, cover=cover,
        )

    def _prepare(self, scene: Scene) -> None:
        order = np.argsort(scene.xyz[:, 0], kind="stable")
        scene.extra["order"] = order
        scene.extra["xs"] = scene.xyz[order, 0]

    def _index(self, scene: Scene) -> list[tuple]:
        order, xs = scene.extra["order"], scene.extra["xs"]
        x0, x1 = block_edges(scene.lo[0], scene.hi[0], self.block_size, self.stride)
        y0, y1 = block_edges(scene.lo[1], scene.hi[1], self.block_size, self.stride)
        lo = np.searchsorted(xs, x0, "left")
        hi = np.searchsorted(xs, x1, "right")
        labelled = self.labelled(scene)
        items = []
        for xa, xb, a, b in zip(x0, x1, lo, hi, strict=True):
            strip = order[a:b]
            ys = np.sort(scene.xyz[strip, 1])
            count = np.searchsorted(ys, y1, "right") - np.searchsorted(ys, y0, "left")
            keep = count >= self.min_points
            if self.skip_unlabelled:
                yl = np.sort(scene.xyz[strip[labelled[strip]], 1])
                keep &= (np.searchsorted(yl, y1, "right") - np.searchsorted(yl, y0, "left")) > 0
            items.extend((int(a), int(b), float(xa), float(xb), float(ya), float(yb))
                         for ya, yb in zip(y0[keep], y1[keep], strict=True))
        return items

    def _window(self, scene: Scene, params: tuple) -> tuple[np.ndarray, np.ndarray]:
        a, b, xa, xb, ya, yb = params
        strip = scene.extra["order"][a:b]
        y = scene.xyz[strip, 1]
        cand = strip[(y >= ya) & (y <= yb)]
        return cand, np.array([(xa + xb) / 2, (ya + yb) / 2, scene.lo[2]])

    def _extra(self, scene: Scene, params: tuple) -> dict[str, Any]:
        _, _, xa, xb, ya, yb = params
        off = scene.offset
        return {"bounds": torch.tensor([xa + off[0], ya + off[1], xb + off[0], yb + off[1]], dtype=torch.float64)}

    def blocks(self) -> list[tuple[str, float, float, float, float]]:
        """(scene id, x0, y0, x1, y1) of every item, in local coordinates of its scene."""
        return [(self.entries[s].id, p[2], p[4], p[3], p[5]) for s, p in self._items]
