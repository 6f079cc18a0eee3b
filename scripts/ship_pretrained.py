"""Evaluate a trained checkpoint on held-out scenes and ship it as a pretrained model with a card.

Writes ``src/lidarinspect/models/pretrained/NAME.safetensors`` (the checkpoint, its contract
extended with ``metrics.test``, ``metrics.test_default`` (the labels ``evaluate`` gives by default,
``scripts/record_default_score.py``) and ``pretrained``) and ``NAME.md`` (the model card).

    python scripts/ship_pretrained.py runs/robotnet/best.safetensors data/catenary \\
        --name robotnet-catenary --seconds 1500 --command "scripts/train_default_models.sh"
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path
from typing import Any

import torch

from lidarinspect.cli.evaluate_cmd import dataset_from_contract, record_default
from lidarinspect.core.errors import ParameterError, ReadError
from lidarinspect.core.schema import ClassSchema
from lidarinspect.data import field_percentile
from lidarinspect.models import load_checkpoint, save_checkpoint
from lidarinspect.models.complexity import count_parameters
from lidarinspect.models.pretrained import PRETRAINED_DIR, pretrained_info
from lidarinspect.models.refine import refinable
from lidarinspect.train.evaluate import dropper_refiner, evaluate_model
from lidarinspect.train.report import report_markdown

SHIFTS = 4  # the window passes a catenary card also scores (`segment --shifts 4`)


def card_markdown(name: str, contract: dict[str, Any], test: dict[str, Any], params: int, seconds: float,
                  eval_seconds: float, command: str, threads: int, tta: dict[str, Any] | None = None,
                  variants: dict[str, dict[str, Any]] | None = None, refined: dict[str, Any] | None = None,
                  default: dict[str, Any] | None = None) -> str:
    """The model card. ``refined``: a catenary model's scores with the vertical-dropper refinement
    (``segment``'s and ``evaluate``'s default for it); ``test`` and ``tta`` are then the model alone.
    ``default``: the figures of ``evaluate``'s defaults (``evaluate_cmd.held_out``); a building model's
    card states them, scored with overlapping blocks."""
    cfg = contract.get("config") or {}
    data = contract.get("data") or {}
    scenes = data.get("scenes") or {}
    info = pretrained_info(name)
    schema = ClassSchema.from_dict(contract["schema"])
    norm = contract["normalization"]
    lines = [
        f"# Model card: `{name}`", "",
        f"**Task.** {info.task}. "
        + (f"Default model for the `{info.default_for}` schema." if info.default
           else f"Not the default for the `{info.default_for}` schema: pick it by name (`--model {name}`)."), "",
        "## Model",
        f"- Network: `{contract['model']['name']}` {json.dumps(contract['model']['kwargs'])}, {params:,} parameters.",
        f"- Classes ({len(schema)}): {', '.join(f'{c.id} {c.name}' for c in schema.classes)}; 255 = unlabelled.",
        f"- Input: {contract['points_per_sample']} points per sample, features {contract['features']}.",
        f"- Normalisation: {json.dumps(norm)}.",
        "", "## Training data (simulated; no real data ships or is downloaded)",
        f"- Source: {data.get('kind')} manifest made by `lidarinspect simulate` ({data.get('dataset')} samples).",
    ]
    tested = sorted(test.get("scenes") or scenes.get("test") or [])  # the scenes scored below
    seen = set(scenes.get("train") or []) | set(scenes.get("val") or [])
    if seen & set(tested):
        raise SystemExit(f"test scenes {sorted(seen & set(tested))} were trained or validated on: not held out")
    for split, ids in (("train", scenes.get("train") or []), ("val", scenes.get("val") or []), ("test", tested)):
        lines.append(f"- {split}: {len(ids)} scenes: {', '.join(ids) if ids else '–'}")
    lines += [
        "- The test scenes' seeds were never trained or validated on.",
        "", "## Training budget",
        f"- Epochs: {contract.get('epoch')} of {cfg.get('epochs')} (best validation epoch kept), batch {cfg.get('batch_size')}, "
        f"Adam lr {cfg.get('lr')} ({cfg.get('scheduler')}), class weights {cfg.get('class_weights')}{_share(cfg)}, "
        f"augmentation {cfg.get('augment') or 'none'}, seed {cfg.get('seed')}.",
        f"- Wall time: {seconds / 60:.1f} min of training on a 2-core CPU (torch {torch.__version__}, "
        f"{threads} threads); held-out evaluation {eval_seconds:.0f} s.",
        *_stage_lines(contract.get("stages") or []),
        f"- Reproduce: `{command}`.",
        "", "## Held-out test metrics (every point of every test scene scored)", "",
    ]
    if refined is not None:
        lines += [
            f"`segment` and `evaluate` label with the vertical-dropper refinement by default (no model time): mIoU "
            f"{100 * refined['miou']:.2f} %, mean precision {100 * refined['mean_precision']:.2f} % (below). The "
            "table is the model alone (`--no-refine`).", "",
        ]
    if default is not None and default.get("block_stride") is not None:
        lines += [
            f"`segment` and `evaluate` label with overlapping blocks by default ({default['block_stride']:.2f} m apart, "
            f"`--block-stride auto`): mIoU {100 * default['miou']:.2f} %, mean precision "
            f"{100 * default['mean_precision']:.2f} %, MA {100 * default['mean_accuracy']:.2f} %, OA "
            f"{100 * default['overall_accuracy']:.2f} %; per class IoU: "
            + ", ".join(f"{k} {100 * v:.2f}" for k, v in default["iou"].items() if v is not None)
            + ". The table is the checkpoint's own stride (`--block-stride model`; less model time).", "",
        ]
    lines += [report_markdown(test, f"{name} on the held-out test scenes").strip().replace("## ", "### ", 1), ""]
    flags = "`--tta --no-refine`" if refined is not None else "`segment --tta`, `evaluate --tta`"
    sections = {f"With test-time mirroring ({flags}; twice the model time)": tta}
    sections.update(variants or {})
    for title, rep in sections.items():
        if rep is None:
            continue
        lines += [
            f"## {title}", "",
            f"mIoU {100 * rep['miou']:.2f} %, mean precision {100 * rep['mean_precision']:.2f} %, "
            f"MA {100 * rep['mean_accuracy']:.2f} %, OA {100 * rep['overall_accuracy']:.2f} % on the same scenes; per class IoU: "
            + ", ".join(f"{c['name']} {100 * c['iou']:.2f}" for c in rep["per_class"] if c["iou"] is not None) + ".", "",
        ]
    lines += [
        "## Limits",
        "- Trained on simulated scenes only; real scans differ (materials, noise, clutter) and may need fine-tuning "
        "(`lidarinspect train --init NAME --data YOUR_LABELLED_LAS/ ...`).",
    ]
    return "\n".join(lines) + "\n"


def training_stages(contract: dict[str, Any], path: Path | None) -> list[dict[str, Any]]:
    """The runs that made a checkpoint, oldest first: each fine-tuning run (``train --init``) and
    the runs its weights came from, followed through the ``init`` records while the checkpoints
    can still be read; a shipped model in the chain contributes the stages its contract recorded."""
    from lidarinspect.models.checkpoint import read_contract
    from lidarinspect.models.pretrained import resolve_checkpoint
    from lidarinspect.train import read_log

    stages = []
    while contract is not None:
        cfg = contract.get("config") or {}
        log = path.parent / "log.csv" if path is not None else None
        seconds = (contract.get("pretrained") or {}).get("train_seconds")
        if log is not None and log.is_file() and seconds is None:
            seconds = sum(r["seconds"] for r in read_log(log))
        stages.append({"checkpoint": str(path) if path is not None else None, "epoch": contract.get("epoch"),
                       "epochs": cfg.get("epochs"), "lr": cfg.get("lr"), "class_weights": cfg.get("class_weights"),
                       "common_share": cfg.get("common_share", 1.0),
                       "train_scenes": len(((contract.get("data") or {}).get("scenes") or {}).get("train") or []),
                       "seconds": seconds})
        init = contract.get("init")
        if not init:
            break
        try:
            ckpt = resolve_checkpoint(init["from"])
        except (ReadError, ParameterError):  # an ancestor no longer readable ends the chain
            stages.append({"checkpoint": init["from"], "epoch": init.get("epoch"), "unreadable": True})
            break
        contract, path = read_contract(ckpt.path), ckpt.path
        if contract.get("stages"):  # a shipped model: its card's stages, as it recorded them
            return [*contract["stages"], *stages[::-1]]
    return stages[::-1]


def _share(stage: dict[str, Any]) -> str:
    """', 20 % of the common-class windows per epoch' when a stage trained with ``common_share`` < 1."""
    share = stage.get("common_share")
    return f", {100 * share:.0f} % of the common-class windows per epoch" if share is not None and share < 1 else ""


def _stage_lines(stages: list[dict[str, Any]]) -> list[str]:
    if len(stages) < 2:
        return []
    lines = ["- Trained in stages, each starting from the weights the one before kept (`lidarinspect train --init`):"]
    for i, st in enumerate(stages, 1):
        if st.get("unreadable"):
            lines.append(f"  {i}. `{st['checkpoint']}` (epoch {st.get('epoch')}; its checkpoint is no longer readable)")
            continue
        spent = f", {st['seconds'] / 60:.1f} min" if st.get("seconds") else ""
        lines.append(f"  {i}. {st['train_scenes']} train scenes, epoch {st['epoch']} of {st['epochs']} kept, "
                     f"lr {st['lr']} (cosine), class weights {st['class_weights']}{_share(st)}{spent}")
    total = sum(st.get("seconds") or 0 for st in stages)
    lines.append(f"- Wall time of all stages together: {total / 60:.1f} min of training.")
    return lines


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("checkpoint", type=Path)
    ap.add_argument("data", type=Path, help="dataset folder whose 'test' split holds the held-out scenes")
    ap.add_argument("--name", required=True)
    ap.add_argument("--seconds", type=float, required=True, help="training wall time")
    ap.add_argument("--command", default="scripts/train_default_models.sh")
    ap.add_argument("--batch-size", type=int, default=32)
    ap.add_argument("--threads", type=int, default=int(os.environ.get("OMP_NUM_THREADS", "2")),
                    help="torch threads the training used (for the card)")
    args = ap.parse_args()
    pretrained_info(args.name)  # a known name
    ckpt = load_checkpoint(args.checkpoint)
    model = ckpt.build_model()
    dataset = dataset_from_contract(args.data, "test", ckpt.contract)
    t0 = time.perf_counter()
    test = evaluate_model(model, dataset, args.batch_size, "cpu", schema=ckpt.schema)
    eval_seconds = time.perf_counter() - t0
    mirror = tuple(ckpt.contract["features"])
    tta = evaluate_model(model, dataset, args.batch_size, "cpu", schema=ckpt.schema, mirror=mirror)
    variants, more = {}, {}
    if refinable(ckpt.schema):  # a catenary model: scored with segment's dropper refinement too
        refine = dropper_refiner(dataset, ckpt.schema, float(ckpt.contract["normalization"].get("frame_spacing_m", 0.04)))
        more["test_refine"] = evaluate_model(model, dataset, args.batch_size, "cpu", schema=ckpt.schema, refine=refine)
        more["test_tta_refine"] = evaluate_model(model, dataset, args.batch_size, "cpu", schema=ckpt.schema,
                                                 mirror=mirror, refine=refine)
        shifted = dataset_from_contract(args.data, "test", ckpt.contract, shifts=SHIFTS)
        more["test_shifts4"] = evaluate_model(model, shifted, args.batch_size, "cpu", schema=ckpt.schema)
        more["test_shifts4_refine"] = evaluate_model(model, shifted, args.batch_size, "cpu", schema=ckpt.schema,
                                                     refine=refine)
        more["test_tta_refine_shifts4"] = evaluate_model(model, shifted, args.batch_size, "cpu", schema=ckpt.schema,
                                                         mirror=mirror, refine=refine)
        variants = {"With the vertical-dropper refinement (the default of `segment` and `evaluate`)": more["test_refine"],
                    "With both (`--tta`)": more["test_tta_refine"],
                    f"With {SHIFTS} window passes, model alone (`--shifts {SHIFTS} --no-refine`; {SHIFTS} times the "
                    "model time)": more["test_shifts4"],
                    f"With {SHIFTS} window passes (`--shifts {SHIFTS}`; {SHIFTS} times the model time)":
                        more["test_shifts4_refine"],
                    f"With all three (`--tta --shifts {SHIFTS}`; {2 * SHIFTS} times the model time)":
                        more["test_tta_refine_shifts4"]}
    contract = dict(ckpt.contract)
    norm = dict(contract["normalization"])
    if "intensity" in contract["features"] and "intensity_p99" not in norm:  # a run from before the record
        p99 = field_percentile(args.data, "train", "intensity")
        if p99 is not None:
            contract["normalization"] = {**norm, "intensity_p99": p99}
    for key in ("format", "version", "versions"):
        contract.pop(key, None)
    keep = {k: test[k] for k in ("overall_accuracy", "mean_accuracy", "mean_precision", "miou", "per_class",
                                 "points_scored")}
    contract["metrics"] = {**(contract.get("metrics") or {}), "test": keep,
                           "test_tta": {k: tta[k] for k in keep}, **{n: {k: r[k] for k in keep} for n, r in more.items()}}
    contract["stages"] = training_stages(ckpt.contract, args.checkpoint)
    contract["pretrained"] = {"name": args.name, "train_seconds": round(args.seconds, 1),
                              "command": args.command}
    PRETRAINED_DIR.mkdir(parents=True, exist_ok=True)
    out = save_checkpoint(PRETRAINED_DIR / f"{args.name}.safetensors", model, contract)
    default = record_default(out, args.data)  # metrics.test_default: what `models --pretrained` lists
    card = card_markdown(args.name, contract, test, count_parameters(model), args.seconds, eval_seconds,
                         args.command, args.threads, tta, variants, more.get("test_refine"), default)
    tmp = PRETRAINED_DIR / f".{args.name}.md.tmp"
    tmp.write_text(card, encoding="utf-8")
    tmp.replace(PRETRAINED_DIR / f"{args.name}.md")
    print(card)
    print(f"wrote {out} ({out.stat().st_size / 1024:.0f} KiB) and {args.name}.md")


if __name__ == "__main__":
    main()
