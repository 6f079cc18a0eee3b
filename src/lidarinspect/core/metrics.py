"""Segmentation metrics from a confusion matrix (seed 000 §4.3).

:class:`ConfusionMatrix` counts (truth, prediction) pairs with one ``bincount`` per
update; every metric is derived from the K×K matrix ``M`` (rows = truth, columns =
prediction). For class ``c``: ``TP = M[c, c]``, ``FP = Σ_r M[r, c] - TP``,
``FN = Σ_p M[c, p] - TP``, and

* precision ``TP / (TP + FP)``            (seed 000 §4.3)
* IoU       ``TP / (TP + FP + FN)``       (seed 000 §4.3)
* recall    ``TP / (TP + FN)``            = the accuracy on the points of class ``c``
* MA        mean over classes of recall   ("mean accuracy", seed 000 §4.3; seed 001's
  "average class accuracy")
* OA        ``trace(M) / ΣM``             (overall accuracy)

Undefined values. A class that is neither true nor predicted anywhere is *absent*: all
its metrics are NaN and it is left out of every mean. A class that is true but never
predicted has precision 0 (and recall 0, IoU 0). A class that is predicted but never true
has precision 0 and IoU 0, and recall NaN (it has no points to be accurate on), so it
lowers mean precision and mIoU but not MA.

>>> cm = ConfusionMatrix(3)
>>> cm.update([0, 1, 1, 2], [0, 1, 2, 255])     # pred, target; 255 is skipped
>>> cm.matrix.tolist()
[[1, 0, 0], [0, 1, 0], [0, 1, 0]]
>>> round(cm.miou(), 3)
0.5
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from .errors import ParameterError
from .schema import IGNORE

__all__ = ["ConfusionMatrix", "nanmean"]


def nanmean(values: np.ndarray) -> float:
    """Mean of the finite entries; NaN (without a warning) when there are none."""
    values = np.asarray(values, dtype=np.float64)
    keep = ~np.isnan(values)
    return float(values[keep].mean()) if keep.any() else math.nan


def _as_numpy(x: Any, what: str) -> np.ndarray:
    """A flat numpy view of a numpy array, a torch tensor (any device) or a sequence."""
    if hasattr(x, "detach") and hasattr(x, "cpu"):  # torch tensor, without importing torch
        x = x.detach().cpu().numpy()
    arr = np.asarray(x)
    if arr.size == 0:
        return np.zeros(0, dtype=np.int64)
    if arr.dtype == np.bool_ or not np.issubdtype(arr.dtype, np.integer):
        raise ParameterError(
            f"ConfusionMatrix.update: {what} must be integer class ids, got dtype {arr.dtype}; "
            "take the argmax of the scores first"
        )
    return arr.reshape(-1)


def _ratio(num: np.ndarray, den: np.ndarray) -> np.ndarray:
    """num / den with 0 where den == 0 (the caller sets NaN where the ratio is undefined)."""
    out = np.zeros(num.shape, dtype=np.float64)
    np.divide(num, den, out=out, where=den > 0)
    return out


class ConfusionMatrix:
    """A K×K confusion matrix (rows = truth, columns = prediction) accumulated over batches.

    Args:
        num_classes: K, the number of classes (ids 0..K-1).
        ignore_index: targets equal to this value are skipped (255 = unlabelled).
    """

    def __init__(self, num_classes: int, ignore_index: int = IGNORE) -> None:
        if isinstance(num_classes, bool) or not isinstance(num_classes, (int, np.integer)) or num_classes < 1:
            raise ParameterError(f"ConfusionMatrix: num_classes must be a positive integer, got {num_classes!r}")
        if isinstance(ignore_index, bool) or not isinstance(ignore_index, (int, np.integer)):
            raise ParameterError(f"ConfusionMatrix: ignore_index must be an integer, got {ignore_index!r}")
        if 0 <= ignore_index < num_classes:
            raise ParameterError(
                f"ConfusionMatrix: ignore_index {ignore_index} is a class id (0..{num_classes - 1}); use 255"
            )
        self.num_classes = int(num_classes)
        self.ignore_index = int(ignore_index)
        self._m = np.zeros((self.num_classes, self.num_classes), dtype=np.int64)

    # -- accumulation ------------------------------------------------------------------
    def update(self, pred: Any, target: Any) -> None:
        """Count the pairs of ``pred`` and ``target`` (numpy or torch, any shape; flattened).

        Targets equal to ``ignore_index`` are skipped. Predictions outside 0..K-1 and
        targets outside 0..K-1 that are not ``ignore_index`` raise :class:`ParameterError`.
        """
        p = _as_numpy(pred, "pred")
        t = _as_numpy(target, "target")
        if p.size != t.size:
            raise ParameterError(f"ConfusionMatrix.update: pred has {p.size} values but target has {t.size}")
        if p.size == 0:
            return
        k = self.num_classes
        if p.min() < 0 or p.max() >= k:
            bad = np.unique(p[(p < 0) | (p >= k)])[:10].tolist()
            raise ParameterError(f"ConfusionMatrix.update: predictions {bad} are outside the classes 0..{k - 1}")
        keep = t != self.ignore_index
        t, p = t[keep].astype(np.int64), p[keep].astype(np.int64)
        if t.size and (t.min() < 0 or t.max() >= k):
            bad = np.unique(t[(t < 0) | (t >= k)])[:10].tolist()
            raise ParameterError(
                f"ConfusionMatrix.update: targets {bad} are neither classes 0..{k - 1} "
                f"nor the ignore label {self.ignore_index}"
            )
        self._m += np.bincount(t * k + p, minlength=k * k).reshape(k, k)

    def merge(self, other: ConfusionMatrix) -> ConfusionMatrix:
        """Add the counts of ``other`` (same K and ignore label) to this matrix; returns self."""
        if not isinstance(other, ConfusionMatrix):
            raise ParameterError(f"ConfusionMatrix.merge: expected a ConfusionMatrix, got {type(other).__name__}")
        if other.num_classes != self.num_classes or other.ignore_index != self.ignore_index:
            raise ParameterError(
                f"ConfusionMatrix.merge: cannot merge K={other.num_classes}/ignore={other.ignore_index} "
                f"into K={self.num_classes}/ignore={self.ignore_index}"
            )
        self._m += other._m
        return self

    def reset(self) -> None:
        """Set every count to zero."""
        self._m[:] = 0

    @classmethod
    def from_matrix(cls, matrix: Any, ignore_index: int = IGNORE) -> ConfusionMatrix:
        """A ConfusionMatrix holding the counts of a K×K matrix (e.g. read back from report.json)."""
        m = np.asarray(matrix)
        if m.ndim != 2 or m.shape[0] != m.shape[1] or m.shape[0] < 1:
            raise ParameterError(f"ConfusionMatrix.from_matrix: expected a K×K matrix, got shape {m.shape}")
        if not np.issubdtype(m.dtype, np.integer) or (m < 0).any():
            raise ParameterError("ConfusionMatrix.from_matrix: counts must be non-negative integers")
        cm = cls(m.shape[0], ignore_index)
        cm._m[:] = m
        return cm

    # -- counts ------------------------------------------------------------------------
    @property
    def matrix(self) -> np.ndarray:
        """The K×K int64 counts, rows = truth, columns = prediction (a copy)."""
        return self._m.copy()

    @property
    def total(self) -> int:
        """Number of counted (non-ignored) points."""
        return int(self._m.sum())

    def support(self) -> np.ndarray:
        """(K,) int64: true points per class (row sums)."""
        return self._m.sum(axis=1)

    def predicted(self) -> np.ndarray:
        """(K,) int64: predicted points per class (column sums)."""
        return self._m.sum(axis=0)

    def _parts(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        tp = np.diag(self._m).astype(np.float64)
        fp = self.predicted() - tp
        fn = self.support() - tp
        absent = (self.support() == 0) & (self.predicted() == 0)
        return tp, fp, fn, absent

    # -- per-class metrics -------------------------------------------------------------
    def per_class_precision(self) -> np.ndarray:
        """(K,) TP / (TP + FP); 0 for a class true but never predicted; NaN for an absent class."""
        tp, fp, _, absent = self._parts()
        out = _ratio(tp, tp + fp)
        out[absent] = np.nan
        return out

    def per_class_recall(self) -> np.ndarray:
        """(K,) TP / (TP + FN), the accuracy on each class's points; NaN for a class with no true points."""
        tp, _, fn, _ = self._parts()
        out = _ratio(tp, tp + fn)
        out[self.support() == 0] = np.nan
        return out

    def per_class_iou(self) -> np.ndarray:
        """(K,) TP / (TP + FP + FN); NaN for a class absent from both truth and prediction."""
        tp, fp, fn, absent = self._parts()
        out = _ratio(tp, tp + fp + fn)
        out[absent] = np.nan
        return out

    # -- summaries ---------------------------------------------------------------------
    def mean_precision(self) -> float:
        """Mean of :meth:`per_class_precision` over the classes that are not NaN."""
        return nanmean(self.per_class_precision())

    def miou(self) -> float:
        """Mean IoU over the classes that are not NaN (present in truth or prediction)."""
        return nanmean(self.per_class_iou())

    def mean_accuracy(self) -> float:
        """MA: the mean over classes of the per-class accuracy (= recall, TP / (TP + FN)).

        Seed 000 §4.3 defines MA as "the average of the overall accuracy of all
        categories": the overall accuracy (correct / all) computed on the points of one
        category is exactly that category's recall, and MA averages it over the categories,
        so every class weighs the same however many points it has (unlike
        :meth:`overall_accuracy`). This is also seed 001's "average class accuracy".
        Classes without true points (recall NaN) are left out.

        Note: the "Mean accuracy" row of seed 000 Table 1 prints, under its Precision and
        IoU columns, the column means, i.e. :meth:`mean_precision` and :meth:`miou`
        (9 of its 10 values match those means to 0.01).
        """
        return nanmean(self.per_class_recall())

    def overall_accuracy(self) -> float:
        """OA: correctly labelled points / all counted points; NaN when nothing was counted."""
        total = self._m.sum()
        return float(np.trace(self._m) / total) if total else math.nan

    # -- export ------------------------------------------------------------------------
    def to_dict(self, class_names: Sequence[str] | None = None) -> dict[str, Any]:
        """A JSON-able summary: the means, one entry per class and the matrix (NaN → None).

        Keys: num_classes, ignore_index, points, overall_accuracy, mean_accuracy,
        mean_precision, miou, per_class (list of {id, name, precision, recall, iou,
        support, predicted}), matrix (K lists of K ints).
        """
        k = self.num_classes
        names = [str(i) for i in range(k)] if class_names is None else [str(n) for n in class_names]
        if len(names) != k:
            raise ParameterError(f"ConfusionMatrix.to_dict: {len(names)} class names for {k} classes")
        prec, rec, iou = self.per_class_precision(), self.per_class_recall(), self.per_class_iou()
        sup, pred = self.support(), self.predicted()
        per_class = [
            {"id": c, "name": names[c], "precision": _f(prec[c]), "recall": _f(rec[c]),
             "iou": _f(iou[c]), "support": int(sup[c]), "predicted": int(pred[c])}
            for c in range(k)
        ]
        return {
            "num_classes": k,
            "ignore_index": self.ignore_index,
            "points": self.total,
            "overall_accuracy": _f(self.overall_accuracy()),
            "mean_accuracy": _f(self.mean_accuracy()),
            "mean_precision": _f(self.mean_precision()),
            "miou": _f(self.miou()),
            "per_class": per_class,
            "matrix": self._m.tolist(),
        }

    def __repr__(self) -> str:
        return (f"ConfusionMatrix(num_classes={self.num_classes}, points={self.total}, "
                f"oa={self.overall_accuracy():.4f}, miou={self.miou():.4f})")


def _f(value: float) -> float | None:
    value = float(value)
    return None if math.isnan(value) else value
