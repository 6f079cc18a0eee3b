"""The pretrained checkpoints shipped in the package: present, loadable, documented, and accurate
on freshly simulated scenes whose seeds they never saw."""

from __future__ import annotations

import re

import numpy as np
import pytest
import torch
from typer.testing import CliRunner

from lidarinspect.cli.evaluate_cmd import dataset_from_contract
from lidarinspect.cli.main import app
from lidarinspect.core.errors import ParameterError, ReadError, SchemaMismatch
from lidarinspect.models.context import context_path, read_context_contract
from lidarinspect.models.pretrained import (
    default_pretrained,
    list_pretrained,
    load_pretrained,
    model_card,
    pretrained_info,
    resolve_checkpoint,
)
from lidarinspect.train.evaluate import evaluate_model

NAMES = [p.name for p in list_pretrained()]


@pytest.mark.parametrize("name", NAMES)
def test_shipped_checkpoint_loads_and_keeps_its_contract(name: str) -> None:
    info = pretrained_info(name)
    assert info.path.is_file() and info.card_path.is_file()
    assert info.path.stat().st_size < 2_000_000  # small enough to ship in the wheel
    ckpt = load_pretrained(name)
    contract = ckpt.contract
    assert ckpt.schema.name == info.default_for and (default_pretrained(info.default_for) == name) == info.default
    assert contract["pretrained"]["name"] == name
    test = contract["metrics"]["test"]
    assert 0.0 < test["miou"] <= 1.0 and [c["name"] for c in test["per_class"]] == ckpt.schema.names
    model = ckpt.build_model()
    widths = {"xyz": 3, "room_xyz": 3, "rgb": 3}
    channels = sum(widths.get(f, 1) for f in ckpt.features)
    assert ckpt.model_kwargs["in_channels"] == channels
    if "intensity" in ckpt.features:  # the scale segment checks a cloud's intensity against (FieldScaleMismatch)
        assert contract["normalization"]["intensity_p99"] > 1.0
    x = torch.randn(2, ckpt.points, channels)
    out = model(x)
    assert out.shape == (2, ckpt.points, len(ckpt.schema))
    assert torch.allclose(out.exp().sum(-1), torch.ones(2, ckpt.points), atol=1e-4)  # log-probabilities
    # the card states the held-out mIoU exactly as the contract holds it
    card = model_card(name)
    assert f"{100 * test['miou']:.2f}" in card and name in card
    assert ("Default model for" in card) == info.default  # a non-default model's card says how to pick it
    for split in ("train", "test"):
        for scene in contract["data"]["scenes"][split]:
            assert scene in card


def test_unknown_names_and_mismatched_expectations() -> None:
    with pytest.raises(ParameterError, match="robotnet-catenary"):
        pretrained_info("robotnet-catenery")
    with pytest.raises(ParameterError, match="no pretrained model for schema"):
        default_pretrained("nonexistent")
    with pytest.raises(SchemaMismatch):
        load_pretrained("robotnet-catenary", expect_schema="s3dis")
    with pytest.raises(ReadError):
        resolve_checkpoint("missing/robotnet.safetensors")
    assert resolve_checkpoint("robotnet-catenary").model_name == "robotnet"


def test_models_command_lists_the_pretrained_checkpoints_and_cards() -> None:
    result = CliRunner().invoke(app, ["models", "--pretrained"], env={"COLUMNS": "250"})
    assert result.exit_code == 0, result.output
    staged = 0
    for name in NAMES:
        assert name in result.output
        metrics = load_pretrained(name).contract["metrics"]
        miou = metrics["test"]["miou"]
        stage = context_path(pretrained_info(name).path)
        scored = read_context_contract(stage).get("test") if stage.is_file() else None
        if scored:  # the labels segment gives by default: network + context stage + refinement
            staged += 1
            assert f"{100 * scored['miou']:.2f} % *" in result.output and scored["miou"] > miou
        elif "test_default" in metrics:  # scripts/record_default_score.py: evaluate's defaults, no stage
            assert f"{100 * metrics['test_default']['miou']:.2f} % *" in result.output
        else:
            assert f"{100 * miou:.2f} %" in result.output
    assert staged == 1  # robotnet-catenary's stage ships with its held-out scores
    # the indoor model is listed as segment labels by default: overlapping blocks, a third of its block apart
    building = load_pretrained("robotnet-building").contract
    default = building["metrics"]["test_default"]
    assert default["block_stride"] == pytest.approx(building["normalization"]["block_size"] / 3)
    assert default["points"] >= building["metrics"]["test"]["points_scored"] and default["miou"] > 0.8
    result = CliRunner().invoke(app, ["models", "--card", "robotnet-catenary"])
    assert result.exit_code == 0 and result.output.startswith("# Model card: `robotnet-catenary`")
    result = CliRunner().invoke(app, ["models", "--card", "nope"])
    assert isinstance(result.exception, ParameterError)


def _fresh_survey(tmp_path, kind: str, seed: int, *extra: str) -> None:
    args = ["simulate", kind, "--seed", str(seed), "--split", "test", "-o", str(tmp_path), *extra]
    result = CliRunner().invoke(app, args)
    assert result.exit_code == 0, result.output


@pytest.mark.parametrize(("name", "kind", "seed", "extra", "floor"), [
    ("robotnet-catenary", "catenary", 987_654, ("--km", "0.2"), 0.70),
    ("robotnet-building", "building", 987_654, ("--rooms", "1", "--stage", "1", "--tilt", "20"), 0.35),
    ("robotnet-catenary-intensity", "catenary", 987_654, ("--km", "0.2"), 0.70),
])
def test_pretrained_model_segments_an_unseen_scene(tmp_path, name, kind, seed, extra, floor) -> None:
    ckpt = load_pretrained(name)
    seen = {s for ids in ckpt.contract["data"]["scenes"].values() for s in ids}
    assert not any(re.search(rf"-s{seed}$", s) for s in seen)
    _fresh_survey(tmp_path, kind, seed, *extra)
    dataset = dataset_from_contract(tmp_path, "test", ckpt.contract)
    torch.manual_seed(0)
    report = evaluate_model(ckpt.build_model(), dataset, 16, "cpu", schema=ckpt.schema)
    assert report["points_scored"] > 0
    total = int(np.asarray(report["matrix"]).sum())
    assert total == report["points_scored"]
    assert report["miou"] >= floor, report["per_class"]


def _script_stages(name: str) -> list[dict[str, str]]:
    """The ``--flag value`` pairs of each ``lidarinspect train`` call that makes ``name`` in
    scripts/train_default_models.sh (an array of shared flags, ``NAME=(train ...)``, included)."""
    from pathlib import Path

    text = (Path(__file__).parents[2] / "scripts" / "train_default_models.sh").read_text(encoding="utf-8")
    block = text[text.index(f"# -- {name}:"):]
    block = block[: block.index("\nfi\n")].replace("\\\n", " ")
    arrays: dict[str, dict[str, str]] = {}  # NAME=(train ...) -> its flags
    stages = []
    for line in block.splitlines():
        flags = dict(re.findall(r"--([a-z-]+) (?!-)(\S+)", line))
        array = re.match(r"(\w+)=\(train ", line.strip())
        call = re.search(r"\$LI (?:\"\$\{(\w+)\[@\]\}\"|(train)) ", line)
        if array:
            arrays[array.group(1)] = flags
        elif call and (call.group(2) or call.group(1) in arrays):
            stages.append({**arrays.get(call.group(1) or "", {}), **flags})
    return stages


@pytest.mark.parametrize("name", NAMES)
def test_the_training_script_makes_each_shipped_model_as_its_contract_says(name: str) -> None:
    """scripts/train_default_models.sh is what the cards name to reproduce the shipped weights: its
    last training call must be the run the shipped contract records, stage for stage."""
    contract = load_pretrained(name).contract
    stages = _script_stages(name)
    recorded = contract.get("stages") or [contract["config"]]
    assert len(stages) == len(recorded)
    last, cfg = stages[-1], contract["config"]
    assert int(last["points"]) == cfg["points"] == contract["points_per_sample"]
    assert int(last["epochs"]) == cfg["epochs"] and float(last["lr"]) == pytest.approx(cfg["lr"])
    assert last.get("class-weights", "none") == cfg["class_weights"]
    if "frames-per-window" in last:
        assert int(last["frames-per-window"]) == cfg["frames_per_window"] == contract["normalization"]["frames_per_window"]
    for flags, stage in zip(stages, recorded, strict=True):
        if "epochs" in stage:
            assert int(flags["epochs"]) == stage["epochs"] and float(flags["lr"]) == pytest.approx(stage["lr"])
            assert float(flags.get("common-share", 1)) == pytest.approx(stage.get("common_share", 1.0))


def _ship_script():
    import importlib.util
    from pathlib import Path

    path = Path(__file__).parents[2] / "scripts" / "ship_pretrained.py"
    spec = importlib.util.spec_from_file_location("ship_pretrained", path)
    assert spec is not None and spec.loader is not None
    ship = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(ship)
    return ship


def test_a_card_lists_the_test_scenes_it_scored_and_refuses_any_trained_on() -> None:
    """The card's test line names the scenes the held-out figures come from (the evaluated report's,
    which may be more than the run's own test split), and a scene also trained on is refused."""
    ship = _ship_script()
    contract = load_pretrained("robotnet-catenary").contract
    test = {**contract["metrics"]["test"], "scenes": {"catenary-s3001": 10, "catenary-s3000": 5, "catenary-s3100": 7}}
    card = ship.card_markdown("robotnet-catenary", contract, test, 1, 60.0, 1.0, "cmd", 2)
    assert "- test: 3 scenes: catenary-s3000, catenary-s3001, catenary-s3100\n" in card
    trained = contract["data"]["scenes"]["train"][0]
    with pytest.raises(SystemExit, match=trained):
        ship.card_markdown("robotnet-catenary", contract, {**test, "scenes": {trained: 1}}, 1, 60.0, 1.0, "cmd", 2)


def test_a_building_card_states_the_overlapping_blocks_figures_its_listing_shows() -> None:
    """scripts/ship_pretrained.py records evaluate's defaults (metrics.test_default); a block model's card
    states them beside its own-stride table, a frame-window model's does not (its default is the refinement)."""
    ship = _ship_script()
    contract = load_pretrained("robotnet-building").contract
    metrics = contract["metrics"]
    default = metrics["test_default"]
    card = ship.card_markdown("robotnet-building", contract, metrics["test"], 1, 60.0, 1.0, "cmd", 2, default=default)
    assert f"overlapping blocks by default ({default['block_stride']:.2f} m apart" in card
    assert f"mIoU {100 * default['miou']:.2f} %" in card and f"column {100 * default['iou']['column']:.2f}" in card
    catenary = load_pretrained("robotnet-catenary").contract
    plain = ship.card_markdown("robotnet-catenary", catenary, catenary["metrics"]["test"], 1, 60.0, 1.0, "cmd", 2,
                               default={**default, "block_stride": None})
    assert "overlapping blocks by default" not in plain


def test_fine_tuning_a_shipped_model_lists_its_recorded_stages_first() -> None:
    """scripts/ship_pretrained.py's stage list for a run started with ``--init robotnet-catenary``:
    the shipped contract's own stages (its ancestors' checkpoints are not in the package), then the run."""
    ship = _ship_script()
    shipped = load_pretrained("robotnet-catenary").contract["stages"]
    run = {"config": {"epochs": 2, "lr": 1e-4, "class_weights": "none", "common_share": 0.25}, "epoch": 1,
           "data": {"scenes": {"train": ["a", "b", "c"]}}, "init": {"from": "robotnet-catenary"}}
    stages = ship.training_stages(run, None)
    assert len(shipped) >= 2
    assert stages[:-1] == shipped
    assert not any(st.get("unreadable") for st in stages)
    assert stages[-1] == {"checkpoint": None, "epoch": 1, "epochs": 2, "lr": 1e-4, "class_weights": "none",
                          "common_share": 0.25, "train_scenes": 3, "seconds": None}
    lines = ship._stage_lines(stages)
    assert lines[-2].endswith("class weights none, 25 % of the common-class windows per epoch")
    sampled = [st.get("common_share", 1.0) < 1 for st in shipped]
    assert any(sampled) and not all(sampled)  # the shipped recipe's stages 1-3 sample, its stage 4 does not
    for line, share in zip(lines[1:], sampled, strict=False):  # a stage that drew every window says nothing of it
        assert ("common-class" in line) == share
