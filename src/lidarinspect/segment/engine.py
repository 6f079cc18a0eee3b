"""Label every point of a cloud with a trained network: cut into samples, predict, fuse.

>>> seg = Segmenter()                        # the shipped model for the data's scene type
>>> result = seg.predict(cloud)              # doctest: +SKIP
>>> result.labels                            # (n,) uint8 class ids, one per point, input order

Every point lies in at least one sample (cover sampling); a point predicted several times
(overlapping windows or blocks, repeats inside a sample) gets the argmax of its summed
log-probabilities.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from ..core.errors import MissingField, ParameterError
from ..core.pointcloud import PointCloud
from ..core.schema import IGNORE, ClassSchema
from ..deploy import ALIASES, BACKENDS, KERNELS, KNN_BACKENDS, KNN_SEARCHES, make_backend
from ..models.context import ContextStage, context_path, load_context, softmax_evidence
from ..models.pretrained import default_pretrained, resolve_checkpoint
from ..models.refine import check_refinable, refinable, vertical_droppers
from ..preprocess.features import mirror_x, model_features
from ..preprocess.tiling import MAX_SHIFTS, SHIFT_RUN_WINDOWS
from ._plan import SamplingPlan, check_frame_stride, check_intensity_scale
from ._samples import block_samples, window_samples

__all__ = ["Segmenter", "Prediction", "guess_scene", "SCENES"]

#: scene type → class schema of its default model
SCENES = {"catenary": "catenary", "building": "s3dis"}
#: metres of travel per frame assumed when a catenary cloud has no 'frame' field (1 m/s at 25 Hz)
FRAME_SPACING = 0.04


def guess_scene(cloud: PointCloud) -> str:
    """'catenary' for eq. 7 clouds (a 'frame' field, a catenary schema, or long along z), else 'building'."""
    schema = getattr(cloud.schema, "name", None)
    if schema == "catenary" or "frame" in cloud.fields:
        return "catenary"
    if schema == "s3dis":
        return "building"
    if len(cloud) == 0:
        return "building"
    ext = np.ptp(cloud.xyz, axis=0)
    return "catenary" if ext[2] > 3 * max(ext[0], ext[1], 1e-9) else "building"


@dataclass
class Prediction:
    """Labels (schema class ids, input order) and the fused per-point evidence."""

    labels: np.ndarray
    logp: np.ndarray
    votes: np.ndarray
    samples: int
    seconds: dict[str, float] = field(default_factory=dict)


class Segmenter:
    """A checkpoint ready to label clouds.

    Args:
        model: 'auto' (the shipped model for ``scene``), a pretrained name or a checkpoint path.
        scene: 'catenary' or 'building' (None: guessed per cloud when ``model`` is 'auto').
        backend: inference backend (see :mod:`lidarinspect.deploy`).
        batch_size: samples per forward pass.
        seed: seed of the cover sampling (the same seed gives the same labels).
        threads: torch intra-op threads (None: torch's default).
        frame_spacing: metres per frame used to derive frames from z when a catenary cloud has none.
        tta: test-time augmentation: every sample is labelled as it is and mirrored across x
            (the other side of the track), and the two log-probabilities are summed: +1.4 mIoU
            points on the held-out catenary test scenes, +0.06 on a 10 km one, for twice the model
            time (but -1.6 on the building test scenes, whose rooms are not mirror-symmetric).
        block_stride: metres between the x-y blocks of a block model (buildings): ``'auto'`` (a third
            of the block: every point lies in 3 × 3 overlapping blocks whose evidence is summed; on the
            building test scenes ``evaluate`` printed mIoU 80.59 % against 67.80 % with the training
            stride of 1 m, for ~5.5× the model time), a number, or None (the checkpoint's own stride). Frame-window
            (catenary) models are not affected.
        frame_stride: frame-window (catenary) models: deal the frames into this many interleaved
            sub-surveys (frame f to f mod m) and label each on its own, for a survey recorded slower
            than the model's training data, so that each sub-survey has about the frame spacing the
            model was trained on (the shipped ``robotnet-catenary``: 4 cm, 1 m/s at 25 Hz; 2 lifted mIoU
            from 86.11 to 91.91 % on a 0.5 m/s survey and from 84.70 to 91.06 % at 0.4 m/s, but lowered
            it at 1 m/s: see ``benchmarks/density_bench.py``). 1: all frames together. ``'auto'`` (the
            default): the stride that rule measured (each sub-survey's frames at most 1.05 × the model's
            training spacing apart, ``preprocess.tiling.auto_frame_stride``), decided for each aligned run of 4 windows from its own frames, so it
            follows a robot that changes speed and no chunk or tile boundary changes it; 1 for a
            model whose contract does not record its ``frame_spacing_m``, and in streaming.
            Block (building) models are not affected.
        refine: relabel as dropper the points labelled messenger that lie in the same scan frame
            right above a point labelled dropper (droppers hang vertically; the top clamp sits within
            the range noise of its messenger: :mod:`lidarinspect.models.refine`). ``None`` (the
            default): on for a model whose schema has 'dropper' and 'catenary wire' classes (the
            catenary models), off for others; ``True`` refuses a model without them; ``False`` turns
            it off. It costs no model time; on the 24 held-out catenary test scenes the shipped
            model's dropper IoU rose from 66.67 to 74.31 % and its mIoU from 89.76 to 90.73 %, no
            class lower (stop 33's weights: 64.51 -> 72.37 %, 88.43 -> 89.43 %).
        shifts: frame-window (catenary) models: label every point from this many passes of
            windows, their aligned blocks a window width / ``shifts`` frames apart, and sum the
            evidence, so a point near one pass's window edge is labelled from the middle of
            another's (``shifts`` × the model time). On the held-out catenary test scenes
            ``evaluate --knn model`` printed the shipped model's mIoU 89.76 % (1) and 90.64 % (4) without ``refine``;
            with ``refine`` 90.73 % and 91.67 % (4), with ``tta`` and ``refine`` 91.12 % and 91.88 % (4) (24 test scenes). A shifted pass keeps only its blocks
            inside a run of ``SHIFT_RUN_WINDOWS`` (16) window widths (tiles hold whole runs; a block cut at a run's end would be a
            part window, which scored below none), so the labels still do not depend on chunks, tiles
            or engine. Block (building) models refuse more than 1: their blocks overlap already
            (``block_stride``).
        context: the model's context stage (``NAME.context.safetensors`` beside its checkpoint,
            :mod:`lidarinspect.models.context`): each point relabelled by a small MLP from the
            network's evidence in boxes of 5 cm to 1.5 m around it, after the fusion and before
            ``refine``. ``None`` (the default): on when the model has one (the shipped
            ``robotnet-catenary``); ``True`` refuses a model without one; ``False`` turns it off.
            Streaming (:mod:`lidarinspect.segment.stream`) does not use it: it sees no frames ahead.
        knn: the kNN search of the backends that take one (``torch``, ``torch-aot``; see
            :class:`lidarinspect.deploy.TorchBackend`): ``"grid"`` (the default: a grid of cells
            per sample, exact; ~4× faster than the KD-tree on catenary windows, ~2× on building
            blocks), ``"kdtree"`` (a KD-tree per sample, ~2× faster than ``torch.topk`` with one
            torch thread) or ``"torch"`` (the model's own search). They differ only in the order
            of points at exactly equal distances and in float32 near-ties
            (``benchmarks/knn_bench.py``).
        kernels: how the ``torch`` backend runs RobotNet: ``"fused"`` (the default: every step
            between two matrix products one single-threaded Numba loop,
            :mod:`lidarinspect.models._fused_net`; outputs within float32 rounding of eager's),
            ``"numba"`` (only the per-rank loops fused, the same arithmetic, bit-identical on every
            batch tried; :mod:`lidarinspect.models._fused`) or ``"torch"`` (PyTorch's kernels, on
            every torch thread). ``benchmarks/segment_bench.py --kernels fused,numba,torch``
            measures them. Other backends are not affected.
    """

    def __init__(self, model: str = "auto", scene: str | None = None, backend: str = "torch",
                 batch_size: int = 8, seed: int = 0, threads: int | None = None,
                 frame_spacing: float = FRAME_SPACING, tta: bool = False, block_stride: float | str | None = "auto",
                 frame_stride: int | str = "auto", knn: str = "grid", kernels: str = "fused",
                 refine: bool | None = None, shifts: int = 1, context: bool | None = None) -> None:
        if scene is not None and scene not in SCENES:
            raise ParameterError(f"scene must be one of {', '.join(SCENES)}, got {scene!r}")
        if batch_size < 1:
            raise ParameterError(f"batch_size must be >= 1, got {batch_size}")
        if backend not in BACKENDS and backend not in ALIASES:
            raise ParameterError(f"unknown backend {backend!r}; available: {', '.join(BACKENDS)}")
        if knn not in KNN_SEARCHES:
            raise ParameterError(f"knn must be one of {', '.join(KNN_SEARCHES)}, got {knn!r}")
        if kernels not in KERNELS:
            raise ParameterError(f"kernels must be one of {', '.join(KERNELS)}, got {kernels!r}")
        self.knn, self.kernels = knn, kernels
        if not frame_spacing > 0:
            raise ParameterError(f"frame_spacing must be > 0 m, got {frame_spacing}")
        self.model_spec, self.scene, self.backend_name = str(model), scene, backend
        self.batch_size, self.seed, self.threads, self.frame_spacing = int(batch_size), int(seed), threads, frame_spacing
        self.tta, self.refine = bool(tta), None if refine is None else bool(refine)
        if block_stride is not None and block_stride != "auto" and not (
                isinstance(block_stride, int | float) and block_stride > 0):
            raise ParameterError(f"block_stride must be 'auto', None or a length > 0 m, got {block_stride!r}")
        self.block_stride = block_stride
        self.frame_stride = check_frame_stride(frame_stride)
        if isinstance(shifts, bool) or not isinstance(shifts, int) or not 1 <= shifts <= MAX_SHIFTS:
            raise ParameterError(f"shifts must be a whole number in 1..{MAX_SHIFTS}, got {shifts!r}")
        self.shifts = shifts
        self.context = None if context is None else bool(context)
        self._loaded: dict[str, tuple[Any, Any, SamplingPlan]] = {}
        self._contexts: dict[str, ContextStage | None] = {}

    def load(self, scene: str | None = None) -> tuple[Any, Any, SamplingPlan]:
        """(checkpoint, backend, plan) for ``scene`` (cached)."""
        spec = self.model_spec
        if spec == "auto":
            scene = scene or self.scene
            if scene is None:
                raise ParameterError("model 'auto' needs a scene type: give scene='catenary' or 'building'")
            spec = default_pretrained(SCENES[scene])
        if spec not in self._loaded:
            ckpt = resolve_checkpoint(spec)
            if self.refine:
                check_refinable(ckpt.schema)
            plan = (SamplingPlan.from_contract(ckpt.contract).with_block_stride(self.block_stride)
                    .with_frame_stride(self.frame_stride).with_shifts(self.shifts))
            stage = self._context_stage(ckpt, plan)
            if stage is not None:
                plan = replace(plan, context=True)
            self._contexts[spec] = stage
            name = ALIASES.get(self.backend_name, self.backend_name)
            knn = {"knn": self.knn} if name in KNN_BACKENDS else {}
            if name == "torch":
                knn["kernels"] = self.kernels
            backend = make_backend(name, ckpt.build_model(), threads=self.threads, **knn)
            channels = int(ckpt.model_kwargs.get("in_channels", 3))
            if self.tta:
                mirror_x(np.zeros((1, channels), np.float32), plan.features)  # refuses features it cannot mirror
            views = 2 if self.tta else 1
            backend.warmup((views * self.batch_size, plan.points, channels))  # a compiled backend compiles here
            self._loaded[spec] = (ckpt, backend, plan)
        return self._loaded[spec]

    def _context_stage(self, ckpt: Any, plan: SamplingPlan) -> ContextStage | None:
        """The checkpoint's context stage (``NAME.context.safetensors`` beside it) unless turned off."""
        path = context_path(ckpt.path) if ckpt.path is not None else None
        if self.context is False or path is None or not path.is_file():
            if self.context:
                raise ParameterError(f"context=True, but the model '{ckpt.model_name}' has no context stage "
                                     f"({path or 'no checkpoint file'}); fit one with `lidarinspect train-context`")
            return None
        if plan.kind != "windows":
            raise ParameterError(f"a context stage reads frame windows' runs; the model '{ckpt.model_name}' cuts blocks")
        stage = load_context(path, ckpt)
        if stage.run_frames != plan.frames_per_window * SHIFT_RUN_WINDOWS:
            raise ParameterError(f"context stage {path} reads runs of {stage.run_frames} frames, but this model's "
                                 f"tiles hold runs of {plan.frames_per_window * SHIFT_RUN_WINDOWS}; refit it")
        return stage

    def context_stage(self, scene: str | None = None) -> ContextStage | None:
        """The context stage the labels of ``scene``'s model go through (None: none)."""
        self.load(scene)
        spec = self.model_spec if self.model_spec != "auto" else default_pretrained(SCENES[scene or self.scene])
        return self._contexts.get(spec)

    def refines(self, schema: ClassSchema) -> bool:
        """Whether labels of a model with ``schema`` get the vertical-dropper refinement."""
        return refinable(schema) if self.refine is None else self.refine

    def schema_for(self, cloud: PointCloud) -> ClassSchema:
        return self.load(self.scene or guess_scene(cloud))[0].schema

    # -- prediction ----------------------------------------------------------------------
    def _frames(self, cloud: PointCloud) -> np.ndarray:
        if "frame" in cloud.fields:
            return np.asarray(cloud.fields["frame"]).astype(np.int64).reshape(-1)
        return np.floor(cloud.xyz[:, 2] / self.frame_spacing).astype(np.int64)

    def samples(self, cloud: PointCloud, plan: SamplingPlan, bounds: tuple[np.ndarray, np.ndarray] | None = None,
                ) -> Iterator[tuple[np.ndarray, np.ndarray]]:
        if plan.kind == "windows":
            return window_samples(cloud.xyz, self._frames(cloud), plan, self.seed)
        lo, hi = bounds if bounds is not None else (cloud.xyz.min(axis=0), cloud.xyz.max(axis=0))
        return block_samples(cloud.xyz, lo, hi, plan, self.seed)

    def predict(self, cloud: PointCloud, bounds: tuple[np.ndarray, np.ndarray] | None = None,
                on_batch: Callable[[int], None] | None = None, samples: Any = None,
                scene: str | None = None, use_context: bool = True) -> Prediction:
        """Labels for every point of ``cloud``. ``bounds``: the whole scene's local (lo, hi) when
        ``cloud`` is a tile of a building (block grid, floor height and room_xyz use them).
        ``samples``: an iterable of (idx, center) to use instead of the plan's windows / blocks.
        ``scene``: the scene type of a tile (None: this segmenter's, else guessed from ``cloud``).
        ``use_context``: False skips the model's context stage (streaming, which sees no frames ahead)."""
        if not isinstance(cloud, PointCloud):
            raise ParameterError(f"predict needs a PointCloud, got {type(cloud).__name__}")
        scene = scene or self.scene or guess_scene(cloud)
        ckpt, backend, plan = self.load(scene)
        stage = self.context_stage(scene) if use_context else None
        n, k = len(cloud), len(ckpt.schema)
        logp = np.zeros((n, k), dtype=np.float32)
        votes = np.zeros(n, dtype=np.int32)
        t = {"prepare": 0.0, "model": 0.0, "fuse": 0.0}
        if n == 0:
            return Prediction(np.zeros(0, np.uint8), logp, votes, 0, t)
        lo, hi = bounds if bounds is not None else (cloud.xyz.min(axis=0), cloud.xyz.max(axis=0))
        missing = [f for f in plan.features if f not in ("xyz", "room_xyz") and f not in cloud.fields]
        if missing:
            raise MissingField(f"the model '{ckpt.model_name}' needs input fields {missing}, which "
                               f"{cloud.source or 'the cloud'} lacks; pick another --model")
        if "intensity" in cloud.fields:
            name = (ckpt.contract.get("pretrained") or {}).get("name") or ckpt.model_name
            check_intensity_scale(cloud.fields["intensity"], plan, name, str(cloud.source or "the cloud"))
        batch_idx: list[np.ndarray] = []
        batch_x: list[np.ndarray] = []
        count = 0

        def flush() -> None:
            t1 = time.perf_counter()
            x = np.stack(batch_x)
            if self.tta:  # the mirrored samples in the same forward pass; their evidence adds up
                out = backend(np.concatenate([x, mirror_x(x, plan.features)]))
                out = out[: len(x)] + out[len(x):]
            else:
                out = backend(x)
            t2 = time.perf_counter()
            idx = np.concatenate(batch_idx)
            np.add.at(logp, idx, out.reshape(-1, k))
            np.add.at(votes, idx, 1)
            t["model"] += t2 - t1
            t["fuse"] += time.perf_counter() - t2
            if on_batch is not None:
                on_batch(len(batch_x))
            batch_idx.clear()
            batch_x.clear()

        t0 = time.perf_counter()
        for idx, center in (samples if samples is not None else self.samples(cloud, plan, (lo, hi))):
            local = cloud.xyz[idx]
            fields = {f: cloud.fields[f][idx] for f in plan.features if f in cloud.fields}
            batch_x.append(model_features(plan.features, local - center, fields, local=local, lo=lo, hi=hi,
                                          intensity_scale=plan.intensity_scale, where=str(cloud.source or "the cloud")))
            batch_idx.append(idx)
            count += 1
            if len(batch_x) == self.batch_size:
                t["prepare"] += time.perf_counter() - t0
                flush()
                t0 = time.perf_counter()
        if batch_x:
            t["prepare"] += time.perf_counter() - t0
            flush()
        ids = np.array([c.id for c in ckpt.schema.classes], dtype=np.uint8)
        best = np.argmax(logp, axis=1)
        frames = self._frames(cloud) if stage is not None or self.refines(ckpt.schema) else None
        if stage is not None:
            t0 = time.perf_counter()
            seen = np.flatnonzero(votes > 0)
            best[seen] = stage.relabel(cloud.xyz[seen], frames[seen], softmax_evidence(logp[seen], votes[seen]))
            t["fuse"] += time.perf_counter() - t0
        if self.refines(ckpt.schema):
            best = vertical_droppers(cloud.xyz, frames, best, ckpt.schema)
        labels = np.where(votes > 0, ids[best], IGNORE).astype(np.uint8)
        return Prediction(labels, logp, votes, count, t)
