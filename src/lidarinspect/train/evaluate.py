"""Score predictions, and run a model over a dataset with per-point fusion of overlapping samples.

Windows and blocks overlap (a catenary window stride below its width, S3DIS blocks with
stride 0.5 m) and a sample may repeat points, so one scene point can be predicted several
times. :func:`evaluate_model` sums the log-probabilities of every prediction of a point —
keyed by ``(sample["scene"], sample["index"])`` — and takes the argmax of the sum, so each
point of a scene that appears in some sample is scored exactly once, then builds one
confusion matrix over all points of all scenes. Points never drawn into any sample are not
scored (``report["points_scored"]`` says how many were).

>>> report = evaluate_model(net, CatenaryWindows("sim/", "test"), batch_size=16)  # doctest: +SKIP
>>> report["miou"], report["mean_accuracy"]                                       # doctest: +SKIP
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from ..core.errors import ParameterError, SchemaMismatch
from ..core.metrics import ConfusionMatrix
from ..core.schema import IGNORE, ClassSchema, get_schema

__all__ = ["evaluate_predictions", "evaluate_model", "SceneFusion", "dropper_refiner", "context_relabeler", "scene_points"]

#: ``on_scene(scene_id, index (m,) int64, pred (m,) int64, label (m,) int64)``, called once per scene
SceneCallback = Callable[[str, np.ndarray, np.ndarray, np.ndarray], None]
#: ``refine(scene_id, index (m,) int64, pred (m,) int64) -> pred (m,)``: a scene's fused prediction, post-processed
SceneRefiner = Callable[[str, np.ndarray, np.ndarray], np.ndarray]


def evaluate_predictions(pred_labels: Any, true_labels: Any, schema: str | ClassSchema) -> dict[str, Any]:
    """The report dict (see :meth:`ConfusionMatrix.to_dict`, plus ``schema``) of predicted vs
    true labels (numpy or torch, any shape); true labels 255 are ignored."""
    schema = get_schema(schema)
    cm = ConfusionMatrix(len(schema))
    cm.update(pred_labels, true_labels)
    return {"schema": schema.name, **cm.to_dict(schema.names)}


class SceneFusion:
    """Summed log-probabilities and labels of one scene's points, grown as indices arrive."""

    def __init__(self, num_classes: int) -> None:
        self.k = num_classes
        self.logp = np.zeros((0, num_classes), dtype=np.float64)
        self.votes = np.zeros(0, dtype=np.int64)
        self.label = np.zeros(0, dtype=np.int64)

    def _grow(self, size: int) -> None:
        if size <= len(self.votes):
            return
        new = max(size, 2 * len(self.votes))
        logp = np.zeros((new, self.k), dtype=np.float64)
        logp[: len(self.logp)] = self.logp
        votes = np.zeros(new, dtype=np.int64)
        votes[: len(self.votes)] = self.votes
        label = np.full(new, IGNORE, dtype=np.int64)
        label[: len(self.label)] = self.label
        self.logp, self.votes, self.label = logp, votes, label

    def add(self, index: np.ndarray, logp: np.ndarray, label: np.ndarray) -> None:
        """Add (m,) indices with their (m, K) log-probabilities and (m,) labels."""
        if index.size == 0:
            return
        if index.min() < 0:
            raise ParameterError("evaluate_model: sample['index'] holds negative point indices")
        self._grow(int(index.max()) + 1)
        np.add.at(self.logp, index, logp)  # unbuffered: repeated indices all count
        np.add.at(self.votes, index, 1)
        self.label[index] = label

    def result(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(index, fused prediction, label) of every point seen at least once."""
        seen = np.flatnonzero(self.votes)
        return seen, self.logp[seen].argmax(axis=1), self.label[seen]

    def evidence(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(index, summed log-probabilities (m, K), votes (m,)) of every point seen at least once."""
        seen = np.flatnonzero(self.votes)
        return seen, self.logp[seen], self.votes[seen]


def _collate(samples: list[dict[str, Any]]) -> dict[str, Any]:
    import torch

    try:
        return {
            "points": torch.stack([torch.as_tensor(s["points"]) for s in samples]),
            "labels": torch.stack([torch.as_tensor(s["labels"]) for s in samples]),
            "index": torch.stack([torch.as_tensor(s["index"]) for s in samples]),
            "scene": [str(s["scene"]) for s in samples],
        }
    except KeyError as exc:
        raise ParameterError(
            f"evaluate_model: samples must be dicts with points, labels, index and scene; missing {exc}"
        ) from None
    except RuntimeError as exc:  # torch.stack of unequal shapes
        raise ParameterError(f"evaluate_model: samples of one batch differ in size ({exc})") from None


def evaluate_model(
    model: Any,
    dataset: Any,
    batch_size: int = 16,
    device: str = "cpu",
    *,
    schema: str | ClassSchema | None = None,
    num_workers: int = 0,
    stream: bool = True,
    on_scene: SceneCallback | None = None,
    progress: Callable[[int, int], None] | None = None,
    mirror: tuple[str, ...] | None = None,
    knn: str = "model",
    refine: SceneRefiner | None = None,
    context: SceneRefiner | None = None,
) -> dict[str, Any]:
    """Run ``model`` over ``dataset``, fuse overlapping predictions per point, and score them.

    Args:
        model: ``nn.Module`` mapping (B, N, C) float32 to (B, N, K) scores; log-softmax is
            applied to its output (a no-op for log-probabilities), so logits work too.
        dataset: indexable of sample dicts with ``points`` float32 (N, C), ``labels`` int64
            (N,), ``index`` int64 (N,) into the scene cloud and ``scene`` str.
        batch_size: samples per forward pass.
        device: torch device for the inputs; the model is moved there (and left there).
        schema: class schema (default: ``dataset.source.schema`` or ``dataset.schema``;
            else classes are named 0..K-1 after the model's output).
        num_workers: DataLoader workers.
        stream: score a scene as soon as the dataset moves on to another one (its items
            must be contiguous, as in CatenaryWindows and RoomBlocks); False keeps every
            scene until the end (more memory, any order).
        on_scene: called once per scene with (scene, index, fused prediction, label).
        progress: called with (batches done, batches in all) after every batch.
        mirror: test-time augmentation: the names of the input features (the checkpoint's
            ``features``); each sample is also run mirrored across x and the two
            log-probabilities are summed, as ``segment --tta`` does.
        knn: ``"model"``: the model's own neighbour search (``torch.topk``) and its eager loops;
            ``"grid"``: on CPU the grid kNN and the fused per-rank kernels, as training's validation
            and the ``torch+grid+fused`` backend of ``segment`` run (the same neighbours except the
            order of points at equal distances; RobotNet on the building test scenes: 1.8× less
            model time, 99.985 % of the labels the same).
        refine: called with each scene's fused prediction before it is scored; what it returns
            is scored instead (:func:`dropper_refiner`: the rule ``segment`` applies to catenary models by default).
        context: called with each scene's (scene, index, class probabilities (m, K)) before ``refine``;
            the prediction it returns replaces the argmax (:func:`context_relabeler`: a model's context
            stage, as ``segment`` runs it).

    Returns:
        the report dict of :func:`evaluate_predictions` plus ``points_scored`` (distinct
        points scored, incl. unlabelled), ``predictions`` (point predictions made),
        ``samples``, ``scenes`` ({scene: distinct points}).
    """
    import torch
    from torch.utils.data import DataLoader

    from ..models._fused import fused_kernels
    from ..models.segments import forward_distinct, search_for
    from ..preprocess.features import mirror_x

    if isinstance(batch_size, bool) or not isinstance(batch_size, int) or batch_size < 1:
        raise ParameterError(f"evaluate_model: batch_size must be a positive integer, got {batch_size!r}")
    if len(dataset) == 0:
        raise ParameterError("evaluate_model: the dataset is empty (no windows/blocks in this split?)")
    if knn not in ("model", "grid"):
        raise ParameterError(f"evaluate_model: knn must be 'model' or 'grid', got {knn!r}")
    schema = _schema_of(dataset) if schema is None else get_schema(schema)
    loader = DataLoader(dataset, batch_size=batch_size, shuffle=False, num_workers=num_workers,
                        collate_fn=_collate)
    dev = torch.device(device)
    model = model.to(dev)
    was_training = model.training
    model.eval()
    open_scenes: dict[str, SceneFusion] = {}
    done: set[str] = set()
    counts: dict[str, int] = {}
    cm: ConfusionMatrix | None = None
    k: int | None = None
    samples = predictions = 0

    def close(scene: str) -> None:
        fusion = open_scenes.pop(scene)
        index, pred, label = fusion.result()
        if context is not None:
            from ..models.context import softmax_evidence

            _, logp, votes = fusion.evidence()
            pred = context(scene, index, softmax_evidence(logp, votes))
        if refine is not None:
            pred = refine(scene, index, pred)
        assert cm is not None
        cm.update(pred, label)
        counts[scene] = int(index.size)
        done.add(scene)
        if on_scene is not None:
            on_scene(scene, index, pred, label)

    fast = knn == "grid" and dev.type == "cpu"

    def forward(pts: torch.Tensor) -> torch.Tensor:  # a sample's repeated points evaluated once
        if not fast:
            return forward_distinct(model, pts)
        with fused_kernels():
            return forward_distinct(model, pts, search=search_for(pts))

    try:
        with torch.inference_mode():
            for b, batch in enumerate(loader):
                pts = batch["points"].to(dev, torch.float32)
                out = forward(pts)
                if mirror is not None:
                    out = torch.log_softmax(out.float(), dim=2) + torch.log_softmax(
                        forward(mirror_x(pts, mirror)).float(), dim=2)
                if out.ndim != 3 or out.shape[:2] != pts.shape[:2]:
                    raise ParameterError(
                        f"evaluate_model: the model returned shape {tuple(out.shape)} for input "
                        f"{tuple(pts.shape)}; expected (B, N, num_classes)"
                    )
                if k is None:
                    k = int(out.shape[2])
                    if schema is not None and len(schema) != k:
                        raise SchemaMismatch(
                            f"evaluate_model: the model predicts {k} classes but schema "
                            f"'{schema.name}' has {len(schema)}"
                        )
                    cm = ConfusionMatrix(k)
                logp = torch.log_softmax(out.float(), dim=2).cpu().numpy().astype(np.float64)
                index, labels = batch["index"].numpy(), batch["labels"].numpy()
                for j, scene in enumerate(batch["scene"]):
                    if scene in done:
                        raise ParameterError(
                            f"evaluate_model: scene '{scene}' reappears after other scenes; "
                            "pass stream=False for datasets whose items are not grouped by scene"
                        )
                    if stream:
                        for other in [s for s in open_scenes if s != scene]:
                            close(other)
                    fusion = open_scenes.setdefault(scene, SceneFusion(k))
                    fusion.add(index[j].astype(np.int64), logp[j], labels[j].astype(np.int64))
                samples += len(batch["scene"])
                predictions += int(index.size)
                if progress is not None:
                    progress(b + 1, len(loader))
            for scene in list(open_scenes):
                close(scene)
    finally:
        model.train(was_training)
    assert cm is not None
    names = schema.names if schema is not None else None
    report = {"schema": schema.name if schema is not None else None, **cm.to_dict(names)}
    report.update(points_scored=sum(counts.values()), predictions=predictions, samples=samples,
                  scenes=counts)
    return report


ScenePoints = Callable[[str, np.ndarray], tuple[np.ndarray, np.ndarray]]


def scene_points(dataset: Any, frame_spacing: float = 0.04) -> ScenePoints:
    """``(scene, index) -> (xyz (m, 3), frames (m,))`` of the points ``index`` of a scene of ``dataset`` (its
    ``source`` and ``entries``): frames from the cloud's 'frame' field, else from z in steps of
    ``frame_spacing`` metres. The last scene read is kept, so the steps after one scene's fusion read it once."""
    entries = {e.id: e for e in dataset.entries}
    last: dict[str, Any] = {}

    def points(scene: str, index: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if last.get("scene") != scene:
            last.update(scene=scene, cloud=dataset.source.read_cloud(entries[scene]))
        cloud = last["cloud"]
        if "frame" in cloud.fields:
            frames = np.asarray(cloud.fields["frame"]).astype(np.int64)[index]
        else:
            frames = np.floor(cloud.xyz[index, 2] / frame_spacing).astype(np.int64)
        return cloud.xyz[index], frames

    return points


def dropper_refiner(dataset: Any, schema: ClassSchema, frame_spacing: float = 0.04,
                    points: ScenePoints | None = None) -> SceneRefiner:
    """The rule ``segment`` applies to catenary models by default (:func:`lidarinspect.models.refine.vertical_droppers`) for the
    scenes of ``dataset``, their points from ``points`` (default: :func:`scene_points`). Refuses a schema
    without the rule's classes."""
    from ..models.refine import check_refinable, vertical_droppers

    check_refinable(schema)
    points = points or scene_points(dataset, frame_spacing)

    def refine(scene: str, index: np.ndarray, pred: np.ndarray) -> np.ndarray:
        return vertical_droppers(*points(scene, index), pred, schema)

    return refine


def context_relabeler(dataset: Any, stage: Any, frame_spacing: float = 0.04,
                      points: ScenePoints | None = None) -> SceneRefiner:
    """A model's context stage (:class:`lidarinspect.models.context.ContextStage`) for the scenes of
    ``dataset``, their points from ``points`` (default: :func:`scene_points`): each scene's points
    relabelled from their class probabilities. Called as ``(scene, index, prob)``."""
    points = points or scene_points(dataset, frame_spacing)

    def relabel(scene: str, index: np.ndarray, prob: np.ndarray) -> np.ndarray:
        return stage.relabel(*points(scene, index), prob)

    return relabel


def _schema_of(dataset: Any) -> ClassSchema | None:
    for owner in (getattr(dataset, "source", None), dataset):
        name = getattr(owner, "schema", None)
        if isinstance(name, (str, ClassSchema)):
            return get_schema(name)
    return None
