"""The training loop on a tiny simulated catenary dataset: overfit, logs, checkpoints, resume, stopping."""

import copy
import csv
import math

import numpy as np
import pytest
import torch

from _clouds import s3dis_tree
from lidarinspect import io
from lidarinspect.core import PointCloud
from lidarinspect.core.errors import ParameterError, SchemaMismatch
from lidarinspect.core.metrics import ConfusionMatrix
from lidarinspect.data.samplers import common_samples, sample_class_counts
from lidarinspect.io.manifest import SceneEntry, update_manifest
from lidarinspect.models import create_model
from lidarinspect.sim.survey import simulate_catenary_survey, write_catenary_survey
from lidarinspect.train import LOG_COLUMNS, TrainConfig, fit, load_checkpoint, read_log
from lidarinspect.train import loop as loop_mod
from lidarinspect.train._data import (
    build_data,
    epoch_sampler,
    inverse_frequency_weights,
    make_loader,
)
from lidarinspect.train.loop import make_loss, train_step


@pytest.fixture(scope="module")
def sim_dir(tmp_path_factory):
    """Two 60 m simulated surveys: seed 1 in 'train', seed 2 in 'val'."""
    root = tmp_path_factory.mktemp("sim")
    entries = []
    for seed, split in [(1, "train"), (2, "val")]:
        survey = simulate_catenary_survey(60.0, seed)
        paths = write_catenary_survey(survey, root, f"cat-{seed}")
        entries.append(SceneEntry(f"cat-{seed}", paths["las"].name, split, seed, points=len(survey.cloud)))
    update_manifest(root, entries, "catenary", "catenary")
    return root


def _cfg(sim_dir, out, **kw):
    base = dict(data=str(sim_dir), model="robotnet", model_kwargs={"k": 8}, points=64, batch_size=4, epochs=2,
                frames_per_window=40, max_batches_per_epoch=2, max_val_batches=2, out=str(out), progress=False)
    return TrainConfig(**{**base, **kw})


@pytest.mark.parametrize("name, kwargs, lr", [("pointnet", {}, 1e-3), ("robotnet", {"k": 8}, 3e-3)])
def test_loss_goes_down_on_a_fixed_batch(sim_dir, tmp_path, name, kwargs, lr):
    cfg = _cfg(sim_dir, tmp_path)
    batch = next(iter(make_loader(build_data(cfg).train, cfg, shuffle=True)))
    torch.manual_seed(0)
    model = create_model(name, num_classes=8, in_channels=3, **kwargs)
    opt = torch.optim.Adam(model.parameters(), lr=lr)
    losses = [train_step(model, batch, opt, make_loss())[0] for _ in range(12)]
    assert losses[-1] < 0.6 * losses[0]


def test_a_cpu_training_step_searches_neighbours_on_the_grid_with_the_models_loss(monkeypatch):
    from lidarinspect.models import segments

    g = torch.Generator().manual_seed(3)
    # points in general position: no two neighbours at equal distances, so both searches give the
    # same rows (on simulated scans, quantised to 1 mm, tied ranks may come in another order)
    batch = {"points": torch.rand(4, 64, 3, generator=g), "labels": torch.randint(0, 8, (4, 64), generator=g)}
    batch["points"][1, 40:] = batch["points"][1, :24]  # a topped-up window's copies
    torch.manual_seed(0)
    model = create_model("robotnet", num_classes=8, in_channels=3, k=8)
    calls = []
    real = segments.grid_search
    monkeypatch.setattr(segments, "grid_search", lambda *a: calls.append(1) or real(*a))
    torch.manual_seed(1)  # the same dropout masks
    grid = train_step(model, batch, torch.optim.SGD(model.parameters(), lr=0.0), make_loss())[0]
    assert calls
    monkeypatch.setattr(loop_mod, "search_for", lambda points: None)  # the model's torch.topk search
    torch.manual_seed(1)
    topk = train_step(model, batch, torch.optim.SGD(model.parameters(), lr=0.0), make_loss())[0]
    assert len(calls) == 1 and grid == pytest.approx(topk, rel=1e-6)


def test_pointnet_regularizer_enters_the_loss(sim_dir, tmp_path):
    cfg = _cfg(sim_dir, tmp_path)
    batch = next(iter(make_loader(build_data(cfg).train, cfg, shuffle=False)))
    torch.manual_seed(0)
    a = create_model("pointnet", num_classes=8, in_channels=3)
    with torch.no_grad():  # move the feature transform away from the identity (where the term is 0)
        a.feature_tnet.out.bias.add_(0.05 * torch.randn_like(a.feature_tnet.out.bias))
    b = copy.deepcopy(a)
    torch.manual_seed(1)
    la = train_step(a, batch, torch.optim.SGD(a.parameters(), lr=0.0), make_loss(), regularizer_weight=0.0)[0]
    torch.manual_seed(1)
    lb = train_step(b, batch, torch.optim.SGD(b.parameters(), lr=0.0), make_loss(), regularizer_weight=1.0)[0]
    reg = float(b.regularizer().detach())
    assert reg > 0.01 and lb - la == pytest.approx(reg, rel=1e-4)


def test_fit_writes_log_and_checkpoints_with_their_contract(sim_dir, tmp_path):
    res = fit(_cfg(sim_dir, tmp_path, augment=["rotate", "jitter"], class_weights="inverse-frequency"))
    with open(res.log, newline="") as fh:
        rows = list(csv.reader(fh))
    assert tuple(rows[0]) == LOG_COLUMNS == ("epoch", "lr", "train_loss", "train_acc", "val_loss", "val_acc",
                                              "val_miou", "seconds")
    assert [r[0] for r in rows[1:]] == ["1", "2"]
    log = read_log(res.log)
    assert log[0]["lr"] == pytest.approx(1e-3) and log[1]["lr"] == pytest.approx(5e-4)  # cosine over 2 epochs
    assert all(0 <= r["val_miou"] <= 1 and r["train_loss"] > 0 for r in log)
    assert res.last.is_file() and res.best.is_file() and (tmp_path / "last.state.pt").is_file()
    assert (tmp_path / "best.state.pt").is_file() and (tmp_path / "config.json").is_file()
    ckpt = load_checkpoint(res.best, expect_schema="catenary", expect_features=["xyz"], expect_model="robotnet")
    c = ckpt.contract
    assert c["model"] == {"name": "robotnet", "kwargs": {"num_classes": 8, "in_channels": 3, "k": 8}}
    assert c["points_per_sample"] == 64 and c["normalization"]["recenter"] == "travel"  # auto: a catenary manifest
    assert c["normalization"]["frame_spacing_m"] == pytest.approx(0.04, abs=1e-3)  # 1 m/s at 25 Hz
    assert c["data"]["scenes"] == {"train": ["cat-1"], "val": ["cat-2"], "test": []}
    assert c["data"]["source"] == "manifest" and c["data"]["kind"] == "catenary"
    assert c["data"]["label_rule"] == "nearest"  # scenes written without a rule: the simulator's default
    assert c["metrics"]["best_val_miou"] == pytest.approx(res.best_miou)
    assert list(c["metrics"]["per_class_iou"]) == ckpt.schema.names
    assert c["config"]["augment"] == ["rotate", "jitter"]
    assert c["epoch"] == res.best_epoch
    assert ckpt.build_model()(torch.zeros(1, 64, 3)).shape == (1, 64, 8)
    with pytest.raises(SchemaMismatch):
        load_checkpoint(res.last, expect_schema="s3dis")
    with pytest.raises(SchemaMismatch):
        load_checkpoint(res.last, expect_features=["xyz", "intensity"])
    with pytest.raises(ParameterError):
        load_checkpoint(res.last, expect_model="pointnet")



def test_a_manifest_mixing_label_rules_is_refused(sim_dir, tmp_path):
    import shutil

    data = tmp_path / "mixed"
    data.mkdir()
    entries = []
    for seed, split, rule in [(1, "train", "nearest"), (2, "val", "dominant")]:
        shutil.copy(sim_dir / f"cat-{seed}.las", data)
        entries.append(SceneEntry(f"cat-{seed}", f"cat-{seed}.las", split, seed, meta={"label_rule": rule}))
    update_manifest(data, entries, "catenary", "catenary")
    with pytest.raises(ParameterError, match=r"different label rules \(dominant: cat-2; nearest: cat-1\)"):
        build_data(_cfg(data, tmp_path / "run"))
    update_manifest(data, [SceneEntry("cat-2", "cat-2.las", "val", 2, meta={"label_rule": "nearest"})],
                    "catenary", "catenary", replace=True)
    assert build_data(_cfg(data, tmp_path / "run")).description["label_rule"] == "nearest"

def test_resume_continues_and_equals_an_uninterrupted_run(sim_dir, tmp_path):
    kw = dict(model="pointnet", model_kwargs={}, epochs=3, augment=["rotate", "jitter", "dropout"], seed=3)
    full = fit(_cfg(sim_dir, tmp_path / "full", **kw))
    part = fit(_cfg(sim_dir, tmp_path / "part", **kw), on_epoch_end=lambda epoch, row: epoch == 1)
    assert part.epoch == 1 and len(read_log(part.log)) == 1
    resumed = fit(_cfg(sim_dir, tmp_path / "part", **kw), resume=part.last)
    assert [r["epoch"] for r in resumed.history] == [2, 3]
    a, b = load_checkpoint(full.last), load_checkpoint(resumed.last)
    assert a.state_dict.keys() == b.state_dict.keys()
    assert all(torch.equal(a.state_dict[k], b.state_dict[k]) for k in a.state_dict)
    drop = ("seconds",)
    assert [{k: v for k, v in r.items() if k not in drop} for r in read_log(full.log)] == \
           [{k: v for k, v in r.items() if k not in drop} for r in read_log(resumed.log)]
    assert b.contract["metrics"]["best_epoch"] == a.contract["metrics"]["best_epoch"]
    done = fit(_cfg(sim_dir, tmp_path / "part", **kw), resume=resumed.last)  # nothing left to do
    assert done.history == [] and done.epoch == 3


def test_resume_refuses_another_model(sim_dir, tmp_path):
    res = fit(_cfg(sim_dir, tmp_path, epochs=1))
    with pytest.raises(ParameterError, match="'robotnet' but 'pointnet'"):
        fit(_cfg(sim_dir, tmp_path, model="pointnet", model_kwargs={}), resume=res.last)
    with pytest.raises(ParameterError, match="options"):
        fit(_cfg(sim_dir, tmp_path, model_kwargs={"k": 10}), resume=res.last)


def test_init_starts_from_the_given_weights_and_records_them(sim_dir, tmp_path):
    first = fit(_cfg(sim_dir, tmp_path / "a", epochs=1))
    start = load_checkpoint(first.last).state_dict
    seen = {}

    def grab(epoch, row):  # the weights at the end of epoch 1 of the fine-tuning run
        seen.update(load_checkpoint(tmp_path / "b" / "last.safetensors").state_dict)

    tuned = fit(_cfg(sim_dir, tmp_path / "b", epochs=1, lr=1e-12, init=str(first.last)), on_epoch_end=grab)
    fresh = fit(_cfg(sim_dir, tmp_path / "c", epochs=1, lr=1e-12))
    other = load_checkpoint(fresh.last).state_dict
    # a vanishing learning rate: the fine-tuned weights are the init's, a fresh run's are not
    assert all(torch.allclose(seen[k], start[k], atol=1e-6) for k in start)
    assert not all(torch.allclose(other[k], start[k], atol=1e-3) for k in start)
    contract = load_checkpoint(tuned.last).contract
    assert contract["init"]["from"] == str(first.last) and contract["init"]["epoch"] == 1
    assert contract["config"]["init"] == str(first.last)
    resumed = fit(_cfg(sim_dir, tmp_path / "b", epochs=2, lr=1e-12, init=str(first.last)), resume=tuned.last)
    assert load_checkpoint(resumed.last).contract["init"]["from"] == str(first.last)


def test_init_refuses_a_checkpoint_that_does_not_fit_the_run(sim_dir, tmp_path):
    first = fit(_cfg(sim_dir, tmp_path / "a", epochs=1))
    with pytest.raises(ParameterError, match="holds model 'robotnet' but this run trains 'pointnet'"):
        fit(_cfg(sim_dir, tmp_path / "b", model="pointnet", model_kwargs={}, init=str(first.last)))
    with pytest.raises(ParameterError, match="model options"):
        fit(_cfg(sim_dir, tmp_path / "b", model_kwargs={"k": 10}, init=str(first.last)))
    with pytest.raises(ParameterError, match="recenter = 'travel' but this run's data gives 'centroid'; pass --recenter travel"):
        fit(_cfg(sim_dir, tmp_path / "b", recenter="centroid", init=str(first.last)))
    with pytest.raises(SchemaMismatch, match="input features"):
        fit(_cfg(sim_dir, tmp_path / "b", features=["xyz", "intensity"], init=str(first.last)))
    assert not (tmp_path / "b" / "last.safetensors").exists()


def test_init_takes_a_shipped_model_by_name(sim_dir, tmp_path):
    from lidarinspect.models.pretrained import load_pretrained

    shipped = load_pretrained("robotnet-catenary").state_dict
    seen = {}
    fit(_cfg(sim_dir, tmp_path, model_kwargs={}, epochs=1, lr=1e-12, init="robotnet-catenary"),
        on_epoch_end=lambda e, r: seen.update(load_checkpoint(tmp_path / "last.safetensors").state_dict))
    assert all(torch.allclose(seen[k], shipped[k], atol=1e-6) for k in shipped)


def test_early_stopping_on_validation_miou(sim_dir, tmp_path, monkeypatch):
    cm = ConfusionMatrix(8)
    cm.update(np.array([0, 1, 1]), np.array([0, 1, 2]))
    monkeypatch.setattr(loop_mod, "validate", lambda *a, **k: (1.0, cm))  # mIoU never improves
    res = fit(_cfg(sim_dir, tmp_path, epochs=10, patience=2))
    assert res.stopped_early and res.epoch == 3 and res.best_epoch == 1
    assert load_checkpoint(res.best).epoch == 1 and load_checkpoint(res.last).epoch == 3


def test_inverse_frequency_weights(sim_dir, tmp_path):
    data = build_data(_cfg(sim_dir, tmp_path))
    w = inverse_frequency_weights(data.train, 8).numpy()
    labels = io.read(sim_dir / "cat-1.las").fields["label"]
    counts = np.bincount(labels[labels != 255], minlength=8)[:8]
    present = counts > 0
    assert np.allclose(w[present], counts.sum() / (present.sum() * counts[present]))
    assert np.all(w[~present] == 0)
    assert np.argmax(w) == np.argmin(np.where(present, counts, np.inf))


def test_a_model_that_reads_intensity_records_the_scale_it_was_trained_on(sim_dir, tmp_path):
    """normalization.intensity_p99: the train scenes' raw 99th percentile, which segment checks inputs against."""
    raw = io.read(sim_dir / "cat-1.las").fields["intensity"]
    data = build_data(_cfg(sim_dir, tmp_path, features=["xyz", "intensity"], intensity_scale=0.01))
    assert data.normalization["intensity_p99"] == pytest.approx(np.percentile(raw.astype(np.float64), 99))  # before the scale
    assert data.normalization["intensity_p99"] > 50  # the LMS511's 0..255 RSSI, not the model's x 0.01 input
    assert "intensity_p99" not in build_data(_cfg(sim_dir, tmp_path)).normalization  # an xyz model reads none


def test_moving_windows_move_the_training_windows_only(sim_dir, tmp_path):
    data = build_data(_cfg(sim_dir, tmp_path, moving_windows=True, adaptive_windows=True))
    assert data.train.moving and not data.val.moving  # validation scores the plain windows, as evaluate does
    res = fit(_cfg(sim_dir, tmp_path / "run", moving_windows=True, adaptive_windows=True, epochs=2))
    assert res.epoch == 2 and load_checkpoint(res.last).contract["config"]["moving_windows"] is True


def test_common_share_trains_on_every_rarer_window_and_a_share_of_the_wire_only_ones(sim_dir, tmp_path):
    cfg = _cfg(sim_dir, tmp_path, common_share=0.3, max_batches_per_epoch=None)
    data = build_data(cfg)
    sampler = epoch_sampler(data.train, cfg, 8, None)
    assert epoch_sampler(data.train, cfg, 8, sampler) is sampler  # built once (the windows stay put)
    assert epoch_sampler(data.train, cfg.replace(common_share=1.0), 8, None) is None
    _, common = common_samples(sample_class_counts(data.train, 8))
    assert 0 < common.sum() < len(common)  # a 60 m survey has wire-only spans and masts / droppers
    windows = data.train.windows()
    rare = {windows[i][1] for i in np.flatnonzero(~common)}
    seen = [int(f[0]) for batch in make_loader(data.train, cfg, True, epoch=1, sampler=sampler) for f in batch["frames"]]
    assert len(seen) == len(set(seen)) == len(rare) + round(0.3 * common.sum()) < len(data.train)
    assert rare <= set(seen)
    full = fit(cfg.replace(out=str(tmp_path / "full"), epochs=2, max_batches_per_epoch=2))
    part = fit(cfg.replace(out=str(tmp_path / "part"), epochs=2, max_batches_per_epoch=2),
               on_epoch_end=lambda epoch, row: epoch == 1)
    resumed = fit(cfg.replace(out=str(tmp_path / "part"), epochs=2, max_batches_per_epoch=2), resume=part.last)
    a, b = load_checkpoint(full.last), load_checkpoint(resumed.last)
    assert all(torch.equal(a.state_dict[k], b.state_dict[k]) for k in a.state_dict)
    assert b.contract["config"]["common_share"] == 0.3


def test_plain_folder_without_validation(tmp_path):
    """A folder of labelled LAS files (frame field) and no 'val' file: best follows last."""
    rng = np.random.default_rng(0)
    folder = tmp_path / "clouds"
    folder.mkdir()
    for i in range(3):
        frame = np.repeat(np.arange(40, dtype=np.int32), 20)
        xyz = np.column_stack([rng.normal(0, 2, frame.size), rng.normal(5, 1, frame.size), 0.04 * frame])
        label = (xyz[:, 1] > 5).astype(np.uint8)
        io.write(PointCloud(xyz, fields={"frame": frame, "label": label}, schema="catenary"), folder / f"s{i}.las")
    cfg = TrainConfig(data=str(folder), split_ratios=[1.0, 0.0, 0.0], points=32, batch_size=2, epochs=2,
                      frames_per_window=10, out=str(tmp_path / "run"), progress=False, model_kwargs={"k": 8})
    res = fit(cfg)
    log = read_log(res.log)
    assert [r["val_miou"] for r in log] == [None, None] and math.isnan(res.best_miou)
    ckpt = load_checkpoint(res.best, expect_schema="catenary")
    assert ckpt.epoch == 2 and ckpt.contract["data"]["source"] == "folder"
    assert ckpt.contract["data"]["scenes"]["train"] == ["s0", "s1", "s2"]


def test_s3dis_tree_trains_on_room_blocks(tmp_path):
    """A fake S3DIS tree: blocks with the 9 PointNet features, validating on the test area."""
    cfg = TrainConfig(data=str(s3dis_tree(tmp_path)), model="pointnet", val_split="test", points=64, batch_size=4,
                      epochs=1, block_stride=1.0, out=str(tmp_path / "run"), progress=False, augment=["rotate"])
    res = fit(cfg)
    ckpt = load_checkpoint(res.best, expect_schema="s3dis", expect_features=["xyz", "rgb", "room_xyz"])
    c = ckpt.contract
    assert c["model"]["kwargs"]["in_channels"] == 9 and c["model"]["kwargs"]["num_classes"] == 13
    assert c["data"]["source"] == "s3dis" and c["data"]["val_split"] == "test"
    assert c["data"]["scenes"]["train"] == ["Area_1/office_1"] and c["normalization"]["dataset"] == "RoomBlocks"
    assert c["normalization"]["rotate_axis"] == "z" and read_log(res.log)[0]["val_miou"] is not None
