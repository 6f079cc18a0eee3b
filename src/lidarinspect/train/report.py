"""Write evaluation reports as JSON, CSV and Markdown (seed 000 Table 1 layout).

A *report* is the dict of :meth:`ConfusionMatrix.to_dict` /
:func:`~lidarinspect.train.evaluate.evaluate_model`: ``overall_accuracy``,
``mean_accuracy``, ``mean_precision``, ``miou``, ``per_class`` (list of {id, name,
precision, recall, iou, support, predicted}; fractions in [0, 1], None when undefined)
and ``matrix``. JSON and CSV keep fractions; Markdown prints percentages with two
decimals as the paper does.

Seed 000 Table 1 has the components as rows, a Precision and an IoU column per model and a
last "Mean accuracy" row. The numbers in that row are the column means — mean precision
under Precision, mIoU under IoU (9 of its 10 values match to 0.01) — so
:func:`table1_markdown` prints those there, and adds the mean class accuracy (MA, mean
recall) and overall accuracy (OA) in a second table. Every file is written atomically.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from ..core._atomic import atomic_path
from ..core.errors import ParameterError, SchemaMismatch
from ..core.schema import ClassSchema, get_schema

__all__ = [
    "write_json",
    "write_csv",
    "write_markdown",
    "report_markdown",
    "table1_markdown",
    "write_report",
    "CSV_COLUMNS",
]

CSV_COLUMNS = ("class", "precision", "recall", "iou", "support")


def _clean(value: Any) -> Any:
    """JSON-safe copy: NaN/inf → None, numpy scalars/arrays → Python values."""
    if isinstance(value, Mapping):
        return {str(k): _clean(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_clean(v) for v in value]
    if hasattr(value, "tolist") and not isinstance(value, (str, bytes)):  # numpy scalar/array
        return _clean(value.tolist())
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def _per_class(report: Mapping[str, Any]) -> list[Mapping[str, Any]]:
    try:
        rows = report["per_class"]
    except (KeyError, TypeError):
        raise ParameterError("not an evaluation report: it has no 'per_class' list") from None
    if not isinstance(rows, list) or not all(isinstance(r, Mapping) and "name" in r for r in rows):
        raise ParameterError("malformed evaluation report: 'per_class' must be a list of dicts with 'name'")
    return rows


def _write_text(text: str, path: str | os.PathLike) -> Path:
    path = Path(path)
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8", newline="")
    return path


def write_json(report: Mapping[str, Any], path: str | os.PathLike) -> Path:
    """The report as indented JSON (NaN written as null)."""
    text = json.dumps(_clean(report), indent=2, allow_nan=False) + "\n"
    return _write_text(text, path)


def write_csv(report: Mapping[str, Any], path: str | os.PathLike) -> Path:
    """One row per class: class, precision, recall, iou, support (fractions; empty = undefined)."""
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(CSV_COLUMNS)
    for row in _per_class(report):
        try:
            writer.writerow([row["name"], *(_csv_num(row.get(k)) for k in ("precision", "recall", "iou")),
                             int(row.get("support") or 0)])
        except (TypeError, ValueError) as exc:
            raise ParameterError(f"malformed evaluation report, class '{row['name']}': {exc}") from None
    return _write_text(buf.getvalue(), path)


def _csv_num(value: Any) -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return ""
    return repr(float(value))


def _pct(value: Any, bold: bool = False) -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "–"
    text = f"{100.0 * float(value):.2f}"
    return f"**{text}**" if bold else text


def _cell(text: Any) -> str:
    return str(text).replace("|", "\\|")


def report_markdown(report: Mapping[str, Any], title: str | None = None) -> str:
    """One model's report as a Markdown table in the seed 000 Table 1 layout (values in %).

    Rows are the components, then a "Mean accuracy" row holding mean precision, MA (mean
    recall) and mIoU; below it the summary figures (MA, mIoU, mean precision, OA).
    """
    rows = _per_class(report)
    lines = [f"## {title}", ""] if title else []
    lines += ["| Point cloud category | Precision | Recall | IoU | Support |",
              "|---|---:|---:|---:|---:|"]
    for r in rows:
        lines.append(f"| {_cell(r['name'])} | {_pct(r.get('precision'))} | {_pct(r.get('recall'))} | "
                     f"{_pct(r.get('iou'))} | {int(r.get('support') or 0):,} |")
    total = sum(int(r.get("support") or 0) for r in rows)
    lines.append(f"| **Mean accuracy** | {_pct(report.get('mean_precision'))} | "
                 f"{_pct(report.get('mean_accuracy'))} | {_pct(report.get('miou'))} | {total:,} |")
    lines += [
        "",
        f"- MA (mean class accuracy = mean recall): {_pct(report.get('mean_accuracy'))} %",
        f"- mIoU: {_pct(report.get('miou'))} %",
        f"- mean precision: {_pct(report.get('mean_precision'))} %",
        f"- OA (overall accuracy): {_pct(report.get('overall_accuracy'))} %",
        f"- points scored: {int(report.get('points', total)):,}",
        "",
        "Means are over the classes present in truth or prediction (MA: in truth); "
        "– = undefined (class absent).",
        "",
    ]
    return "\n".join(lines)


def table1_markdown(results: Mapping[str, Mapping[str, Any]], schema: str | ClassSchema) -> str:
    """Several models side by side as in seed 000 Table 1: per component, precision and IoU
    per model (%), best of each row in bold; last row "Mean accuracy" (mean precision, mIoU),
    then a table of MA (mean recall), OA, mIoU and mean precision per model."""
    if not results:
        raise ParameterError("table1_markdown: no results given (expected {model name: report})")
    schema = get_schema(schema)
    models = list(results)
    by_model: dict[str, dict[str, Mapping[str, Any]]] = {}
    for name, rep in results.items():
        per = {str(r["name"]): r for r in _per_class(rep)}
        unknown = sorted(set(per) - set(schema.names))
        if unknown:
            raise SchemaMismatch(f"table1_markdown: model '{name}' reports classes {unknown} "
                                 f"that schema '{schema.name}' does not have")
        by_model[name] = per

    head = "| Point cloud category | " + " | ".join(f"{_cell(m)} Precision | {_cell(m)} IoU" for m in models) + " |"
    lines = [head, "|---|" + "---:|---:|" * len(models)]

    def row(label: str, cells: list[tuple[Any, Any]]) -> str:
        best_p = _best([c[0] for c in cells])
        best_i = _best([c[1] for c in cells])
        parts = [f"{_pct(p, p is not None and p == best_p and len(cells) > 1)} | "
                 f"{_pct(i, i is not None and i == best_i and len(cells) > 1)}" for p, i in cells]
        return f"| {label} | " + " | ".join(parts) + " |"

    for cls in schema.names:
        cells = [(by_model[m].get(cls, {}).get("precision"), by_model[m].get(cls, {}).get("iou"))
                 for m in models]
        lines.append(row(_cell(cls), cells))
    lines.append(row("Mean accuracy", [(results[m].get("mean_precision"), results[m].get("miou"))
                                       for m in models]))
    lines += ["", "| Model | MA (mean class accuracy) | OA | mIoU | Mean precision |", "|---|---:|---:|---:|---:|"]
    for m in models:
        r = results[m]
        lines.append(f"| {_cell(m)} | {_pct(r.get('mean_accuracy'))} | {_pct(r.get('overall_accuracy'))} | "
                     f"{_pct(r.get('miou'))} | {_pct(r.get('mean_precision'))} |")
    lines += ["", "Values in %. \"Mean accuracy\" row: mean precision and mIoU over the components, as in "
              "seed 000 Table 1; bold = best of the row.", ""]
    return "\n".join(lines)


def _best(values: list[Any]) -> float | None:
    finite = [float(v) for v in values if v is not None and math.isfinite(float(v))]
    return max(finite) if finite else None


def write_markdown(report: Mapping[str, Any], path: str | os.PathLike, title: str | None = None) -> Path:
    """:func:`report_markdown` written to ``path``."""
    return _write_text(report_markdown(report, title), path)


def write_report(
    report: Mapping[str, Any], out_dir: str | os.PathLike, stem: str = "report", title: str | None = None,
) -> dict[str, Path]:
    """Write ``<stem>.json``, ``<stem>.csv`` and ``<stem>.md`` into ``out_dir`` (created if
    missing); returns {"json": path, "csv": path, "md": path}."""
    out = Path(out_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        from ..core.errors import WriteError

        raise WriteError(f"cannot create the output folder: {exc.strerror or exc}", out) from None
    return {
        "json": write_json(report, out / f"{stem}.json"),
        "csv": write_csv(report, out / f"{stem}.csv"),
        "md": write_markdown(report, out / f"{stem}.md", title),
    }
