"""Connected components of points on a voxel grid (pseudo-elements, extra-object clusters)."""

from __future__ import annotations

import numpy as np

__all__ = ["voxel_components"]


def voxel_components(xyz: np.ndarray, voxel: float = 0.1) -> np.ndarray:
    """Component id per point: points whose voxels touch (26-neighbourhood) share an id.

    Shapes:
        xyz: (n, 3) float
        return: (n,) int64, ids 0..k-1 ordered by first appearance of a voxel
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    xyz = np.asarray(xyz, np.float64).reshape(-1, 3)
    if not len(xyz):
        return np.zeros(0, np.int64)
    keys = np.floor((xyz - xyz.min(0)) / voxel).astype(np.int64)
    cells, inverse = np.unique(keys, axis=0, return_inverse=True)
    pairs = cKDTree(cells.astype(np.float64)).query_pairs(r=1.75, output_type="ndarray")  # √3 ≈ 1.73
    m = len(cells)
    graph = coo_matrix((np.ones(len(pairs), np.int8), (pairs[:, 0], pairs[:, 1])), shape=(m, m)) if len(pairs) else coo_matrix((m, m), dtype=np.int8)
    _, comp = connected_components(graph, directed=False)
    return comp[inverse.reshape(-1)].astype(np.int64)
