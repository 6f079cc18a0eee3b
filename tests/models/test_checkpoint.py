"""Checkpoints: safetensors weights + contract, refusal of mismatches, damaged files, resume states."""

import json

import numpy as np
import pytest
import torch
from safetensors.torch import save_file

from lidarinspect import __version__
from lidarinspect.core.errors import ParameterError, ReadError, SchemaMismatch
from lidarinspect.core.schema import CATENARY, ClassInfo, ClassSchema
from lidarinspect.models import create_model
from lidarinspect.models.checkpoint import save_state, state_path
from lidarinspect.train import load_checkpoint, load_state, read_contract, save_checkpoint


def _contract(model, features=("xyz",)):
    return {"model": {"name": model.model_name, "kwargs": model.model_kwargs}, "schema": CATENARY.to_dict(),
            "features": list(features), "normalization": {"dataset": "CatenaryWindows", "recenter": "window centroid"},
            "points_per_sample": 64, "data": {"path": "/data/manifest.json", "scenes": {"train": ["a"], "val": ["b"]}},
            "metrics": {"best_val_miou": 0.5, "per_class_iou": {"pole": float("nan")}}, "epoch": 3}


@pytest.fixture
def saved(tmp_path):
    torch.manual_seed(0)
    model = create_model("pointnet", num_classes=8, in_channels=3).eval()
    path = save_checkpoint(tmp_path / "best.safetensors", model, _contract(model))
    return path, model


def test_round_trip_builds_the_same_network(saved):
    path, model = saved
    ckpt = load_checkpoint(path, expect_schema="catenary", expect_features=["xyz"], expect_model="pointnet")
    net = ckpt.build_model()
    x = torch.randn(2, 64, 3)
    with torch.no_grad():
        assert torch.equal(net(x), model(x))
    assert ckpt.model_name == "pointnet" and ckpt.model_kwargs == {"num_classes": 8, "in_channels": 3}
    assert ckpt.schema == CATENARY and ckpt.features == ("xyz",) and ckpt.points == 64 and ckpt.epoch == 3
    c = ckpt.contract
    assert c["schema"]["classes"][5] == {"id": 5, "name": "pole", "color": [0, 0, 0], "asprs": 15}
    assert c["versions"]["lidarinspect"] == __version__ and c["versions"]["torch"] == torch.__version__
    assert c["metrics"]["per_class_iou"]["pole"] is None  # NaN is stored as null (strict JSON)
    assert c["data"]["scenes"]["val"] == ["b"] and c["normalization"]["recenter"] == "window centroid"
    assert read_contract(path) == c
    assert not list(path.parent.glob(".*part"))  # written atomically


def test_mismatched_schema_features_model_are_refused_naming_both_sides(saved):
    path, _ = saved
    with pytest.raises(SchemaMismatch, match="'catenary' \\(8 classes.*'s3dis' \\(13 classes"):
        load_checkpoint(path, expect_schema="s3dis")
    with pytest.raises(SchemaMismatch, match=r"\['xyz'\] but the data gives \['xyz', 'intensity'\]"):
        load_checkpoint(path, expect_features=["xyz", "intensity"])
    with pytest.raises(ParameterError, match="holds model 'pointnet' but 'robotnet' was requested"):
        load_checkpoint(path, expect_model="robotnet")
    renamed = ClassSchema("catenary", tuple(ClassInfo(c.id, c.name + "x", c.color) for c in CATENARY.classes))
    with pytest.raises(SchemaMismatch):
        load_checkpoint(path, expect_schema=renamed)
    recoloured = ClassSchema("mine", tuple(ClassInfo(c.id, c.name, (1, 2, 3)) for c in CATENARY.classes))
    load_checkpoint(path, expect_schema=recoloured.to_dict())  # colours are cosmetic
    load_checkpoint(path, expect_features="xyz")


def test_damaged_files_raise_read_error(saved, tmp_path):
    path, _ = saved
    data = path.read_bytes()
    for name, blob in [("empty", b""), ("truncated", data[: len(data) // 2]), ("garbage", b"\x00" * 64)]:
        bad = tmp_path / f"{name}.safetensors"
        bad.write_bytes(blob)
        with pytest.raises(ReadError, match=f"{name}.safetensors"):
            load_checkpoint(bad)
    flipped = bytearray(data)
    flipped[-10] ^= 0xFF  # inside the tensor data: only the checksum can tell
    bad = tmp_path / "flipped.safetensors"
    bad.write_bytes(bytes(flipped))
    with pytest.raises(ReadError, match="checksum"):
        load_checkpoint(bad)
    with pytest.raises(ReadError, match="no such checkpoint"):
        load_checkpoint(tmp_path / "missing.safetensors")


def test_foreign_or_broken_contract(tmp_path):
    plain = tmp_path / "plain.safetensors"
    save_file({"w": torch.zeros(2)}, str(plain))
    with pytest.raises(ReadError, match="without a lidarinspect contract"):
        load_checkpoint(plain)
    for meta, msg in [({"lidarinspect.contract": "{not json"}, "damaged checkpoint contract"),
                      ({"lidarinspect.contract": json.dumps({"format": "other"})}, "is not 'lidarinspect-checkpoint'"),
                      ({"lidarinspect.contract": json.dumps({"format": "lidarinspect-checkpoint", "version": 1})}, "lacks")]:
        save_file({"w": torch.zeros(2)}, str(plain), metadata=meta)
        with pytest.raises(ReadError, match=msg):
            read_contract(plain)


def test_weights_that_do_not_fit_the_model(saved, tmp_path):
    path, model = saved
    contract = read_contract(path)
    contract["model"]["kwargs"]["num_classes"] = 13
    other = save_checkpoint(tmp_path / "other.safetensors", model, contract)
    with pytest.raises(ReadError, match="do not fit model 'pointnet'"):
        load_checkpoint(other).build_model()


def test_contract_must_be_complete(tmp_path):
    model = create_model("robotnet", num_classes=8, in_channels=3)
    with pytest.raises(ParameterError, match="lacks"):
        save_checkpoint(tmp_path / "x.safetensors", model, {"model": {}})


def test_state_round_trip_and_no_pickled_objects(saved, tmp_path):
    path, model = saved
    opt = torch.optim.Adam(model.parameters())
    state = {"epoch": 3, "optimizer": opt.state_dict(), "rng": {"torch": torch.get_rng_state()}, "best_miou": 0.5}
    dest = save_state(path, state)
    assert dest == state_path(path) == path.with_name("best.state.pt")
    back = load_state(path)
    assert back["epoch"] == 3 and torch.equal(back["rng"]["torch"], state["rng"]["torch"])
    torch.save({"epoch": 1, "obj": np.zeros(3)}, dest)  # a numpy object needs unpickling: refused
    with pytest.raises(ReadError, match="damaged resume state"):
        load_state(path)
    dest.write_bytes(b"PK\x03\x04 broken")
    with pytest.raises(ReadError, match="state.pt"):
        load_state(path)
    dest.unlink()
    with pytest.raises(ReadError, match="no resume state"):
        load_state(path)
