"""Datasets for training and evaluation: windows of catenary frames, room blocks, augmentations.

``lidarinspect.data`` reads datasets described by a manifest
(:mod:`lidarinspect.io.manifest`, written by ``lidarinspect simulate`` or by hand) or a
real S3DIS tree, and serves fixed-size samples to ``torch``:

>>> from lidarinspect.data import CatenaryWindows, RoomBlocks, augment
>>> train = CatenaryWindows("sim_out/", "train", points=512, frames_per_window=8,
...                         augment=augment.Compose([augment.RandomRotate("y"), augment.Jitter()]))  # doctest: +SKIP
>>> loader = torch.utils.data.DataLoader(train, batch_size=16, shuffle=True)                        # doctest: +SKIP
>>> for epoch in range(10): train.set_epoch(epoch); ...                                             # doctest: +SKIP

Imports only core, io and preprocess of lidarinspect (plus numpy, scipy, torch).
"""

from . import augment
from ._base import PointDataset, build_features, sample_indices
from ._source import Scene, SceneSource, as_source, field_percentile
from .augment import Compose, Jitter, RandomDropout, RandomRotate, RandomScale
from .blocks import RoomBlocks, block_edges
from .catenary import CatenaryWindows, adaptive_windows, window_starts
from .s3dis import S3DISFolder
from .samplers import CommonShareSampler
from .splits import SPLITS, assert_disjoint, scenes_for_split, split_counts, split_for_seed

__all__ = [
    "augment",
    "PointDataset",
    "CatenaryWindows",
    "RoomBlocks",
    "S3DISFolder",
    "CommonShareSampler",
    "Scene",
    "SceneSource",
    "as_source",
    "field_percentile",
    "build_features",
    "sample_indices",
    "block_edges",
    "adaptive_windows",
    "window_starts",
    "Compose",
    "RandomRotate",
    "Jitter",
    "RandomScale",
    "RandomDropout",
    "SPLITS",
    "split_for_seed",
    "scenes_for_split",
    "split_counts",
    "assert_disjoint",
]
