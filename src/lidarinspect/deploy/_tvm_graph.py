"""What TVM compiles of a model: the traced graph, and converters the Relax importer lacks or slows.

* ``max.dim`` (``x.max(dim)``) is imported by TVM 0.27 as ``topk(k=1)``, a sort per row; here it is a
  max reduction plus an argmax (RobotNet's attention and global feature pool with it 7 times).
  ``amax`` (not supported by the importer) becomes the same reduction.
* A model with ``neighbours(xyz)`` and ``forward_with_neighbours(points, idx)`` (RobotNet) is
  compiled *without* its kNN: the graph takes the (B, N, k) neighbour index as a second input,
  which the backend computes with a KD-tree (:func:`host_neighbours`). TVM's ``topk`` sorts every
  row of the N × N distance matrix (5.4 ms of a 1 × 1000 forward), PyTorch's dense kNN takes 6 ms
  and its threads fight TVM's pool; SciPy's tree takes 1.5 ms. The KD-tree's distances are exact
  where the dense form rounds, so in a near-tie it may order two neighbours differently (seen in
  0.1 % of the points: same neighbour sets, two equidistant ones swapped); ``--backend auto``'s
  parity check decides whether that is acceptable.
"""

from __future__ import annotations

from typing import Any

__all__ = ["GRAPH_VERSION", "takes_neighbours", "export_module", "host_neighbours", "CONVERTERS"]

#: changes whenever the traced graph changes (part of every TVM cache key)
GRAPH_VERSION = "given-neighbours+max-reduce/1"


def takes_neighbours(model: Any) -> bool:
    """Whether ``model`` can be compiled without its kNN (see the module docstring)."""
    return callable(getattr(model, "neighbours", None)) and callable(getattr(model, "forward_with_neighbours", None))


def export_module(model: Any) -> Any:
    """The module ``torch.export`` traces: ``model`` itself, or ``(points, idx) → log-probs``."""
    import torch

    if not takes_neighbours(model):
        return model

    class GivenNeighbours(torch.nn.Module):
        def __init__(self) -> None:
            super().__init__()
            self.net = model

        def forward(self, points: torch.Tensor, idx: torch.Tensor) -> torch.Tensor:
            return self.net.forward_with_neighbours(points, idx)

    return GivenNeighbours().eval()


def host_neighbours(batch: Any, k: int, workers: int = -1) -> Any:
    """The (B, N, k) int64 kNN index of every point among its sample's points, nearest first,
    the point itself included (as ``RobotNet.neighbours``; padded with the farthest when N < k):
    :func:`lidarinspect.models.host_knn.kdtree_rows` on each sample.

    Shapes: batch (B, N, C) float32 numpy, xyz first → (B, N, k) int64.
    """
    import numpy as np

    from ..models.host_knn import kdtree_rows

    b, n = batch.shape[:2]
    rows = kdtree_rows(np.asarray(batch)[..., :3].reshape(b * n, 3), np.arange(b + 1) * n, k, workers=workers)
    return (rows.reshape(b, n, k) - (np.arange(b) * n).reshape(b, 1, 1))


def _max_dim(node: Any, importer: Any) -> Any:
    from tvm import relax

    x = importer.env[node.args[0]]
    dim = node.args[1]
    keepdim = node.args[2] if len(node.args) > 2 else node.kwargs.get("keepdim", False)
    bb = importer.block_builder
    values = bb.emit(relax.op.max(x, axis=[dim], keepdims=keepdim))
    indices = bb.emit(relax.op.argmax(x, axis=dim, keepdims=keepdim))
    return bb.emit(relax.Tuple([values, indices]))


def _amax(node: Any, importer: Any) -> Any:
    from tvm import relax

    x = importer.env[node.args[0]]
    dims = node.args[1] if len(node.args) > 1 else node.kwargs.get("dim", None)
    keepdim = node.args[2] if len(node.args) > 2 else node.kwargs.get("keepdim", False)
    axis = None if dims is None or dims == [] else ([dims] if isinstance(dims, int) else list(dims))
    return importer.block_builder.emit(relax.op.max(x, axis=axis, keepdims=keepdim))


#: custom converters for ``from_exported_program(custom_convert_map=...)``
CONVERTERS = {"max.dim": _max_dim, "amax.default": _amax}
