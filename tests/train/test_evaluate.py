"""evaluate_predictions / evaluate_model (per-point fusion) and the JSON / CSV / Markdown reports."""

import csv
import json

import numpy as np
import pytest
import torch
from torch import nn

from lidarinspect.core.errors import ParameterError, SchemaMismatch, WriteError
from lidarinspect.core.schema import CATENARY, ClassSchema
from lidarinspect.train.evaluate import evaluate_model, evaluate_predictions
from lidarinspect.train.report import (
    CSV_COLUMNS,
    report_markdown,
    table1_markdown,
    write_csv,
    write_json,
    write_report,
)

K = 3
SCHEMA3 = ClassSchema.from_names("three", ["a", "b", "c"])


class ProbsAsFeatures(nn.Module):
    """Returns the log of the probabilities stored in feature columns 3..3+K: fixed votes per point."""

    def __init__(self) -> None:
        super().__init__()
        self.dummy = nn.Parameter(torch.zeros(1))

    def forward(self, x):
        return torch.log(x[..., 3 : 3 + K].clamp_min(1e-12)) + 0 * self.dummy


def sample(scene, index, labels, probs):
    n = len(index)
    pts = np.zeros((n, 3 + K), np.float32)
    pts[:, 3:] = probs
    return {"points": torch.from_numpy(pts), "labels": torch.tensor(labels, dtype=torch.int64),
            "index": torch.tensor(index, dtype=torch.int64), "scene": scene}


def one_hot(cls, p=0.98):
    out = np.full(K, (1 - p) / (K - 1))
    out[cls] = p
    return out


# Scene "a": point 2 is seen three times: twice a weak vote for class 0 (0.55), once a strong
# vote for class 1 (0.99). Majority voting would say 0; summed log-probs say 1 (its label).
# Point 3 is in two windows, both right. Point 5 is unlabelled. Scene "b" reuses indices 0, 1.
WEAK0 = np.array([0.55, 0.44, 0.01])
STRONG1 = np.array([0.005, 0.99, 0.005])
DATASET = [
    sample("a", [0, 1, 2, 3], [0, 1, 1, 2], [one_hot(0), one_hot(1), WEAK0, one_hot(2)]),
    sample("a", [2, 3, 4, 5], [1, 2, 0, 255], [WEAK0, one_hot(2), one_hot(1), one_hot(0)]),
    sample("a", [2, 2, 4, 4], [1, 1, 0, 0], [STRONG1, [1 / 3] * 3, one_hot(1), one_hot(1)]),
    sample("b", [0, 1, 0, 1], [2, 2, 2, 2], [one_hot(2), one_hot(0), one_hot(2), one_hot(0)]),
]


def test_fusion_takes_the_summed_log_prob_argmax_and_scores_each_point_once():
    rep = evaluate_model(ProbsAsFeatures(), DATASET, batch_size=2, schema=SCHEMA3)
    # point a/2 (third vote [1/3]*3 does not change the sum's argmax): class 1 = its label
    lp = np.log(WEAK0) * 2 + np.log(STRONG1) + np.log([1 / 3] * 3)
    assert lp.argmax() == 1
    m = np.array(rep["matrix"])
    # truth/pred per distinct labelled point: a0 0/0, a1 1/1, a2 1/1, a3 2/2, a4 0/1, b0 2/2, b1 2/0
    expected = np.zeros((K, K), int)
    for t, p in [(0, 0), (1, 1), (1, 1), (2, 2), (0, 1), (2, 2), (2, 0)]:
        expected[t, p] += 1
    assert m.tolist() == expected.tolist()
    assert rep["points"] == 7  # labelled points, each once although 16 predictions were made
    assert rep["points_scored"] == 8 and rep["scenes"] == {"a": 6, "b": 2}  # a/5 is unlabelled
    assert rep["predictions"] == 16 and rep["samples"] == 4
    assert rep["schema"] == "three" and [r["name"] for r in rep["per_class"]] == ["a", "b", "c"]


def test_fusion_does_not_depend_on_batch_size_and_reports_scenes():
    seen = {}
    reps = [evaluate_model(ProbsAsFeatures(), DATASET, batch_size=b, schema=SCHEMA3,
                           on_scene=lambda s, i, p, lab: seen.setdefault(s, (i, p, lab)))
            for b in (1, 3, 4)]
    assert all(r["matrix"] == reps[0]["matrix"] for r in reps)
    index, pred, label = seen["a"]
    assert index.tolist() == [0, 1, 2, 3, 4, 5]
    assert pred.tolist()[:5] == [0, 1, 1, 2, 1] and label.tolist() == [0, 1, 1, 2, 0, 255]


def test_interleaved_scenes_need_stream_false():
    shuffled = [DATASET[0], DATASET[3], DATASET[1], DATASET[2]]
    with pytest.raises(ParameterError, match="stream=False"):
        evaluate_model(ProbsAsFeatures(), shuffled, batch_size=1, schema=SCHEMA3)
    rep = evaluate_model(ProbsAsFeatures(), shuffled, batch_size=1, schema=SCHEMA3, stream=False)
    assert rep["matrix"] == evaluate_model(ProbsAsFeatures(), DATASET, 2, schema=SCHEMA3)["matrix"]


def test_logits_are_fused_after_log_softmax_and_model_mode_is_restored():
    class Logits(ProbsAsFeatures):
        def forward(self, x):
            return super().forward(x) + 7.0  # not normalised; log_softmax removes the shift

    net = Logits().train()
    rep = evaluate_model(net, DATASET, batch_size=4, schema=SCHEMA3)
    assert rep["matrix"] == evaluate_model(ProbsAsFeatures(), DATASET, 4, schema=SCHEMA3)["matrix"]
    assert net.training


def test_model_and_schema_mismatch_raise():
    class Flat(nn.Module):
        def forward(self, x):
            return x.sum(-1)

    with pytest.raises(ParameterError, match="expected \\(B, N, num_classes\\)"):
        evaluate_model(Flat(), DATASET, batch_size=2)
    with pytest.raises(SchemaMismatch, match="3 classes"):
        evaluate_model(ProbsAsFeatures(), DATASET, batch_size=2, schema="catenary")
    with pytest.raises(ParameterError, match="empty"):
        evaluate_model(ProbsAsFeatures(), [], batch_size=2)
    with pytest.raises(ParameterError, match="batch_size"):
        evaluate_model(ProbsAsFeatures(), DATASET, batch_size=0)


def test_without_schema_classes_are_numbered():
    rep = evaluate_model(ProbsAsFeatures(), DATASET, batch_size=4)
    assert rep["schema"] is None and [r["name"] for r in rep["per_class"]] == ["0", "1", "2"]


def test_evaluate_predictions_with_a_schema():
    true = np.array([0, 1, 2, 3, 4, 5, 6, 7, 255, 7])
    pred = np.array([0, 1, 2, 3, 4, 5, 6, 0, 3, 7])
    rep = evaluate_predictions(pred, true, "catenary")
    assert rep["schema"] == "catenary" and rep["points"] == 9
    assert rep["per_class"][7]["name"] == "insulator" and rep["per_class"][7]["recall"] == 0.5
    assert rep["overall_accuracy"] == pytest.approx(8 / 9)


# -- a real dataset: CatenaryWindows with overlapping windows and an oracle model -----------------


class LabelOracle(nn.Module):
    """Reads the 'label' feature (column 3) and predicts it: perfect scores after fusion."""

    def forward(self, x):
        lab = x[..., 3].long().clamp(0, 7)
        return torch.log_softmax(torch.nn.functional.one_hot(lab, 8).float() * 10, dim=-1)


def test_evaluate_model_on_overlapping_catenary_windows(tmp_path):
    from lidarinspect import io
    from lidarinspect.core import PointCloud
    from lidarinspect.data import CatenaryWindows
    from lidarinspect.io.manifest import Manifest, SceneEntry, write_manifest

    rng = np.random.default_rng(1)
    frame = np.repeat(np.arange(12, dtype=np.int32), 20)
    n = frame.size
    xyz = np.column_stack([rng.normal(size=n), rng.normal(size=n), 0.1 * frame]) + [1e6, 0, 0]
    label = (np.arange(n) % 8).astype(np.uint8)
    label[:10] = 255
    cloud = PointCloud.from_absolute(xyz, fields={"frame": frame, "label": label}, schema="catenary")
    io.write(cloud, tmp_path / "s.las")
    write_manifest(Manifest("catenary", "catenary", [SceneEntry("s", "s.las", "test", points=n)]), tmp_path)
    # windows of 4 frames every 2 frames (80 points each), drawing 100 points: repeats and overlaps
    ds = CatenaryWindows(tmp_path, "test", points=100, frames_per_window=4, stride=2,
                         features=("xyz", "label"))
    rep = evaluate_model(LabelOracle(), ds, batch_size=3)
    assert rep["schema"] == "catenary"
    assert rep["points_scored"] == n and rep["scenes"] == {"s": n}  # every point once
    assert rep["points"] == n - 10 and rep["predictions"] == 100 * len(ds) > n
    assert rep["overall_accuracy"] == 1.0 and rep["miou"] == 1.0 and rep["mean_accuracy"] == 1.0


# -- reports ---------------------------------------------------------------------------------------


def _report():
    true = np.array([0, 0, 1, 1, 2, 2, 3, 4, 5, 6, 7, 7])
    pred = np.array([0, 1, 1, 1, 2, 0, 3, 4, 5, 6, 7, 2])
    return evaluate_predictions(pred, true, CATENARY)


def test_report_files_are_written_and_parseable(tmp_path):
    rep = _report()
    rep["per_class"][5]["precision"] = float("nan")  # NaN must become null / an empty cell
    paths = write_report(rep, tmp_path / "out", title="robotnet on sim")
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["report.csv", "report.json", "report.md"]
    back = json.loads(paths["json"].read_text())
    assert back["miou"] == pytest.approx(rep["miou"]) and back["matrix"] == rep["matrix"]
    assert back["per_class"][5]["precision"] is None
    with open(paths["csv"], newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert tuple(rows[0]) == CSV_COLUMNS
    assert [r["class"] for r in rows] == CATENARY.names
    assert float(rows[0]["precision"]) == pytest.approx(rep["per_class"][0]["precision"])
    assert int(rows[0]["support"]) == 2 and rows[5]["precision"] == ""
    md = paths["md"].read_text()
    assert "## robotnet on sim" in md


def test_markdown_has_every_class_row_and_the_mean_accuracy_row():
    rep = _report()
    md = report_markdown(rep)
    rows = [line for line in md.splitlines() if line.startswith("| ")]
    names = [r.split("|")[1].strip() for r in rows[1:]]
    assert names == [*CATENARY.names, "**Mean accuracy**"]
    mean_row = rows[-1].split("|")
    assert mean_row[2].strip() == f"{100 * rep['mean_precision']:.2f}"
    assert mean_row[3].strip() == f"{100 * rep['mean_accuracy']:.2f}"
    assert mean_row[4].strip() == f"{100 * rep['miou']:.2f}"
    assert f"OA (overall accuracy): {100 * rep['overall_accuracy']:.2f}" in md
    assert "mIoU" in md and "mean precision" in md


# seed 000 Table 1, columns "Lin et al. [13]" and "PointNet" (precision, IoU per component, %)
_LIN = [(99.79, 99.60), (96.39, 91.91), (95.27, 86.44), (95.23, 92.11), (99.45, 99.16), (99.80, 99.64),
        (92.81, 87.23), (97.36, 93.59)]
_PN = [(99.14, 98.74), (89.67, 76.84), (92.02, 82.23), (93.59, 88.64), (98.99, 98.12), (99.73, 99.34),
       (87.03, 77.87), (96.03, 91.68)]


def _paper_report(values):
    per = [{"id": i, "name": n, "precision": p / 100, "iou": q / 100, "recall": None, "support": 1}
           for i, (n, (p, q)) in enumerate(zip(CATENARY.names, values, strict=True))]
    return {"per_class": per, "mean_precision": float(np.mean([p for p, _ in values])) / 100,
            "miou": float(np.mean([q for _, q in values])) / 100, "mean_accuracy": None,
            "overall_accuracy": None}


def test_table1_markdown_reproduces_the_paper_layout():
    md = table1_markdown({"Lin et al.": _paper_report(_LIN), "PointNet": _paper_report(_PN)}, "catenary")
    lines = md.splitlines()
    assert lines[0] == ("| Point cloud category | Lin et al. Precision | Lin et al. IoU | PointNet Precision "
                        "| PointNet IoU |")
    body = {line.split("|")[1].strip(): [c.strip() for c in line.split("|")[2:-1]] for line in lines[2:11]}
    assert list(body) == [*CATENARY.names, "Mean accuracy"]
    assert body["contact wire"] == ["**99.79**", "**99.60**", "99.14", "98.74"]  # best of the row in bold
    mean = body["Mean accuracy"]
    assert mean[0].startswith("**") and mean[1].startswith("**") and not mean[2].startswith("**")
    # the paper prints 97.01, 93.71, 94.52, 89.18 (it averaged unrounded values)
    assert [float(c.strip("*")) for c in mean] == pytest.approx([97.01, 93.71, 94.52, 89.18], abs=0.011)
    assert "| Lin et al. | – | – | 93.71 | 97.01 |" in md


def test_table1_markdown_bad_inputs():
    with pytest.raises(ParameterError):
        table1_markdown({}, "catenary")
    with pytest.raises(SchemaMismatch):
        table1_markdown({"m": _report()}, "s3dis")


def test_bad_reports_and_failed_writes_leave_nothing(tmp_path):
    with pytest.raises(ParameterError, match="per_class"):
        write_csv({}, tmp_path / "r.csv")
    with pytest.raises(ParameterError):
        write_csv({"per_class": [{"no": "name"}]}, tmp_path / "r.csv")
    with pytest.raises(ParameterError):
        write_csv({"per_class": [{"name": "a", "precision": "high"}]}, tmp_path / "r.csv")
    with pytest.raises(WriteError):
        write_json(_report(), tmp_path / "missing" / "r.json")
    assert list(tmp_path.iterdir()) == []


# -- the `evaluate` command ------------------------------------------------------------------------


def _catenary_dataset(root, n_frames=12, per_frame=20, split="test", meta=None):
    from lidarinspect import io
    from lidarinspect.core import PointCloud
    from lidarinspect.io.manifest import Manifest, SceneEntry, write_manifest

    rng = np.random.default_rng(2)
    frame = np.repeat(np.arange(n_frames, dtype=np.int32), per_frame)
    n = frame.size
    xyz = np.column_stack([rng.normal(size=n), rng.normal(size=n), 0.1 * frame]) + [1e6, 0, 0]
    label = (np.arange(n) % 8).astype(np.uint8)
    cloud = PointCloud.from_absolute(xyz, fields={"frame": frame, "label": label}, schema="catenary")
    io.write(cloud, root / "s.las")
    write_manifest(Manifest("catenary", "catenary", [SceneEntry("s", "s.las", split, points=n, meta=meta or {})]), root)
    return n


def test_evaluate_command_writes_every_output(tmp_path):
    import typer
    from typer.testing import CliRunner

    from lidarinspect.cli.evaluate_cmd import evaluate
    from lidarinspect.models import create_model
    from lidarinspect.models.checkpoint import save_checkpoint

    data = tmp_path / "data"
    data.mkdir()
    n = _catenary_dataset(data)
    torch.manual_seed(0)
    net = create_model("robotnet", num_classes=8, in_channels=3)
    contract = {"model": {"name": "robotnet", "kwargs": {"num_classes": 8, "in_channels": 3}},
                "schema": CATENARY.to_dict(), "features": ["xyz"], "points_per_sample": 64,
                "normalization": {"dataset": "CatenaryWindows", "frames_per_window": 4, "stride": 2}}
    ckpt = save_checkpoint(tmp_path / "best.safetensors", net, contract)
    app = typer.Typer()
    app.command()(evaluate)
    out = tmp_path / "eval"
    res = CliRunner().invoke(app, [str(ckpt), str(data), "--out", str(out), "--batch-size", "4",
                                   "--device", "cpu"], env={"COLUMNS": "200"})
    assert res.exit_code == 0, res.output
    assert sorted(p.name for p in out.iterdir()) == ["confusion.png", "report.csv", "report.json", "report.md"]
    rep = json.loads((out / "report.json").read_text())
    assert rep["model"] == "robotnet" and rep["split"] == "test" and rep["schema"] == "catenary"
    assert rep["points_scored"] <= n and np.array(rep["matrix"]).sum() == rep["points"]
    assert "Mean accuracy" in (out / "report.md").read_text() and rep["tta"] is False
    tta = CliRunner().invoke(app, [str(ckpt), str(data), "--out", str(tmp_path / "tta"), "--batch-size", "4",
                                   "--device", "cpu", "--tta"])
    assert tta.exit_code == 0, tta.output
    rep_tta = json.loads((tmp_path / "tta" / "report.json").read_text())
    assert rep_tta["tta"] is True and rep_tta["predictions"] == rep["predictions"] and "mirrored" in tta.output
    off = CliRunner().invoke(app, [str(ckpt), str(data), "--out", str(tmp_path / "off"), "--batch-size", "4",
                                   "--device", "cpu", "--no-refine"], env={"COLUMNS": "200"})
    assert off.exit_code == 0, off.output
    rep_off = json.loads((tmp_path / "off" / "report.json").read_text())
    # a catenary model is scored as `segment` labels by default: with the vertical-dropper refinement
    assert rep["refine"] is True and rep_off["refine"] is False
    assert "dropper refinement" in res.output and "dropper refinement" not in off.output
    assert rep_off["predictions"] == rep["predictions"] and rep_off["points"] == rep["points"]
    two = CliRunner().invoke(app, [str(ckpt), str(data), "--out", str(tmp_path / "two"), "--batch-size", "4",
                                   "--device", "cpu", "--shifts", "2"], env={"COLUMNS": "200"})
    assert two.exit_code == 0, two.output
    rep_two = json.loads((tmp_path / "two" / "report.json").read_text())
    assert rep["shifts"] == 1 and rep_two["shifts"] == 2 and "2 window passes (--shifts)" in two.output
    assert rep_two["predictions"] > rep["predictions"] and rep_two["points"] == rep["points"]  # every point, twice seen
    # --knn model: the model's own torch.topk search and eager loops (the default, grid, is the grid kNN and
    # the fused kernels): the same neighbours up to points at equal distances, so the same scores here
    exact = CliRunner().invoke(app, [str(ckpt), str(data), "--out", str(tmp_path / "exact"), "--batch-size", "4",
                                     "--device", "cpu", "--knn", "model"])
    assert exact.exit_code == 0, exact.output
    rep_exact = json.loads((tmp_path / "exact" / "report.json").read_text())
    assert rep["knn"] == "grid" and rep_exact["knn"] == "model"
    assert rep_exact["predictions"] == rep["predictions"]
    agree = np.trace(np.array(rep_exact["matrix"])) - np.trace(np.array(rep["matrix"]))
    assert abs(agree) <= 0.01 * rep["points"]
    wrong = CliRunner().invoke(app, [str(ckpt), str(data), "--knn", "kdtree", "--out", str(tmp_path / "y")])
    assert wrong.exit_code != 0 and "--knn" in str(wrong.exception) and not (tmp_path / "y").exists()
    # a split without scenes is a clear error, not an empty report
    bad = CliRunner().invoke(app, [str(ckpt), str(data), "--split", "train", "--out", str(tmp_path / "x")])
    assert bad.exit_code != 0 and not (tmp_path / "x").exists()



def test_evaluate_says_when_the_data_has_another_label_rule_than_training(tmp_path):
    import typer
    from typer.testing import CliRunner

    from lidarinspect.cli.evaluate_cmd import evaluate
    from lidarinspect.models import create_model
    from lidarinspect.models.checkpoint import save_checkpoint

    net = create_model("robotnet", num_classes=8, in_channels=3)
    contract = {"model": {"name": "robotnet", "kwargs": {"num_classes": 8, "in_channels": 3}},
                "schema": CATENARY.to_dict(), "features": ["xyz"], "points_per_sample": 64,
                "normalization": {"dataset": "CatenaryWindows", "frames_per_window": 4, "stride": 2}}
    ckpt = save_checkpoint(tmp_path / "best.safetensors", net, contract)  # no data.label_rule: "nearest"
    app = typer.Typer()
    app.command()(evaluate)
    reports = {}
    for rule in ("nearest", "dominant"):
        data = tmp_path / rule
        data.mkdir()
        _catenary_dataset(data, meta={"label_rule": rule})
        res = CliRunner().invoke(app, [str(ckpt), str(data), "--out", str(tmp_path / f"eval-{rule}"),
                                       "--batch-size", "4", "--device", "cpu"])
        assert res.exit_code == 0, res.output
        reports[rule] = (res.output, json.loads((tmp_path / f"eval-{rule}" / "report.json").read_text()))
    assert reports["nearest"][1]["label_rule"] == "nearest" and "note:" not in reports["nearest"][0]
    assert reports["dominant"][1]["label_rule"] == "dominant"
    assert "trained on 'nearest' labels but this split is labelled 'dominant'" in " ".join(reports["dominant"][0].split())

def test_mirror_tta_sums_the_evidence_of_the_sample_and_its_mirror_image():
    class LeansOnX(ProbsAsFeatures):
        """Stored probabilities plus a vote for class 0 that grows with x: mirroring cancels it."""

        def forward(self, x):
            boost = torch.zeros_like(x[..., 3:3 + K])
            boost[..., 0] = 5 * x[..., 0]
            return super().forward(x) + boost

    probs = np.array([0.3, 0.6, 0.1])
    item = sample("a", [0, 1], [1, 1], [probs, probs])
    item["points"][:, 0] = 1.0  # x = +1 m: the plain pass says class 0
    seen = {}
    plain = evaluate_model(LeansOnX(), [item], batch_size=1, schema=SCHEMA3,
                           on_scene=lambda s, i, p, lab: seen.setdefault("plain", p))
    tta = evaluate_model(LeansOnX(), [item], batch_size=1, schema=SCHEMA3, mirror=("xyz", "rgb"),
                         on_scene=lambda s, i, p, lab: seen.setdefault("tta", p))
    assert seen["plain"].tolist() == [0, 0] and plain["miou"] == 0.0
    assert seen["tta"].tolist() == [1, 1] and tta["miou"] == 1.0  # the boosts cancel: the stored 0.6 wins
    assert tta["predictions"] == plain["predictions"] == 2  # one fused prediction per point and sample
    with pytest.raises(ParameterError, match="may not mirror"):
        evaluate_model(LeansOnX(), [item], batch_size=1, schema=SCHEMA3, mirror=("xyz", "probs"))


def test_the_grid_knn_and_fused_kernels_score_as_the_models_own_search():
    """evaluate_model(knn="grid") (what `evaluate` runs on CPU) gives the report of knn="model" on
    points without ties at equal distances: the same neighbours, the same loops' arithmetic."""
    from lidarinspect.models import create_model

    torch.manual_seed(0)
    net = create_model("robotnet", num_classes=3, in_channels=3)
    rng = np.random.default_rng(5)
    items = [{"points": rng.random((96, 3)).astype(np.float32) * [3.0, 1.0, 2.0], "labels": rng.integers(0, 3, 96),
              "index": np.arange(96) + 96 * (i % 2), "scene": "s"} for i in range(6)]
    reports = {knn: evaluate_model(net, items, batch_size=4, schema=SCHEMA3, knn=knn) for knn in ("grid", "model")}
    assert reports["grid"]["matrix"] == reports["model"]["matrix"]
    assert reports["grid"]["miou"] == reports["model"]["miou"]
    with pytest.raises(ParameterError, match="knn"):
        evaluate_model(net, items, knn="kdtree")


def test_a_refiner_post_processes_each_scene_before_it_is_scored():
    calls, seen = [], {}

    def to_label_c(scene, index, pred):
        calls.append((scene, index.tolist(), pred.tolist()))
        return np.where(index == 0, 2, pred)  # point 0 of every scene becomes class c

    rep = evaluate_model(ProbsAsFeatures(), DATASET, batch_size=2, schema=SCHEMA3, refine=to_label_c,
                         on_scene=lambda s, i, p, lab: seen.setdefault(s, p.tolist()))
    assert [c[0] for c in calls] == ["a", "b"] and calls[0][1] == [0, 1, 2, 3, 4, 5]
    assert calls[0][2][:5] == [0, 1, 1, 2, 1]  # the fused argmax goes in
    assert seen["a"][0] == 2 and seen["b"][0] == 2  # what the refiner returned is what is scored
    plain = np.array(evaluate_model(ProbsAsFeatures(), DATASET, batch_size=2, schema=SCHEMA3)["matrix"])
    moved = plain.copy()
    moved[0, 0] -= 1  # a/0: truth a, was a, now c
    moved[0, 2] += 1
    assert np.array(rep["matrix"]).tolist() == moved.tolist()  # b/0 (truth c) was c already


def test_dropper_refiner_applies_the_segment_rule_to_each_scene_of_a_dataset(tmp_path):
    from lidarinspect import io
    from lidarinspect.core import PointCloud
    from lidarinspect.core.schema import get_schema
    from lidarinspect.data import CatenaryWindows
    from lidarinspect.io.manifest import Manifest, SceneEntry, write_manifest
    from lidarinspect.models.refine import vertical_droppers
    from lidarinspect.train.evaluate import dropper_refiner

    rng = np.random.default_rng(3)
    frame = np.repeat(np.arange(6, dtype=np.int32), 10)
    xyz = np.column_stack([rng.uniform(-0.3, 0.3, 60), rng.uniform(5.2, 6.6, 60), 0.04 * frame])
    cloud = PointCloud(xyz, fields={"frame": frame, "label": np.zeros(60, np.uint8)}, schema="catenary")
    io.write(cloud, tmp_path / "s.las")
    write_manifest(Manifest("catenary", "catenary", [SceneEntry("s", "s.las", "test", points=60)]), tmp_path)
    ds = CatenaryWindows(tmp_path, "test", points=16, frames_per_window=2)
    pred = rng.choice([1, 4, 0], size=60, p=[0.2, 0.6, 0.2])
    index = np.arange(5, 60)  # points never drawn into a sample are left out
    back = io.read(tmp_path / "s.las")
    got = dropper_refiner(ds, get_schema("catenary"))("s", index, pred[index])
    want = vertical_droppers(back.xyz[index], frame[index], pred[index], get_schema("catenary"))
    assert np.array_equal(got, want) and not np.array_equal(got, pred[index])
    with pytest.raises(ParameterError, match="needs a catenary model"):
        dropper_refiner(ds, get_schema("s3dis"))
