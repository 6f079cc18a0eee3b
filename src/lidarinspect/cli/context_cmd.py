"""``lidarinspect train-context``: fit a catenary checkpoint's context stage on scenes it never saw."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from ..core.errors import ParameterError


def train_context(
    checkpoint: Annotated[Path, typer.Argument(help="Catenary checkpoint (.safetensors) or a pretrained name.")],
    data: Annotated[Path, typer.Argument(help="Dataset folder (manifest.json) of labelled scenes the checkpoint "
                                              "was not trained on (`lidarinspect simulate catenary` with new seeds).")],
    split: Annotated[str, typer.Option(help="Split of DATA whose scenes to fit on.")] = "train",
    out: Annotated[Path | None, typer.Option("-o", "--out", help="Where to write the stage (default: "
                                             "CHECKPOINT.context.safetensors beside a checkpoint file; required "
                                             "for a pretrained name).")] = None,
    epochs: Annotated[int, typer.Option(help="Passes over the scenes' points that are not sure.")] = 8,
    hidden: Annotated[int, typer.Option(help="Width of the MLP's two hidden layers.")] = 256,
    lr: Annotated[float, typer.Option(help="Peak learning rate (one-cycle Adam).")] = 2e-3,
    seed: Annotated[int, typer.Option(help="Seed of the MLP's initialisation and batch order.")] = 0,
    threads: Annotated[int | None, typer.Option(help="Torch threads (default: torch's).")] = None,
    score: Annotated[Path | None, typer.Option(help="Also score the fitted stage on this dataset's test split as "
                                               "`evaluate` does by default, and keep the figures in its contract "
                                               "(`lidarinspect models --pretrained` shows them).")] = None,
) -> None:
    """Fit the context stage `segment` and `evaluate` run after a catenary model (see --context there)."""
    import time

    import numpy as np
    from rich.console import Console

    from ..data import as_source
    from ..models.context import (
        RUN_WINDOWS,
        context_features,
        context_path,
        load_context,
        save_context,
        softmax_evidence,
        sure_points,
    )
    from ..models.pretrained import resolve_checkpoint
    from ..segment import SamplingPlan, Segmenter
    from ..train.context import fit_context

    if split not in ("train", "val", "test"):
        raise ParameterError(f"--split must be train, val or test, got {split!r}")
    ckpt = resolve_checkpoint(checkpoint)
    plan = SamplingPlan.from_contract(ckpt.contract)
    if plan.kind != "windows":
        raise ParameterError(f"train-context: {checkpoint} cuts x-y blocks (a building model); the context "
                             "stage reads catenary frame windows")
    if out is None:
        if not Path(checkpoint).suffix == ".safetensors":
            raise ParameterError(f"train-context: give --out for the pretrained model '{checkpoint}' (its file is "
                                 "part of the installed package)")
        out = context_path(checkpoint)
    source = as_source(data)
    entries = source.split(split)
    if not entries:
        raise ParameterError(f"train-context: split '{split}' of {data} has no scenes")
    if score is not None:
        tested = {e.id for e in as_source(score).split("test")}
        if not tested:
            raise ParameterError(f"train-context --score: {score} has no test split to score on")
        overlap = sorted(tested & {e.id for e in entries})
        if overlap:
            raise ParameterError(f"train-context --score: {len(overlap)} test scenes of {score} ({overlap[0]}, …) "
                                 "are ones the stage is fitted on; score it on scenes it never saw")
    trained = set(((ckpt.contract.get("data") or {}).get("scenes") or {}).get("train") or [])
    seen = sorted(e.id for e in entries if e.id in trained)
    if seen:
        raise ParameterError(f"train-context: {len(seen)} of these scenes ({', '.join(seen[:3])}"
                             f"{', …' if len(seen) > 3 else ''}) trained the checkpoint; fit on scenes it never "
                             "saw (simulate new seeds), or its overconfident output there misleads the stage")
    if threads is not None:
        import torch

        torch.set_num_threads(threads)
    console = Console(highlight=False)
    seg = Segmenter(model=str(checkpoint), scene="catenary", refine=False, context=False, threads=threads)
    ids = {c.id: i for i, c in enumerate(ckpt.schema.classes)}
    lut = np.full(256, 255, np.int64)
    for cid, i in ids.items():
        lut[cid] = i
    run_frames = plan.frames_per_window * RUN_WINDOWS
    scenes = []
    t0 = time.perf_counter()
    for e in entries:
        cloud = source.read_cloud(e)
        if "label" not in cloud.fields:
            raise ParameterError(f"train-context: scene '{e.id}' has no 'label' field to fit on")
        pred = seg.predict(cloud)
        keep = pred.votes > 0
        frames = np.asarray(cloud.fields["frame"]).astype(np.int64) if "frame" in cloud.fields else \
            np.floor(cloud.xyz[:, 2] / seg.frame_spacing).astype(np.int64)
        prob = softmax_evidence(pred.logp[keep], pred.votes[keep])
        fit = ~sure_points(prob, ckpt.schema.names)  # the points the stage will relabel
        feats = context_features(cloud.xyz[keep], frames[keep], prob, run_frames, mask=fit)
        scenes.append((feats, lut[np.asarray(cloud.fields["label"]).astype(np.int64)[keep]][fit]))
    predicted = time.perf_counter() - t0
    console.print(f"{len(scenes)} scenes labelled by {ckpt.model_name} in {predicted:.0f} s; fitting the context stage")
    net, info = fit_context(scenes, len(ckpt.schema), hidden=hidden, epochs=epochs, lr=lr, seed=seed,
                            progress=lambda ep, loss: console.print(f"  epoch {ep}/{epochs}: loss {loss:.4f}"))
    extra = {"trained_on": {"data": str(data), "split": split, "scenes": [e.id for e in entries]},
             "fit": {"epochs": epochs, "hidden": hidden, "lr": lr, "seed": seed, "points": int(info["points"]),
                     "points_fitted": "those not sure (models.context.sure_points)",
                     "predict_seconds": round(predicted, 1), "fit_seconds": round(info["seconds"], 1)}}
    save_context(out, net, ckpt, run_frames, extra=extra)
    if score is not None:
        from .evaluate_cmd import held_out
        from .evaluate_cmd import score as score_split

        report = score_split(checkpoint, score, "test", load_context(out, ckpt))[0]
        extra["test"] = held_out(report, score)
        save_context(out, net, ckpt, run_frames, extra=extra)
        console.print(f"held-out test ({score}): mIoU {100 * report['miou']:.2f} %, mean precision "
                      f"{100 * report['mean_precision']:.2f} % (with the dropper refinement)")
    console.print(f"wrote {out} ({int(info['points']):,} points, loss {info['first_loss']:.4f} -> "
                  f"{info['last_loss']:.4f}, {predicted + info['seconds']:.0f} s in all)")
