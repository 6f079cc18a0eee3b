"""The benchmarks' catenary survey, and real ``segment`` batches of it (segment_batches_bench, knn_bench).

A --km catenary survey is simulated once under ``work`` (seed 9100, as segment_bench, test split;
:func:`survey_path`, also for refine_bench and context_bench) and cut into samples exactly as ``lidarinspect segment`` cuts them (the shipped robotnet-catenary,
frame stride auto), stacked into batches of 8.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np


def survey_path(km: float, speed: float, work: Path) -> Path:
    """The LAS of the --km survey at ``speed`` m/s under ``work`` (simulated on first use)."""
    from lidarinspect.cli import main as cli

    survey = work / f"cat_{km:g}km_{speed:g}mps" / "catenary-s9100.las"
    if not survey.is_file():
        cli(["simulate", "catenary", "--km", str(km), "--speed", str(speed), "--seed", "9100",
             "--split", "test", "-o", str(survey.parent)])
    return survey


def survey_batches(km: float, speed: float, count: int, work: Path) -> tuple[Path, list[np.ndarray]]:
    """(the survey's LAS path, up to ``count`` batches (8, 512, C) float32 of its samples)."""
    from lidarinspect.io import read
    from lidarinspect.preprocess.features import model_features
    from lidarinspect.segment.engine import Segmenter

    survey = survey_path(km, speed, work)
    cloud = read(survey)
    seg = Segmenter(scene="catenary")
    _, _, plan = seg.load("catenary")
    lo, hi = cloud.xyz.min(0), cloud.xyz.max(0)
    samples = []
    for idx, center in seg.samples(cloud, plan, (lo, hi)):
        local = cloud.xyz[idx]
        samples.append(model_features(plan.features, local - center, {}, local=local, lo=lo, hi=hi,
                                      intensity_scale=plan.intensity_scale, where=str(survey)))
        if len(samples) == 8 * count:
            break
    return survey, [np.stack(samples[i:i + 8]) for i in range(0, len(samples) - 7, 8)]
