"""Datasets and loaders from a :class:`TrainConfig`: source, schema, features, augmentation, class weights.

``data`` is read as (in this order, unless ``data_kind`` forces one): a dataset folder with
``manifest.json`` or a manifest file, an S3DIS root (``Area_*``), or a plain folder of
labelled clouds. For a plain folder every ``.las/.laz/.ply/.pcd/.npy`` file (recursively,
``*.frames.*`` excluded) becomes a scene of an in-memory :class:`Manifest` (kind 'custom'),
its split decided by :func:`split_for_name` — a SHA-256 of the file's relative path — so a
file keeps its split whatever else is in the folder.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch.utils.data import DataLoader

from ..core.errors import ParameterError, ReadError, SchemaMismatch
from ..core.schema import IGNORE, ClassSchema, get_schema
from ..data import (
    CatenaryWindows,
    PointDataset,
    RoomBlocks,
    S3DISFolder,
    as_source,
    field_percentile,
)
from ..data import augment as aug
from ..data.samplers import CommonShareSampler
from ..io import read as read_cloud
from ..io.manifest import MANIFEST_NAME, SPLITS, Manifest, SceneEntry
from .config import TrainConfig, parse_augment

__all__ = ["DataBundle", "build_data", "make_loader", "folder_manifest", "split_for_name",
           "build_augment", "inverse_frequency_weights", "loader_generator"]

CLOUD_EXTENSIONS = (".las", ".laz", ".ply", ".pcd", ".npy")
DEFAULT_FEATURES = {"windows": ("xyz",), "blocks": ("xyz", "rgb", "room_xyz")}


def split_for_name(name: str, ratios: Any = (0.7, 0.15, 0.15)) -> str:
    """'train', 'val' or 'test' for a file name: the first split whose cumulative share of
    ``ratios`` exceeds ``u = sha256(name)[:8] / 2**64``. Stable across runs and machines."""
    shares = np.asarray(ratios, dtype=float)
    u = int.from_bytes(hashlib.sha256(name.encode("utf-8")).digest()[:8], "big") / 2**64
    cum = np.cumsum(shares / shares.sum())
    return SPLITS[min(int(np.searchsorted(cum, u, side="right")), 2)]


def folder_manifest(folder: str | Path, schema: str | None = None, ratios: Any = (0.7, 0.15, 0.15)) -> Manifest:
    """An in-memory manifest of every labelled cloud file under ``folder`` (see the module doc)."""
    root = Path(folder)
    files = sorted(p for p in root.rglob("*") if p.is_file() and p.suffix.lower() in CLOUD_EXTENSIONS
                   and ".frames." not in p.name.lower() and not p.name.startswith("."))
    if not files:
        raise ReadError(f"no labelled point clouds ({', '.join(CLOUD_EXTENSIONS)}) in this folder", root)
    if schema is None:
        schema = getattr(read_cloud(files[0]).schema, "name", None)
        if schema is None:
            raise ParameterError(f"config field 'schema': {files[0]} names no class schema; give one (e.g. catenary, s3dis)")
    get_schema(schema)
    scenes = []
    for p in files:
        rel = p.relative_to(root).as_posix()
        scenes.append(SceneEntry(rel.rsplit(".", 1)[0], rel, split_for_name(rel, ratios)))
    return Manifest("custom", schema, scenes, {"name": "lidarinspect.train folder"}, root=root)


def open_source(cfg: TrainConfig) -> tuple[Any, str]:
    """(scene source, 'manifest' | 's3dis' | 'folder') for ``cfg.data``."""
    path = Path(cfg.data)
    if not path.exists():
        raise ReadError("no such dataset folder or manifest (config field 'data')", path)
    kind = cfg.data_kind
    if kind == "auto":
        if path.is_file() or (path / MANIFEST_NAME).is_file():
            kind = "manifest"
        elif path.name.startswith("Area_") or any(path.glob("Area_*")):
            kind = "s3dis"
        else:
            kind = "folder"
    if kind == "manifest":
        return as_source(path), kind
    if kind == "s3dis":
        return S3DISFolder(path, test_area=cfg.test_area, val_area=cfg.val_area, cache_dir=cfg.s3dis_cache), kind
    if not path.is_dir():
        raise ReadError("data_kind 'folder' needs a folder of labelled clouds", path)
    return folder_manifest(path, cfg.schema, cfg.split_ratios), kind


def build_augment(cfg: TrainConfig, axis: str) -> aug.Compose | None:
    """``cfg.augment`` names → a Compose of :mod:`lidarinspect.data.augment` objects (None if empty)."""
    items = []
    for spec in cfg.augment:
        cls_name, kwargs = parse_augment(spec)
        if cls_name == "RandomRotate":
            kwargs.setdefault("axis", axis)
        try:
            items.append(getattr(aug, cls_name)(**kwargs))
        except TypeError as exc:
            raise ParameterError(f"config field 'augment': {spec!r}: {exc}") from None
    return aug.Compose(items) if items else None


@dataclass
class DataBundle:
    """What a run trains on, plus the parts of the checkpoint contract the data decides."""

    source: Any
    source_kind: str
    schema: ClassSchema
    dataset: str
    features: tuple[str, ...]
    train: PointDataset
    val: PointDataset | None
    normalization: dict[str, Any] = field(default_factory=dict)
    description: dict[str, Any] = field(default_factory=dict)


def _schema_of(source: Any, cfg: TrainConfig) -> ClassSchema:
    schema = get_schema(source.schema)
    if cfg.schema is not None and get_schema(cfg.schema).names != schema.names:
        raise SchemaMismatch(f"config field 'schema' is '{cfg.schema}' but the dataset uses '{schema.name}'", cfg.data)
    return schema


def scene_label_rules(source: Any, splits: Any = SPLITS) -> dict[str, list[str]]:
    """Scene ids of a catenary manifest's ``splits`` by the simulated LMS511's label rule (scenes
    written before the rule existed count as ``"nearest"``); empty for other data."""
    rules: dict[str, list[str]] = {}
    if source.kind != "catenary":
        return rules
    for split in splits:
        for e in source.split(split):
            meta = getattr(e, "meta", None)
            if isinstance(meta, dict):
                rules.setdefault(str(meta.get("label_rule", "nearest")), []).append(e.id)
    return rules


def _label_rule(source: Any, where: Path) -> str | None:
    """The one label rule of a catenary manifest's scenes; refuses a manifest that mixes rules."""
    rules = scene_label_rules(source)
    if len(rules) > 1:
        seen = "; ".join(f"{r}: {', '.join(ids[:3])}{' …' if len(ids) > 3 else ''}" for r, ids in sorted(rules.items()))
        raise ParameterError(f"{where}: its scenes were simulated with different label rules ({seen}); "
                             "simulate each rule into its own folder")
    return next(iter(rules), None)

def build_data(cfg: TrainConfig) -> DataBundle:
    """Open the data of ``cfg`` and build the train (augmented) and validation datasets."""
    source, source_kind = open_source(cfg)
    schema = _schema_of(source, cfg)
    dataset = cfg.dataset
    if dataset == "auto":
        catenary = source.kind == "catenary" or (source.kind == "custom" and schema.name == "catenary")
        dataset = "windows" if catenary else "blocks"
    features = tuple(cfg.features) if cfg.features is not None else DEFAULT_FEATURES[dataset]
    axis = cfg.rotate_axis if cfg.rotate_axis != "auto" else ("y" if dataset == "windows" else "z")
    if not source.split("train"):
        raise ParameterError(f"the dataset {cfg.data} has no 'train' scenes; check its splits (split_ratios)")

    recenter = cfg.recenter if cfg.recenter != "auto" else ("travel" if source.kind == "catenary" else "centroid")

    def make(split: str, augment: Any, cover: bool = False) -> PointDataset:
        common = {"points": cfg.points, "features": features, "augment": augment, "seed": cfg.seed,
                  "cache": cfg.cache, "intensity_scale": cfg.intensity_scale, "cover": cover}
        if dataset == "windows":
            return CatenaryWindows(source, split, frames_per_window=cfg.frames_per_window,
                                   stride=cfg.window_stride, recenter=recenter,
                                   adaptive=cfg.adaptive_windows, moving=cfg.moving_windows and not cover,
                                   **common)
        return RoomBlocks(source, split, block_size=cfg.block_size, stride=cfg.block_stride, **common)

    train = make("train", build_augment(cfg, axis))
    if len(train) == 0:
        raise ParameterError("the 'train' split yields no samples (every window/block unlabelled or too small)")
    val = make(cfg.val_split, None, cover=True) if source.split(cfg.val_split) else None
    if val is not None and len(val) == 0:
        val = None
    if dataset == "windows":
        norm = {"dataset": "CatenaryWindows", "recenter": recenter, "frames_per_window": cfg.frames_per_window,
                "stride": cfg.window_stride or cfg.frames_per_window, "adaptive": cfg.adaptive_windows,
                "frame_spacing_m": train.frame_spacing()}
    else:
        norm = {"dataset": "RoomBlocks", "recenter": "block centre in x, y; room floor (min z) in z",
                "block_size": cfg.block_size, "stride": cfg.block_stride}
    norm.update({"rgb": "divided by 255 (uint8) or 65535 (uint16)", "room_xyz": "(xyz - scene min) / scene extent",
                 "intensity_scale": cfg.intensity_scale, "rotate_axis": axis})
    if "intensity" in features:  # the raw scale it was trained on, checked when it segments (FieldScaleMismatch)
        p99 = field_percentile(source, "train", "intensity")
        if p99 is not None:
            norm["intensity_p99"] = p99
    root = getattr(source, "root", None)
    where = Path(cfg.data) if source_kind != "manifest" or root is None else Path(root) / MANIFEST_NAME
    description = {
        "path": str(where.resolve()), "source": source_kind, "kind": source.kind, "schema": schema.name,
        "dataset": dataset, "val_split": cfg.val_split if val is not None else None,
        "scenes": {s: [e.id for e in source.split(s)] for s in SPLITS},
    }
    rule = _label_rule(source, where)
    if rule is not None:
        description["label_rule"] = rule
    return DataBundle(source, source_kind, schema, dataset, features, train, val, norm, description)


def inverse_frequency_weights(ds: PointDataset, num_classes: int, power: float = 1.0) -> torch.Tensor:
    """Class weights ``(total / (K_present * count_c)) ** power`` from every labelled point of the
    split's scenes (255 ignored); classes absent from the split get weight 0. ``power`` 0.5 is the
    softer 'sqrt-inverse-frequency' (a class 100× rarer weighs 10× more, not 100×)."""
    counts = np.zeros(num_classes, dtype=np.int64)
    for i in range(len(ds.entries)):
        label = ds._scene(i).label  # the scene as the dataset loaded it
        counts += np.bincount(label[label != IGNORE].astype(np.int64), minlength=num_classes)[:num_classes]
    present = counts > 0
    if not present.any():
        raise ParameterError("class_weights 'inverse-frequency': the train split has no labelled points")
    weights = np.zeros(num_classes)
    weights[present] = (counts.sum() / (present.sum() * counts[present])) ** float(power)
    return torch.tensor(weights, dtype=torch.float32)


def loader_generator(seed: int, epoch: int) -> torch.Generator:
    """The shuffling generator of one epoch: a function of (seed, epoch) alone, so a resumed run
    shuffles exactly as an uninterrupted one."""
    g = torch.Generator()
    g.manual_seed(int(np.random.SeedSequence([seed, epoch, 0x7A1]).generate_state(1, np.uint64)[0]))
    return g


def make_loader(ds: PointDataset, cfg: TrainConfig, shuffle: bool, epoch: int = 0,
                sampler: CommonShareSampler | None = None) -> DataLoader:
    """A DataLoader over ``ds`` (shuffled with :func:`loader_generator` when ``shuffle``); with a
    ``sampler`` (``cfg.common_share`` < 1), the samples it draws for ``epoch``, in its order."""
    if sampler is not None:
        sampler.set_epoch(epoch)
        return DataLoader(ds, batch_size=cfg.batch_size, sampler=sampler, num_workers=cfg.num_workers, drop_last=False)
    return DataLoader(ds, batch_size=cfg.batch_size, shuffle=shuffle, num_workers=cfg.num_workers,
                      generator=loader_generator(cfg.seed, epoch) if shuffle else None, drop_last=False)


def epoch_sampler(ds: PointDataset, cfg: TrainConfig, num_classes: int,
                  previous: CommonShareSampler | None) -> CommonShareSampler | None:
    """The training sampler of an epoch (None: every sample, shuffled): built once, or after every
    :meth:`~PointDataset.set_epoch` with moving windows (their windows change per epoch)."""
    if cfg.common_share >= 1:
        return None
    if previous is not None and not cfg.moving_windows:
        return previous
    return CommonShareSampler(ds, cfg.common_share, num_classes, seed=cfg.seed)
