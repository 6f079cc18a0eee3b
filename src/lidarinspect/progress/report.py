"""The progress report: JSON result, Markdown and self-contained HTML with plots, deviation heat map.

:func:`write_report` writes into a folder:

* ``progress.json`` — :meth:`ProgressRun.to_dict` (registration, completion, classes,
  elements, deviation, extras, the seed-001 message);
* ``completion.png`` (completion per class, bars), ``deviation.png`` (histogram of the
  scan-to-design distances), ``status_map.png`` (top-down map of the elements coloured by
  status, extra objects marked);
* ``report.md`` and ``report.html`` (the same content; the HTML embeds the plots);
* ``deviation.ply`` — the scan in design coordinates with fields ``deviation`` (m),
  ``design_element``, ``extra_object`` (cluster id of ``extras``, -1: none) and an rgb heat map
  (blue 0 → red ≥ 2 × tolerance).

Every file is written to a temporary name and renamed; matplotlib is imported lazily.
"""

from __future__ import annotations

import base64
import html
import json
from pathlib import Path
from typing import Any

import numpy as np

from ..core._atomic import atomic_path
from ..core.errors import WriteError
from ..core.pointcloud import PointCloud
from .pipeline import ProgressRun, run_warnings

__all__ = ["write_report", "heatmap_cloud"]

STATUS_COLORS = {"built": "#2e9e44", "partial": "#f0a020", "missing": "#d62728", "unobserved": "#9e9e9e"}


def heatmap_cloud(run: ProgressRun) -> PointCloud:
    """The aligned scan with ``deviation``, ``design_element``, ``extra_object`` and a blue → red ``rgb`` ramp."""
    dev = run.result.deviation.astype(np.float32)
    top = 2 * float(run.result.options["tolerance"])
    u = np.clip(dev / top, 0, 1)
    rgb = np.stack([255 * u, 255 * (1 - np.abs(2 * u - 1)), 255 * (1 - u)], axis=1).astype(np.uint8)
    fields = {"deviation": dev, "design_element": run.result.nearest_element, "extra_object": run.result.extra_cluster,
              "rgb": rgb}
    if run.scan_labels is not None:
        fields["label"] = run.scan_labels
    return PointCloud(run.scan.xyz, run.scan.offset, fields=fields, schema="s3dis", metadata={"source": "progress"})


def _plots(run: ProgressRun, out: Path) -> dict[str, Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Rectangle

    paths = {}
    res = run.result
    rows = [c for c in res.classes if c["reference_points"]]
    fig, ax = plt.subplots(figsize=(8, 3.6))
    names = [c["class_name"] for c in rows]
    vals = [c["completion_pct"] if c["completion_pct"] is not None else 0 for c in rows]
    ax.bar(names, vals, color=[np.array(c["color"]) / 255 for c in rows], edgecolor="black")
    for i, c in enumerate(rows):
        ax.text(i, vals[i] + 1.5, "n/a" if c["completion_pct"] is None else f"{vals[i]:.0f}", ha="center", fontsize=8)
    ax.set_ylim(0, 110)
    ax.set_ylabel("completion (%)")
    ax.set_title(f"Completion per class — overall {res.completion['completion_pct']}%")
    ax.tick_params(axis="x", rotation=45)
    fig.tight_layout()
    paths["completion"] = _save(fig, out / "completion.png")
    fig, ax = plt.subplots(figsize=(6, 3.4))
    dev = res.deviation[res.nearest_element >= 0] * 100
    ax.hist(dev, bins=60, color="#3b6fb6")
    ax.axvline(res.options["tolerance"] * 100, color="red", ls="--", label="tolerance")
    ax.set_xlabel(f"scan-to-design distance ({res.deviation_summary['method']}), cm")
    ax.set_ylabel("scan points")
    ax.legend()
    fig.tight_layout()
    paths["deviation"] = _save(fig, out / "deviation.png")
    fig, ax = plt.subplots(figsize=(8, 5))
    for e in sorted(res.elements, key=lambda e: -(e["bbox_max"][0] - e["bbox_min"][0]) * (e["bbox_max"][1] - e["bbox_min"][1])):
        lo, hi = e["bbox_min"], e["bbox_max"]
        slab = e["class_name"] in ("floor", "ceiling")
        ax.add_patch(Rectangle((lo[0], lo[1]), hi[0] - lo[0], hi[1] - lo[1], facecolor=STATUS_COLORS[e["status"]],
                               alpha=0.12 if slab else 0.75, edgecolor="black" if not slab else "none", lw=0.4))
    for x in res.extras:
        lo, hi = x["bbox_min"], x["bbox_max"]
        ax.add_patch(Rectangle((lo[0], lo[1]), hi[0] - lo[0], hi[1] - lo[1], fill=False, edgecolor="#8e24aa", lw=1.2, ls="--"))
    for k, col in STATUS_COLORS.items():
        ax.plot([], [], "s", color=col, label=k)
    ax.plot([], [], "s", mfc="none", mec="#8e24aa", label="extra / out of place")
    ax.autoscale_view()
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1), fontsize=8)
    ax.set_title("Elements by status (top view)")
    fig.tight_layout()
    paths["status_map"] = _save(fig, out / "status_map.png")
    plt.close("all")
    return paths


def _save(fig: Any, path: Path) -> Path:
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=110)
    return path


def _fmt(v: Any, pct: bool = False) -> str:
    if v is None:
        return "n/a"
    if isinstance(v, float):
        return f"{v:.2f}" + ("%" if pct else "")
    return str(v)


def _cm(v: float | None) -> str:
    return "n/a" if v is None else f"{100 * v:.2f} cm"


def _markdown(run: ProgressRun, images: dict[str, str]) -> str:
    d = run.to_dict()
    comp = d["completion"]
    lines = ["# Construction progress report", "",
             f"- scan: `{d['inputs']['scan']}` ({d['inputs']['scan_points']:,} points, labels: {d['inputs']['scan_labels']})",
             f"- design: `{d['inputs']['design']}` ({d['inputs']['reference_points']:,} reference points)",
             f"- **overall completion: {_fmt(comp['completion_pct'], True)}** — elements built {comp['built']}, "
             f"partial {comp['partial']}, missing {comp['missing']}, unobserved {comp['unobserved']}"]
    lines += [f"- **warning**: {w}" for w in run_warnings(d["inputs"])]
    if d["registration"]:
        r = d["registration"]
        lines.append(f"- registration: fitness {r['fitness']:.3f}, inlier RMSE {r['inlier_rmse'] * 100:.2f} cm, "
                     f"rotation {r['rotation_deg']:.3f}°, translation {r['translation_m']:.3f} m")
    dev = d["deviation"]
    lines += [f"- deviation ({dev['method']}): mean {_cm(dev['mean'])}, p95 {_cm(dev['p95'])}, max {_cm(dev['max'])} "
              f"over {dev['points']:,} scan points within {d['options']['extra_distance']} m of the design", "",
              "## Classes", "", "| class | reference pts | scan pts | present | built | partial | missing | unobserved | completion |",
              "|---|---:|---:|:-:|---:|---:|---:|---:|---:|"]
    for c in d["classes"]:
        lines.append(f"| {c['class_name']} | {c['reference_points']:,} | {_fmt(c['scan_points'])} | {'yes' if c['present'] else 'no'} "
                     f"| {c['built']} | {c['partial']} | {c['missing']} | {c['unobserved']} | {_fmt(c['completion_pct'], True)} |")
    lines += ["", f"![completion]({images['completion']})", "", f"![status map]({images['status_map']})", "",
              f"![deviation]({images['deviation']})", "", "## Missing and partial elements", "",
              "| id | name | class | status | completion | coverage | mean deviation |", "|---:|---|---|---|---:|---:|---:|"]
    for e in d["elements"]:
        if e["status"] in ("missing", "partial"):
            lines.append(f"| {e['id']} | {e['name']} | {e['class_name']} | {e['status']} | {_fmt(e['completion'])} "
                         f"| {e['coverage']:.2f} | {_cm(e['deviation']['mean'])} |")
    lines += ["", "## Extra and out-of-place objects", ""]
    if not d["extras"]:
        lines.append("None.")
    for x in d["extras"]:
        what = f"out of place: {x['element_name']} (element {x['element']}), offset {x['offset_m']} m" if x["kind"] == "out_of_place" else "extra"
        lines.append(f"- {x.get('class_name', 'object')} — {x['points']} points at {x['centroid']} — {what}")
    if d["inputs"]["unmapped"]:
        lines += ["", "## Unmapped design types", "", *[f"- {k}: {v}" for k, v in d["inputs"]["unmapped"].items()]]
    return "\n".join(lines) + "\n"


def _html(markdown: str, pngs: dict[str, Path]) -> str:
    """A small Markdown subset (headings, lists, tables, images) → one self-contained HTML page."""
    out, table = [], False
    for line in markdown.splitlines():
        if line.startswith("|"):
            cells = [c.strip() for c in line.strip("|").split("|")]
            if set("".join(cells)) <= set("-:"):
                continue
            tag = "th" if not table else "td"
            out.append(("<table>" if not table else "") + "<tr>" + "".join(f"<{tag}>{_inline(c)}</{tag}>" for c in cells) + "</tr>")
            table = True
            continue
        if table:
            out.append("</table>")
            table = False
        if line.startswith("!["):
            name = line[line.index("(") + 1 : -1]
            data = base64.b64encode(pngs[Path(name).stem].read_bytes()).decode()
            out.append(f'<p><img alt="{html.escape(name)}" src="data:image/png;base64,{data}"></p>')
        elif line.startswith("#"):
            level = len(line) - len(line.lstrip("#"))
            out.append(f"<h{level}>{_inline(line[level:].strip())}</h{level}>")
        elif line.startswith("- "):
            out.append(f"<li>{_inline(line[2:])}</li>")
        elif line.strip():
            out.append(f"<p>{_inline(line)}</p>")
    if table:
        out.append("</table>")
    style = ("body{font-family:sans-serif;max-width:1000px;margin:2em auto;color:#222}table{border-collapse:collapse}"
             "td,th{border:1px solid #ccc;padding:2px 8px;font-size:90%}img{max-width:100%}")
    return f"<!doctype html><html><head><meta charset='utf-8'><title>Construction progress</title><style>{style}</style></head><body>{''.join(out)}</body></html>"


def _inline(text: str) -> str:
    import re

    t = html.escape(text)
    t = re.sub(r"\*\*(.+?)\*\*", r"<b>\1</b>", t)
    return re.sub(r"`(.+?)`", r"<code>\1</code>", t)


def write_report(run: ProgressRun, folder: Any, heatmap: bool = True) -> dict[str, Path]:
    """Write the report files into ``folder`` (created if missing; its parent must exist)."""
    from ..io import write

    out = Path(folder)
    if not out.is_dir():
        if not out.parent.is_dir():
            raise WriteError(f"folder {out.parent} does not exist; create it first", out)
        out.mkdir()
    paths = {"json": out / "progress.json", "markdown": out / "report.md", "html": out / "report.html"}
    with atomic_path(paths["json"]) as tmp:
        tmp.write_text(json.dumps(run.to_dict(), indent=1))
    pngs = _plots(run, out)
    md = _markdown(run, {k: p.name for k, p in pngs.items()})
    with atomic_path(paths["markdown"]) as tmp:
        tmp.write_text(md)
    with atomic_path(paths["html"]) as tmp:
        tmp.write_text(_html(md, pngs))
    paths.update(pngs)
    if heatmap:
        paths["heatmap"] = out / "deviation.ply"
        write(heatmap_cloud(run), paths["heatmap"])
    return paths
