"""Windows of consecutive 2D-LiDAR frames of catenary scenes, as a ``torch`` dataset.

A catenary cloud made with eq. 7 of seed 000 keeps, per point, the ``frame`` (sweep)
it came from. A window is the frames ``[f0, f0 + frames_per_window)`` of one scene;
window starts step by ``stride`` from the first frame, and a last window ending at the
last frame is added, so every frame lies in some window. Each sample holds exactly
``points`` points (300–1000 in seed 000 §5.2–5.3; default 512), recentred in one of two ways
(``recenter``):

* ``'centroid'``: on the window's centroid (every axis), for clouds in any frame.
* ``'travel'``: along the travel axis z only, on the window's mean z; x (across the track) and
  y (up) stay the cloud's local coordinates (relative to its offset), which for a cloud made
  with eq. 7 (x = r cos θ, y = r sin θ, z = d_i, offset 0: what the simulator and the frame
  readers produce) are the sensor frame, so a sample still says how high above the scanner and
  how far from the track centre a point is. Moving a survey by changing its offset changes
  nothing; a cloud whose local origin is not the scanner needs ``'centroid'``.

>>> ds = CatenaryWindows("sim_out/", "train", points=512, frames_per_window=8)  # doctest: +SKIP
>>> s = ds[0]; s["points"].shape, s["labels"].shape                           # doctest: +SKIP
(torch.Size([512, 3]), torch.Size([512]))

Shapes:
    sample["points"]: (points, C) float32 with C = 3 (+1 for "intensity", +k for other fields);
    sample["frames"]: (2,) int64, the window's [f0, f1).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch

from ..core.errors import ParameterError
from ..preprocess.tiling import (
    MAX_SHIFTS,
    SHIFT_RUN_WINDOWS,
    adaptive_windows,
    frame_spacing,
    run_spans,
    shift_offsets,
    shifted_adaptive_windows,
    window_starts,
)
from ._base import PointDataset, check_int
from ._source import Scene

__all__ = ["CatenaryWindows", "RECENTER", "adaptive_windows", "window_starts"]

#: the ways a window may be recentred (see the module docstring)
RECENTER = ("centroid", "travel")


class CatenaryWindows(PointDataset):
    """Windows of ``frames_per_window`` consecutive frames, sampled to ``points`` points each.

    Args:
        manifest_or_folder: a :class:`~lidarinspect.io.manifest.Manifest`, a dataset folder
            with ``manifest.json`` or the manifest path. Every cloud needs ``label`` and ``frame``.
        split: 'train', 'val' or 'test'.
        points: points per sample; a window with fewer is sampled with replacement
            (``sample["replaced"]`` is True).
        frames_per_window: W, the number of consecutive frames in a window.
        stride: frames between window starts (default W: windows do not overlap, except
            the last, which ends at the scene's last frame).
        features: ('xyz',) or ('xyz', 'intensity'), or any other per-point fields after 'xyz'.
        augment: None or ``fn(points, labels, index, rng) -> (points, labels, index)``
            (see :mod:`lidarinspect.data.augment`; rotate about axis 'y' for eq. 7 clouds).
        seed: base seed; sample ``i`` of epoch ``e`` is drawn from ``(seed, e, i)``.
        cache: keep every scene in memory (else at most one, re-read when needed).
        min_points: windows holding fewer points are skipped.
        skip_unlabelled: skip windows with no labelled point (every label 255).
        intensity_scale: factor applied to the intensity feature.
        fill_missing: a cloud without 'intensity' gets zeros instead of raising MissingField.
        recenter: 'centroid' or 'travel' (see the module docstring).
        adaptive: cut windows by point count too: each window ends before the frame that
            would take it past ``points`` points, so dense stretches (masts, cantilevers) get
            short windows and are not thinned by sampling; ``stride`` is then ignored (the
            windows do not overlap).
        cover: every point of every window is in some sample (see :mod:`._base`); for
            evaluation and segmentation.
        shifts: passes of windows, each pass's aligned blocks ``frames_per_window / shifts``
            frames further along (pass 0: the plain windows); a shifted pass keeps only its blocks
            inside a run of ``SHIFT_RUN_WINDOWS`` widths, as ``segment --shifts`` does, so a point is
            in one window of pass 0 and of each pass whose block around it stays inside its run:
            ``evaluate --shifts`` sums their evidence.
        moving: training: every epoch (:meth:`set_epoch`) moves the aligned blocks by an offset
            drawn from ``(seed, epoch)`` in ``[0, frames_per_window)``, so the windows' ends fall on
            other frames each epoch (epoch 0 and ``moving=False``: the plain windows). Not with
            ``shifts`` > 1.
    """

    owner = "CatenaryWindows"

    def __init__(
        self,
        manifest_or_folder: Any,
        split: str,
        points: int = 512,
        frames_per_window: int = 8,
        stride: int | None = None,
        features: Any = ("xyz",),
        augment: Any = None,
        seed: int = 0,
        cache: bool = True,
        *,
        min_points: int = 1,
        skip_unlabelled: bool = True,
        intensity_scale: float = 1.0,
        fill_missing: bool = False,
        recenter: str = "centroid",
        adaptive: bool = False,
        cover: bool = False,
        shifts: int = 1,
        moving: bool = False,
    ) -> None:
        if recenter not in RECENTER:
            raise ParameterError(f"{self.owner}: recenter must be one of {', '.join(RECENTER)}, got {recenter!r}")
        self.recenter = recenter
        self.adaptive = bool(adaptive)
        self.frames_per_window = check_int(self.owner, "frames_per_window", frames_per_window, 1)
        self.stride = self.frames_per_window if stride is None else check_int(self.owner, "stride", stride, 1)
        self.shifts = check_int(self.owner, "shifts", shifts, 1)
        if self.shifts > min(MAX_SHIFTS, self.frames_per_window):
            raise ParameterError(f"{self.owner}: shifts must be at most {min(MAX_SHIFTS, self.frames_per_window)} "
                                 f"(and the window width), got {shifts}")
        self.moving = bool(moving)
        if self.moving and self.shifts > 1:
            raise ParameterError(f"{self.owner}: moving windows (training) and shifts (evaluation) do not combine")
        self.offset = 0  # of this epoch's windows (moving)
        self._spacing: dict[str, float | None] = {}
        super().__init__(
            manifest_or_folder, split, points=points, features=features, augment=augment,
            seed=seed, cache=cache, skip_unlabelled=skip_unlabelled, min_points=min_points,
            intensity_scale=intensity_scale, fill_missing=fill_missing, cover=cover,
        )

    def _required(self) -> tuple[str, ...]:
        return ("frame", *super()._required())

    def _prepare(self, scene: Scene) -> None:
        frame = scene.fields["frame"].astype(np.int64).reshape(-1)
        order = np.argsort(frame, kind="stable")
        scene.extra["order"] = order
        scene.extra["frames"] = frame[order]
        self._spacing[scene.id] = frame_spacing(frame, scene.xyz[:, 2])

    def frame_spacing(self) -> float | None:
        """Median travel (m) per frame over this split's scenes (None if no scene has two frames):
        recorded in a checkpoint's contract so that segmenting can match a survey's density to it."""
        values = [v for v in self._spacing.values() if v is not None]
        return float(np.median(values)) if values else None

    def set_epoch(self, epoch: int) -> None:
        """Draw other points (and augmentations) for every item from now on; with ``moving``, cut
        the windows at this epoch's offset too."""
        super().set_epoch(epoch)
        if not self.moving:
            return
        offset = 0 if self.epoch == 0 else int(
            np.random.default_rng([self.seed, self.epoch, 0x5F1F7]).integers(0, self.frames_per_window))
        if offset != self.offset:
            self.offset = offset
            self._build_items()

    def _ranges(self, frames: np.ndarray, offset: int) -> np.ndarray:
        """(n, 2) [start, end) frames of the windows of one pass (a shifted pass: only its windows
        inside a run of ``SHIFT_RUN_WINDOWS`` widths, as ``segment --shifts`` cuts them)."""
        width = self.frames_per_window
        if self.adaptive and self.offset:  # this epoch's moved windows (training: no run to keep inside)
            return np.array(shifted_adaptive_windows(frames, width, self.points, self.offset), dtype=np.int64).reshape(-1, 2)
        if self.adaptive and offset == 0:
            return np.array(adaptive_windows(frames, width, self.points), dtype=np.int64).reshape(-1, 2)
        if self.adaptive:
            ranges = [r for part, span in run_spans(frames, width * SHIFT_RUN_WINDOWS)
                      for r in shifted_adaptive_windows(frames[part], width, self.points, offset, span)]
            return np.array(ranges, dtype=np.int64).reshape(-1, 2)
        starts = window_starts(int(frames[0]) - offset - self.offset, int(frames[-1]), width, self.stride)
        ranges = [(int(a), int(a) + width) for a in starts]
        if offset:
            unit = width * SHIFT_RUN_WINDOWS
            ranges = [(a, b) for a, b in ranges if a // unit == (b - 1) // unit]
        return np.array(ranges, dtype=np.int64).reshape(-1, 2)

    def _index(self, scene: Scene) -> list[tuple]:
        frames = scene.extra["frames"]
        ranges = np.concatenate([self._ranges(frames, o) for o in shift_offsets(self.frames_per_window, self.shifts)])
        starts, ends = ranges[:, 0], ranges[:, 1]
        lo = np.searchsorted(frames, starts, "left")
        hi = np.searchsorted(frames, ends, "left")
        labelled = np.concatenate([[0], np.cumsum(self.labelled(scene)[scene.extra["order"]])])
        keep = (hi - lo) >= self.min_points
        if self.skip_unlabelled:
            keep &= (labelled[hi] - labelled[lo]) > 0
        return [(int(s), int(e), int(a), int(b))
                for s, e, a, b in zip(starts[keep], ends[keep], lo[keep], hi[keep], strict=True)]

    def _window(self, scene: Scene, params: tuple) -> tuple[np.ndarray, np.ndarray]:
        _, _, lo, hi = params
        cand = scene.extra["order"][lo:hi]
        center = scene.xyz[cand].mean(axis=0)
        if self.recenter == "travel":
            center[:2] = 0.0  # the sample keeps the local (sensor-frame) x, y
        return cand, center

    def _extra(self, scene: Scene, params: tuple) -> dict[str, Any]:
        return {"frames": torch.tensor([params[0], params[1]], dtype=torch.int64)}

    def windows(self) -> list[tuple[str, int, int]]:
        """(scene id, f0, f1) of every item (window), in item order."""
        return [(self.entries[s].id, p[0], p[1]) for s, p in self._items]
