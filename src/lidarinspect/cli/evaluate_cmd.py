"""`lidarinspect evaluate CHECKPOINT DATA`: score a trained model on a split, write the reports.

The checkpoint's contract says which model, schema, features and sample size it was
trained with; the command rebuilds the matching dataset (catenary frame windows or room
blocks), runs the model with per-point fusion of overlapping samples
(:func:`lidarinspect.train.evaluate.evaluate_model`) and writes ``report.json``,
``report.csv``, ``report.md`` (seed 000 Table 1 layout) and ``confusion.png`` into ``--out``.
torch is imported only when the command runs.
"""

from __future__ import annotations

import inspect
from pathlib import Path
from typing import Annotated, Any

import typer

from ..core.errors import ParameterError, ReadError, SchemaMismatch
from .segment_cmd import BLOCK_STRIDE_HELP, parse_block_stride

__all__ = ["evaluate", "dataset_from_contract", "contract_schema", "score", "held_out", "record_default"]

def contract_schema(contract: dict[str, Any]) -> Any:
    """The ClassSchema of a contract (``schema`` is a ClassSchema dict or a name), or None."""
    from ..core.schema import ClassSchema, get_schema

    want = contract.get("schema")
    if want is None:
        return None
    return ClassSchema.from_dict(want) if isinstance(want, dict) else get_schema(want)


def _model_name(contract: dict[str, Any]) -> str:
    model = contract.get("model")
    return str(model.get("name", "model")) if isinstance(model, dict) else str(model or "model")


def _folder_manifest() -> Any:
    try:
        from ..train._data import folder_manifest
    except ImportError:
        return None
    return folder_manifest


def _open_source(data: Path, contract: dict[str, Any]) -> Any:
    from ..data import as_source

    try:
        return as_source(data)
    except ReadError:
        folder_manifest = _folder_manifest() if data.is_dir() else None
        if folder_manifest is None:
            raise
    # a plain folder of labelled clouds, split by file name as the training run split it
    ratios = (contract.get("config") or {}).get("split_ratios") or (0.7, 0.15, 0.15)
    schema = contract_schema(contract)
    return folder_manifest(data, schema.name if schema is not None else None, ratios)


def dataset_from_contract(data: str | Path, split: str, contract: dict[str, Any], block_stride: Any = None,
                          shifts: int = 1) -> Any:
    """The evaluation dataset (no augmentation) matching a checkpoint contract; ``block_stride`` and
    ``shifts``: those of :class:`lidarinspect.segment.Segmenter` (None / 1: the contract's plain samples)."""
    from ..core.schema import get_schema
    from ..data import CatenaryWindows, RoomBlocks
    from ..segment import SamplingPlan

    source = _open_source(Path(data), contract)
    want = contract_schema(contract)
    if want is not None and get_schema(source.schema).names != want.names:
        raise SchemaMismatch(f"the model was trained on schema '{want.name}' ({', '.join(want.names)}) "
                             f"but this dataset uses '{source.schema}'", data)
    plan = SamplingPlan.from_contract(contract).with_block_stride(block_stride).with_shifts(shifts)  # as `segment` reads it
    common: dict[str, Any] = {"augment": None, "cover": True, "points": plan.points, "features": plan.features,
                              "intensity_scale": plan.intensity_scale}
    if plan.kind == "windows":
        return CatenaryWindows(source, split, frames_per_window=plan.frames_per_window, stride=int(plan.stride),
                               recenter=plan.recenter, adaptive=plan.adaptive, shifts=plan.shifts, **common)
    return RoomBlocks(source, split, block_size=plan.block_size, stride=plan.stride, **common)


def _load(checkpoint: Path, device: str) -> tuple[Any, dict[str, Any]]:
    """(model in eval mode on ``device``, contract) of a checkpoint."""
    from ..models.pretrained import resolve_checkpoint

    ckpt = resolve_checkpoint(checkpoint)
    model = getattr(ckpt, "model", None)
    if model is None:
        build = ckpt.build_model
        model = build(device) if inspect.signature(build).parameters else build()
    return model.to(device).eval(), dict(ckpt.contract)


def _context(checkpoint: Path, wanted: bool | None) -> Any:
    """The checkpoint's context stage (None when it has none or ``wanted`` is False)."""
    from ..models.context import context_path, load_context
    from ..models.pretrained import resolve_checkpoint

    if wanted is False:
        return None
    ckpt = resolve_checkpoint(checkpoint)
    path = context_path(ckpt.path) if getattr(ckpt, "path", None) is not None else None
    if path is None or not path.is_file():
        if wanted:
            raise ParameterError(f"--context: {checkpoint} has no context stage ({path}); fit one with "
                                 "`lidarinspect train-context` or drop --context")
        return None
    return load_context(path, ckpt)


def score(checkpoint: Path, data: Path, split: str, stage: Any, *, refine: bool | None = None,
          batch_size: int = 16, device: str = "cpu", num_workers: int = 0, tta: bool = False, knn: str = "grid",
          shifts: int = 1, block_stride: Any = "auto") -> tuple[dict[str, Any], Any, Any, dict[str, Any]]:
    """Score a checkpoint on a split as ``lidarinspect evaluate`` does (its defaults: the dropper
    refinement for a catenary model, overlapping blocks for a building model, the grid kNN), ``stage`` as
    the context stage (None: without). Returns (report, dataset, schema, contract); ``report["refine"]``
    and ``report["block_stride"]`` (None for frame windows) say how it labelled."""
    from ..core.schema import get_schema
    from ..models.refine import refinable
    from ..train.evaluate import context_relabeler, dropper_refiner, evaluate_model, scene_points

    model, contract = _load(checkpoint, device)
    dataset = dataset_from_contract(data, split, contract, block_stride, shifts)
    if len(dataset) == 0:
        raise ParameterError(f"split '{split}' of {data} yields no samples; pick another --split")
    schema = contract_schema(contract) or get_schema(dataset.source.schema)
    spacing = float((contract.get("normalization") or {}).get("frame_spacing_m") or 0.04)
    refine = refinable(schema) if refine is None else refine
    points = scene_points(dataset, spacing)  # one read of a scene for both steps
    report = evaluate_model(model, dataset, batch_size, device, schema=schema, num_workers=num_workers,
                            mirror=tuple(contract["features"]) if tta else None, knn=knn,
                            refine=dropper_refiner(dataset, schema, spacing, points) if refine else None,
                            context=context_relabeler(dataset, stage, spacing, points) if stage is not None else None)
    stride = dataset.stride if hasattr(dataset, "block_size") else None
    return {"refine": refine, "block_stride": stride, **report}, dataset, schema, contract


def held_out(report: dict[str, Any], data: str | Path, split: str = "test") -> dict[str, Any]:
    """What a checkpoint or its context stage keeps of a :func:`score` report (``models --pretrained``
    lists its ``miou``): the data and scenes, the means, per-class IoU, the points scored, how it labelled."""
    return {"data": str(data), "split": split, "points": int(report["points_scored"]),
            **{k: report[k] for k in ("miou", "mean_precision", "mean_accuracy", "overall_accuracy")},
            "iou": {c["name"]: c["iou"] for c in report["per_class"]}, "scenes": sorted(report.get("scenes") or []),
            "refine": bool(report.get("refine")),
            **({"block_stride": report["block_stride"]} if report.get("block_stride") is not None else {})}


def record_default(checkpoint: str | Path, data: str | Path, split: str = "test") -> dict[str, Any]:
    """Score ``checkpoint`` on ``data``'s ``split`` at ``evaluate``'s defaults, without a context stage (a
    stage keeps its own figures), and keep the figures in its contract as ``metrics.test_default``: what
    ``models --pretrained`` lists for a model without a stage. The weights are rewritten unchanged
    (atomically). Returns the figures."""
    from ..data import as_source
    from ..models.checkpoint import load_checkpoint, save_checkpoint

    ckpt = load_checkpoint(checkpoint)
    trained = ckpt.contract.get("data") or {}
    scenes = trained.get("scenes") or {}  # validated on its val_split ('test': an S3DIS test area)
    seen = set(scenes.get("train") or []) | set(scenes.get(trained.get("val_split") or "val") or [])
    if overlap := sorted(seen & {e.id for e in as_source(data).split(split)}):
        raise ParameterError(f"{len(overlap)} {split} scenes of {data} ({overlap[0]}, …) are ones {checkpoint} was "
                             "trained or validated on: its held-out figures need scenes it never saw")
    figures = held_out(score(Path(checkpoint), Path(data), split, None)[0], data, split)
    contract = {**ckpt.contract, "metrics": {**ckpt.metrics, "test_default": figures}}
    save_checkpoint(checkpoint, ckpt.build_model(), contract)
    return figures


def evaluate(
    checkpoint: Annotated[Path, typer.Argument(help="Checkpoint (.safetensors) written by `lidarinspect train`, "
                                                    "or a pretrained name (`lidarinspect models --pretrained`).")],
    data: Annotated[Path, typer.Argument(help="Dataset folder (manifest.json), S3DIS root or folder of labelled clouds.")],
    split: Annotated[str, typer.Option(help="Split to evaluate: train, val or test.")] = "test",
    out: Annotated[Path, typer.Option("-o", "--out", help="Output folder for report.json/.csv/.md and confusion.png (created).")] = Path("eval_out"),
    batch_size: Annotated[int, typer.Option(help="Samples per forward pass.")] = 16,
    device: Annotated[str, typer.Option(help="auto, cpu or cuda.")] = "auto",
    num_workers: Annotated[int, typer.Option(help="DataLoader worker processes.")] = 0,
    tta: Annotated[bool, typer.Option("--tta", help="Test-time augmentation as `segment --tta`: each sample "
                                      "also mirrored across x, the evidence summed.")] = False,
    refine: Annotated[bool | None, typer.Option("--refine/--no-refine", help="Score the labels `segment` gives "
                                                "with its vertical-dropper refinement (messenger points right above "
                                                "a dropper point of their scan frame become dropper): on by default "
                                                "for catenary models, as in `segment`; --no-refine scores the model "
                                                "alone.", show_default=False)] = None,
    context: Annotated[bool | None, typer.Option("--context/--no-context", help="Score the labels `segment` gives "
                                                 "with the model's context stage (NAME.context.safetensors beside "
                                                 "the checkpoint): on by default when it has one, as in `segment`; "
                                                 "--no-context scores without it.", show_default=False)] = None,
    shifts: Annotated[int, typer.Option(help="Score the labels `segment --shifts N` gives: N passes of frame windows, "
                                        "each 1/N of a window further along, the evidence summed (catenary models).")] = 1,
    block_stride: Annotated[str, typer.Option(help=BLOCK_STRIDE_HELP)] = "auto",
    knn: Annotated[str, typer.Option(help="Neighbour search: grid (on CPU the grid kNN and fused kernels, as "
                                          "training's validation and `segment` run them: fastest) or model (the "
                                          "model's own torch.topk search, as the model cards were scored; the same "
                                          "neighbours except the order of points at equal distances).")] = "grid",
) -> None:
    """Evaluate a checkpoint: precision, recall, IoU per class, MA, mIoU, OA (seed 000 §4.3)."""
    if split not in ("train", "val", "test"):
        raise ParameterError(f"--split must be train, val or test, got {split!r}")
    if batch_size < 1:
        raise ParameterError(f"--batch-size must be >= 1, got {batch_size}")
    if num_workers < 0:
        raise ParameterError(f"--num-workers must be >= 0, got {num_workers}")
    if device not in ("auto", "cpu", "cuda"):
        raise ParameterError(f"--device must be auto, cpu or cuda, got {device!r}")
    if knn not in ("grid", "model"):
        raise ParameterError(f"--knn must be grid or model, got {knn!r}")
    import torch

    if device == "auto":
        device = "cuda" if torch.cuda.is_available() else "cpu"
    elif device == "cuda" and not torch.cuda.is_available():
        raise ParameterError("--device cuda: no CUDA device is available; use --device cpu")
    from ..train.plots import plot_confusion
    from ..train.report import report_markdown, write_report

    stage = _context(checkpoint, context)
    report, dataset, schema, contract = score(
        checkpoint, data, split, stage, refine=refine, batch_size=batch_size, device=device,
        num_workers=num_workers, tta=tta, knn=knn, shifts=shifts, block_stride=parse_block_stride(block_stride))
    refine = report.pop("refine")
    block_stride = report.pop("block_stride")
    name = _model_name(contract)
    from ..train._data import scene_label_rules

    rules = set(scene_label_rules(dataset.source, [split]))
    trained = (contract.get("data") or {}).get("label_rule", "nearest" if schema.name == "catenary" else None)
    report = {"model": name, "checkpoint": str(checkpoint), "data": str(data), "split": split, "tta": tta, "refine": refine, "context": stage is not None, "shifts": shifts, "knn": knn,
              "block_stride": block_stride,
              "label_rule": ", ".join(sorted(rules)) or None, **report}
    title = (f"{name}{' + mirrored (--tta)' if tta else ''}{' + context stage' if stage is not None else ''}"
             f"{' + dropper refinement' if refine else ''}"
             f"{f' + {shifts} window passes (--shifts)' if shifts > 1 else ''} on {data} ({split})")
    paths = write_report(report, out, title=title)
    png = plot_confusion(report["matrix"], schema.names, Path(out) / "confusion.png", title=f"confusion: {title}")
    from rich.console import Console
    from rich.markdown import Markdown

    console = Console(highlight=False)
    console.print(Markdown(report_markdown(report, title)))
    console.print(f"wrote {paths['json']}, {paths['csv']}, {paths['md']}, {png}")
    if rules and trained is not None and rules != {trained}:
        console.print(f"note: {name} was trained on '{trained}' labels but this split is labelled "
                      f"'{report['label_rule']}' (`simulate catenary --label-rule`): the scores compare two rules")
