"""PNG figures: a confusion matrix and training curves (seed 001 Figs. 10–12).

matplotlib is imported only when a plot is drawn, and through its object API with the Agg
canvas (no pyplot, no global backend switch), so plotting works headless and does not
disturb an interactive session. Files are written atomically; the image is exactly
``figsize × dpi`` pixels.

Training curves read the CSV the training loop writes, columns
``epoch, lr, train_loss, train_acc, val_loss, val_acc, val_miou, seconds`` (empty cells,
e.g. epochs without validation, are skipped), or the same rows as a list of dicts.
"""

from __future__ import annotations

import csv
import math
import os
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..core._atomic import atomic_path
from ..core.errors import MissingDependency, ParameterError, ReadError

__all__ = ["plot_confusion", "plot_training_curves", "read_curves", "CURVE_COLUMNS"]

CURVE_COLUMNS = ("epoch", "lr", "train_loss", "train_acc", "val_loss", "val_acc", "val_miou", "seconds")
TRAIN_COLOR = "tab:orange"  # seed 001 Figs. 10-12: orange = training
VAL_COLOR = "tab:blue"  # blue = test / validation


def _figure(figsize: tuple[float, float], dpi: int) -> Any:
    try:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
    except ImportError:
        raise MissingDependency("matplotlib", "all", "plotting") from None
    fig = Figure(figsize=figsize, dpi=dpi, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _save(fig: Any, path: str | os.PathLike, dpi: int) -> Path:
    path = Path(path)
    with atomic_path(path) as tmp, open(tmp, "wb") as fh:
        fig.savefig(fh, format="png", dpi=dpi)
    return path


def plot_confusion(
    matrix: Any,
    class_names: Sequence[str],
    path: str | os.PathLike,
    normalize: bool = True,
    *,
    title: str | None = None,
    figsize: tuple[float, float] | None = None,
    dpi: int = 100,
) -> Path:
    """Draw a K×K confusion matrix (rows = truth, columns = prediction) as a PNG.

    With ``normalize`` each row is divided by its sum (the fraction of a class's points
    given each label; the diagonal is the recall); rows without points stay 0. Cells are
    annotated when K <= 20. Default size: 1 + 0.6 K inches square, at least 5.
    """
    m = np.asarray(matrix, dtype=np.float64)
    if m.ndim != 2 or m.shape[0] != m.shape[1] or m.shape[0] == 0:
        raise ParameterError(f"plot_confusion: expected a K×K matrix, got shape {m.shape}")
    k = m.shape[0]
    names = [str(n) for n in class_names]
    if len(names) != k:
        raise ParameterError(f"plot_confusion: {len(names)} class names for a {k}×{k} matrix")
    if normalize:
        rows = m.sum(axis=1, keepdims=True)
        m = np.divide(m, rows, out=np.zeros_like(m), where=rows > 0)
    side = max(5.0, 1.0 + 0.6 * k)
    fig = _figure(figsize or (side, side), dpi)
    ax = fig.add_subplot()
    im = ax.imshow(m, cmap="Blues", vmin=0.0, vmax=1.0 if normalize else max(float(m.max()), 1.0))
    fig.colorbar(im, ax=ax, fraction=0.046, pad=0.04)
    ax.set_xticks(range(k), names, rotation=45, ha="right", rotation_mode="anchor")
    ax.set_yticks(range(k), names)
    ax.set_xlabel("predicted")
    ax.set_ylabel("true")
    ax.set_title(title or ("confusion matrix (row-normalised)" if normalize else "confusion matrix (points)"))
    if k <= 20:
        top = float(m.max()) or 1.0
        for (i, j), v in np.ndenumerate(m):
            text = f"{v:.2f}" if normalize else f"{int(v)}"
            ax.text(j, i, text, ha="center", va="center", fontsize=8,
                    color="white" if v > 0.6 * top else "black")
    return _save(fig, path, dpi)


def _num(value: Any) -> float:
    if value is None:
        return math.nan
    if isinstance(value, str):
        value = value.strip()
        if not value:
            return math.nan
    try:
        return float(value)
    except (TypeError, ValueError):
        raise ParameterError(f"training curves: {value!r} is not a number") from None


def read_curves(source: str | os.PathLike | Iterable[Mapping[str, Any]]) -> dict[str, np.ndarray]:
    """{column: float64 array} from a training CSV path or an iterable of row dicts (NaN = empty)."""
    if isinstance(source, (str, os.PathLike)):
        path = Path(source)
        try:
            with open(path, newline="", encoding="utf-8") as fh:
                rows = list(csv.DictReader(fh))
        except OSError as exc:
            raise ReadError(f"cannot read the training log: {exc.strerror or exc}", path) from None
        except (csv.Error, UnicodeDecodeError) as exc:
            raise ReadError(f"not a CSV training log: {exc}", path) from None
    else:
        rows = [dict(r) for r in source]
    if not rows:
        raise ParameterError("training curves: no rows (the training log is empty)")
    if not all("epoch" in r for r in rows):
        raise ParameterError(f"training curves: every row needs an 'epoch'; columns are {CURVE_COLUMNS}")
    columns = [c for c in dict.fromkeys(k for r in rows for k in r) if c is not None]
    return {c: np.array([_num(r.get(c)) for r in rows]) for c in columns}


def _line(ax: Any, x: np.ndarray, y: np.ndarray | None, label: str, color: str, style: str = "-") -> bool:
    if y is None:
        return False
    ok = np.isfinite(x) & np.isfinite(y)
    if not ok.any():
        return False
    ax.plot(x[ok], y[ok], style, color=color, label=label, marker="." if ok.sum() < 30 else None)
    return True


def plot_training_curves(
    csv_path_or_rows: str | os.PathLike | Iterable[Mapping[str, Any]],
    path: str | os.PathLike,
    *,
    title: str | None = None,
    figsize: tuple[float, float] = (15.0, 4.5),
    dpi: int = 100,
) -> Path:
    """Three panels over epochs: learning rate; loss (train, val); accuracy (train, val) and
    val mIoU — seed 001 Figs. 10–12 (orange = train, blue = validation). The LR axis is
    logarithmic when the rate spans more than a factor 20."""
    cols = read_curves(csv_path_or_rows)
    x = cols["epoch"]
    fig = _figure(figsize, dpi)
    ax_lr, ax_loss, ax_acc = fig.subplots(1, 3)
    lr = cols.get("lr")
    if _line(ax_lr, x, lr, "train LR", TRAIN_COLOR):
        pos = lr[np.isfinite(lr) & (lr > 0)]
        if pos.size == np.isfinite(lr).sum() and pos.size and pos.max() > 20 * pos.min():
            ax_lr.set_yscale("log")
    ax_lr.set_title("learning rate")
    drawn = _line(ax_loss, x, cols.get("train_loss"), "train loss", TRAIN_COLOR)
    drawn |= _line(ax_loss, x, cols.get("val_loss"), "val loss", VAL_COLOR)
    ax_loss.set_title("loss")
    if drawn:
        ax_loss.legend()
    drawn = _line(ax_acc, x, cols.get("train_acc"), "train accuracy", TRAIN_COLOR)
    drawn |= _line(ax_acc, x, cols.get("val_acc"), "val accuracy", VAL_COLOR)
    drawn |= _line(ax_acc, x, cols.get("val_miou"), "val mIoU", VAL_COLOR, "--")
    ax_acc.set_title("accuracy and mIoU")
    if drawn:
        ax_acc.legend()
    for ax in (ax_lr, ax_loss, ax_acc):
        ax.set_xlabel("epoch")
        ax.grid(True, alpha=0.3)
        if not ax.lines:
            ax.text(0.5, 0.5, "no data", ha="center", va="center", transform=ax.transAxes)
    if title:
        fig.suptitle(title)
    return _save(fig, path, dpi)
