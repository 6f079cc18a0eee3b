"""ConfusionMatrix against hand-computed matrices and a brute-force reference."""

import json
import math

import numpy as np
import pytest
import torch

from lidarinspect.core.errors import ParameterError
from lidarinspect.core.metrics import ConfusionMatrix, nanmean

NAN = math.nan

# K = 5. Class 3 is predicted only on ignored points (so it is absent: NaN everywhere);
# class 4 is predicted once but never true (precision 0, IoU 0, recall NaN).
TARGET = np.array([0, 0, 0, 1, 1, 2, 2, 2, 255, 255])
PRED = np.array([0, 0, 1, 1, 4, 2, 2, 0, 3, 0])
MATRIX = [[2, 1, 0, 0, 0],
          [0, 1, 0, 0, 1],
          [1, 0, 2, 0, 0],
          [0, 0, 0, 0, 0],
          [0, 0, 0, 0, 0]]


def _cm():
    cm = ConfusionMatrix(5)
    cm.update(PRED, TARGET)
    return cm


def assert_same(actual, expected):
    np.testing.assert_allclose(np.asarray(actual, float), np.asarray(expected, float), rtol=0, atol=1e-12)


def test_hand_computed_matrix_and_per_class_metrics():
    cm = _cm()
    assert cm.matrix.dtype == np.int64 and cm.matrix.tolist() == MATRIX
    assert cm.total == 8  # the two ignored targets are skipped
    assert_same(cm.per_class_precision(), [2 / 3, 1 / 2, 1.0, NAN, 0.0])
    assert_same(cm.per_class_recall(), [2 / 3, 1 / 2, 2 / 3, NAN, NAN])
    assert_same(cm.per_class_iou(), [2 / 4, 1 / 3, 2 / 3, NAN, 0.0])


def test_hand_computed_means_exclude_nan_classes():
    cm = _cm()
    assert cm.mean_precision() == pytest.approx((2 / 3 + 1 / 2 + 1 + 0) / 4)
    assert cm.miou() == pytest.approx((1 / 2 + 1 / 3 + 2 / 3 + 0) / 4)
    assert cm.mean_accuracy() == pytest.approx((2 / 3 + 1 / 2 + 2 / 3) / 3)
    assert cm.overall_accuracy() == pytest.approx(5 / 8)


def test_class_true_but_never_predicted():
    cm = ConfusionMatrix(3)
    cm.update([0, 0, 0], [0, 1, 2])
    assert_same(cm.per_class_precision(), [1 / 3, 0.0, 0.0])
    assert_same(cm.per_class_recall(), [1.0, 0.0, 0.0])
    assert_same(cm.per_class_iou(), [1 / 3, 0.0, 0.0])
    assert cm.mean_accuracy() == pytest.approx(1 / 3)


def test_class_absent_from_a_batch_counts_only_where_present():
    cm = ConfusionMatrix(4)
    cm.update([0, 1, 1], [0, 1, 1])  # classes 2, 3 absent from this batch
    assert_same(cm.per_class_iou(), [1, 1, NAN, NAN])
    assert cm.miou() == 1.0 and cm.mean_accuracy() == 1.0
    cm.update([2], [3])  # now 2 is predicted (never true) and 3 true (never predicted)
    assert_same(cm.per_class_iou(), [1, 1, 0, 0])
    assert_same(cm.per_class_precision(), [1, 1, 0, 0])
    assert_same(cm.per_class_recall(), [1, 1, NAN, 0])
    assert cm.miou() == pytest.approx(0.5)
    assert cm.mean_accuracy() == pytest.approx(2 / 3)


def test_ignore_index_and_torch_inputs_of_any_shape():
    cm = ConfusionMatrix(5)
    cm.update(torch.from_numpy(PRED).reshape(2, 5), torch.from_numpy(TARGET).reshape(2, 5))
    assert cm.matrix.tolist() == MATRIX
    custom = ConfusionMatrix(5, ignore_index=-100)
    custom.update(PRED, np.where(TARGET == 255, -100, TARGET))
    assert custom.matrix.tolist() == MATRIX
    uint8 = ConfusionMatrix(5)
    uint8.update(PRED.astype(np.uint8), TARGET.astype(np.uint8))
    assert uint8.matrix.tolist() == MATRIX


def _reference(pred, target, k):
    m = np.zeros((k, k), np.int64)
    for p, t in zip(pred.tolist(), target.tolist(), strict=True):
        if t != 255:
            m[t, p] += 1
    return m


def test_random_against_brute_force_and_merge_equals_one_update():
    rng = np.random.default_rng(0)
    k = 7
    parts, whole = [], ConfusionMatrix(k)
    preds, targets = [], []
    for _ in range(5):
        n = int(rng.integers(0, 200))
        p = rng.integers(0, k, n)
        t = rng.integers(0, k, n)
        t[rng.random(n) < 0.2] = 255
        cm = ConfusionMatrix(k)
        cm.update(p, t)
        parts.append(cm)
        preds.append(p)
        targets.append(t)
    whole.update(np.concatenate(preds), np.concatenate(targets))
    merged = ConfusionMatrix(k)
    for cm in parts:
        assert merged.merge(cm) is merged
    assert np.array_equal(merged.matrix, whole.matrix)
    assert np.array_equal(whole.matrix, _reference(np.concatenate(preds), np.concatenate(targets), k))
    assert merged.miou() == whole.miou()


def test_bad_inputs_raise_parameter_error():
    cm = ConfusionMatrix(3)
    with pytest.raises(ParameterError, match="outside the classes"):
        cm.update([0, 3], [0, 1])
    with pytest.raises(ParameterError, match="outside the classes"):
        cm.update([-1, 0], [0, 255])  # checked even where the target is ignored
    with pytest.raises(ParameterError, match="integer class ids"):
        cm.update(np.array([0.0, 1.0]), [0, 1])
    with pytest.raises(ParameterError, match="2 values"):
        cm.update([0, 1], [0, 1, 2])
    with pytest.raises(ParameterError, match="neither classes"):
        cm.update([0, 1], [0, 7])
    assert cm.total == 0  # nothing was counted by the failed updates
    with pytest.raises(ParameterError):
        cm.merge(ConfusionMatrix(4))
    with pytest.raises(ParameterError):
        ConfusionMatrix(0)
    with pytest.raises(ParameterError, match="is a class id"):
        ConfusionMatrix(3, ignore_index=1)


@pytest.mark.filterwarnings("error")
def test_empty_matrix_is_all_nan_without_warnings():
    cm = ConfusionMatrix(3)
    cm.update([], [])
    assert cm.total == 0
    assert math.isnan(cm.miou()) and math.isnan(cm.mean_accuracy())
    assert math.isnan(cm.overall_accuracy()) and math.isnan(cm.mean_precision())
    assert np.isnan(cm.per_class_iou()).all()
    assert math.isnan(nanmean(np.array([NAN, NAN])))


def test_to_dict_is_json_and_matches_methods():
    cm = _cm()
    d = cm.to_dict(["a", "b", "c", "d", "e"])
    d2 = json.loads(json.dumps(d, allow_nan=False))  # NaN became None
    assert d2["matrix"] == MATRIX and d2["points"] == 8 and d2["num_classes"] == 5
    assert d2["miou"] == pytest.approx(cm.miou())
    assert d2["mean_accuracy"] == pytest.approx(cm.mean_accuracy())
    d_row = d2["per_class"][3]
    assert d_row["name"] == "d" and d_row["iou"] is None and d_row["precision"] is None
    e_row = d2["per_class"][4]
    assert e_row["precision"] == 0.0 and e_row["iou"] == 0.0 and e_row["recall"] is None
    assert e_row["support"] == 0 and e_row["predicted"] == 1
    assert [r["support"] for r in d2["per_class"]] == [3, 2, 3, 0, 0]
    assert cm.to_dict()["per_class"][0]["name"] == "0"
    with pytest.raises(ParameterError):
        cm.to_dict(["a"])


def test_from_matrix_and_reset():
    cm = ConfusionMatrix.from_matrix(np.array(MATRIX))
    assert cm.miou() == _cm().miou()
    cm.reset()
    assert cm.total == 0
    with pytest.raises(ParameterError):
        ConfusionMatrix.from_matrix(np.zeros((2, 3), int))
