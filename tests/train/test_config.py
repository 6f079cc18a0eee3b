"""TrainConfig: types, defaults, unknown fields, TOML files, augmentation names, folder splits."""

import dataclasses

import numpy as np
import pytest

from lidarinspect import io
from lidarinspect.core import PointCloud
from lidarinspect.core.errors import ParameterError, ReadError
from lidarinspect.data import augment as aug
from lidarinspect.train import TrainConfig, load_config
from lidarinspect.train._data import build_augment, folder_manifest, split_for_name
from lidarinspect.train.config import parse_augment


def test_defaults_and_round_trip():
    cfg = TrainConfig(data="ds")
    assert cfg.model == "robotnet" and cfg.scheduler == "cosine" and cfg.class_weights == "none"
    assert cfg.regularizer_weight == 1e-3 and cfg.num_workers == 0 and cfg.seed == 0
    again = TrainConfig.from_dict(cfg.to_dict())
    assert again == cfg
    assert TrainConfig.from_dict(cfg.to_dict(), epochs=3).epochs == 3


def test_unknown_field_is_named_with_a_suggestion():
    with pytest.raises(ParameterError, match="unknown config field 'epoch'.*did you mean 'epochs'"):
        TrainConfig.from_dict({"data": "ds", "epoch": 3})
    with pytest.raises(ParameterError, match="'flux_capacitor'"):
        TrainConfig.from_dict({"data": "ds", "flux_capacitor": 1})


@pytest.mark.parametrize(
    "field, value",
    [("epochs", "ten"), ("epochs", 2.5), ("epochs", True), ("lr", "fast"), ("lr", float("nan")),
     ("cache", 1), ("model", 3), ("augment", [1]), ("model_kwargs", [1, 2]), ("patience", "3")],
)
def test_wrong_type_names_the_field(field, value):
    with pytest.raises(ParameterError, match=f"config field '{field}'"):
        TrainConfig.from_dict({"data": "ds", field: value})


@pytest.mark.parametrize(
    "field, value",
    [("epochs", 0), ("batch_size", 0), ("lr", 0.0), ("scheduler", "linear"), ("class_weights", "median"),
     ("features", ["rgb", "xyz"]), ("split_ratios", [1.0, 0.0]), ("device", "tpu"), ("patience", 0),
     ("val_split", "train"), ("rotate_axis", "w"), ("intensity_scale", 0.0), ("common_share", 0.0),
     ("common_share", 1.5)],
)
def test_out_of_range_names_the_field(field, value):
    with pytest.raises(ParameterError, match=f"'{field}'"):
        TrainConfig.from_dict({"data": "ds", field: value})


def test_numbers_and_lists_are_coerced():
    cfg = TrainConfig.from_dict({"data": "ds", "lr": 1, "features": "xyz,intensity", "split_ratios": "0.8,0.1,0.1",
                                 "augment": "rotate;jitter:sigma=0.02,clip=0.04"})
    assert cfg.lr == 1.0 and isinstance(cfg.lr, float)
    assert cfg.features == ["xyz", "intensity"] and cfg.split_ratios == [0.8, 0.1, 0.1]
    assert cfg.augment == ["rotate", "jitter:sigma=0.02,clip=0.04"]
    assert TrainConfig(data="ds", features=["xyz,rgb", "room_xyz"]).features == ["xyz", "rgb", "room_xyz"]


def test_unknown_model_and_model_option():
    with pytest.raises(ParameterError, match="config field 'model': unknown model 'resnet'.*robotnet"):
        TrainConfig(data="ds", model="resnet")
    with pytest.raises(ParameterError, match="config field 'model_kwargs'.*'kk'"):
        TrainConfig(data="ds", model="robotnet", model_kwargs={"kk": 3})
    assert TrainConfig(data="ds", model="robotnet", model_kwargs={"k": 8}).model_kwargs == {"k": 8}


def test_data_is_required():
    with pytest.raises(ParameterError, match="'data' is required"):
        TrainConfig()


def test_every_field_has_a_type_the_checker_knows():
    for f in dataclasses.fields(TrainConfig):
        TrainConfig.from_dict({"data": "ds", f.name: getattr(TrainConfig(data="ds"), f.name)})


def test_toml_file_and_overrides(tmp_path):
    path = tmp_path / "train.toml"
    path.write_text('data = "sim/"\nmodel = "pointnet"\nepochs = 4\nlr = 5e-4\nscheduler = "step"\n'
                    'augment = ["rotate", "scale:low=0.9,high=1.1"]\n[model_kwargs]\ndropout = 0.5\n')
    cfg = load_config(path)
    assert (cfg.model, cfg.epochs, cfg.lr, cfg.scheduler) == ("pointnet", 4, 5e-4, "step")
    assert cfg.model_kwargs == {"dropout": 0.5} and cfg.augment[1] == "scale:low=0.9,high=1.1"
    assert load_config(path, epochs=9).epochs == 9
    json_path = tmp_path / "train.json"
    json_path.write_text('{"data": "sim/", "batch_size": 2}')
    assert load_config(json_path).batch_size == 2


def test_bad_toml_files(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("data = [unclosed\n")
    with pytest.raises(ReadError, match="bad.toml.*not valid TOML"):
        load_config(bad)
    wrong = tmp_path / "wrong.toml"
    wrong.write_text('data = "x"\nepochs = "many"\n')
    with pytest.raises(ParameterError, match="wrong.toml.*'epochs'"):
        load_config(wrong)
    with pytest.raises(ReadError, match="cannot read"):
        load_config(tmp_path / "missing.toml")


def test_augment_names_map_to_data_augment_classes():
    assert parse_augment("jitter:sigma=0.02,clip=0.05") == ("Jitter", {"sigma": 0.02, "clip": 0.05})
    assert parse_augment("RandomScale:anisotropic=true") == ("RandomScale", {"anisotropic": True})
    cfg = TrainConfig(data="ds", augment=["rotate", "jitter:sigma=0.02", "scale", "dropout:max_ratio=0.5"])
    comp = build_augment(cfg, "y")
    kinds = [type(a) for a in comp.augmentations]
    assert kinds == [aug.RandomRotate, aug.Jitter, aug.RandomScale, aug.RandomDropout]
    assert comp.augmentations[0].axis == "y" and comp.augmentations[1].sigma == 0.02
    assert build_augment(TrainConfig(data="ds"), "z") is None
    with pytest.raises(ParameterError, match="'augment'.*'mixup'"):
        TrainConfig(data="ds", augment=["mixup"])
    with pytest.raises(ParameterError, match="'augment'"):
        build_augment(TrainConfig(data="ds", augment=["jitter:sigmaa=1"]), "y")


def test_split_for_name_is_stable_and_follows_the_ratios():
    names = [f"scan_{i:04d}.las" for i in range(2000)]
    splits = [split_for_name(n) for n in names]
    assert splits == [split_for_name(n) for n in names]
    share = np.mean([s == "train" for s in splits])
    assert 0.65 < share < 0.75
    assert {split_for_name(n, (1, 0, 0)) for n in names[:50]} == {"train"}


def test_folder_manifest_indexes_readable_clouds(tmp_path):
    rng = np.random.default_rng(0)
    for name in ("a.las", "b.ply", "sub/c.npy"):
        (tmp_path / name).parent.mkdir(exist_ok=True)
        cloud = PointCloud(rng.random((50, 3)), fields={"label": rng.integers(0, 8, 50).astype(np.uint8)},
                           schema="catenary")
        io.write(cloud, tmp_path / name)
    (tmp_path / "notes.txt").write_text("not a cloud")
    (tmp_path / "x.frames.npz").write_bytes(b"")
    m = folder_manifest(tmp_path, "catenary")
    assert [s.id for s in m.scenes] == ["a", "b", "sub/c"] and m.kind == "custom"
    assert [s.split for s in m.scenes] == [split_for_name(n) for n in ("a.las", "b.ply", "sub/c.npy")]
    assert folder_manifest(tmp_path).schema == "catenary"  # from the first file's schema
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(ReadError, match="no labelled point clouds"):
        folder_manifest(empty, "catenary")
