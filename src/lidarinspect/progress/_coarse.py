"""Gravity-aligned coarse poses for buildings: dominant wall direction + top-view correlation.

A ground robot's map has z up, and buildings are mostly "Manhattan": their walls run along two
perpendicular directions. The yaw between scan and design is then the difference of the
dominant wall azimuths (mod 90°), which leaves four candidates; for each, the x-y shift is the
peak of the FFT cross-correlation of the two top-view occupancy images of the vertical
surfaces, and the z shift the one that puts the scan's floor (its lowest dense horizontal layer)
on the design's.
The candidates go to ICP beside the FPFH + RANSAC ones (:mod:`.register`).
"""

from __future__ import annotations

import numpy as np

__all__ = ["manhattan_candidates"]


def _azimuth(normals: np.ndarray) -> float | None:
    """Dominant wall azimuth mod 90° (radians) of the near-horizontal normals, or None."""
    vert = np.abs(normals[:, 2]) < 0.3
    if vert.sum() < 20:
        return None
    phi = np.arctan2(normals[vert, 1], normals[vert, 0])
    z = np.exp(4j * phi).mean()
    return float(np.angle(z) / 4) if abs(z) > 0.05 else None


def _image(xy: np.ndarray, lo: np.ndarray, shape: tuple[int, int], res: float) -> np.ndarray:
    k = np.floor((xy - lo) / res).astype(np.int64)
    ok = np.all((k >= 0) & (k < np.array(shape)), axis=1)
    img = np.zeros(shape, np.float64)
    np.add.at(img, (k[ok, 0], k[ok, 1]), 1.0)
    return np.minimum(img, 4.0)


def _shift_2d(a: np.ndarray, b: np.ndarray, res: float, lo: np.ndarray) -> tuple[np.ndarray, float]:
    """Translation of point set ``a`` onto ``b`` (x-y) from the correlation peak, and its score."""
    both = np.vstack([a, b])
    lo = both.min(0) - 1.0
    ext = both.max(0) + 1.0 - lo
    shape = tuple(int(v) for v in np.ceil(2 * ext / res).astype(int))  # padded: no wrap-around
    fa, fb = np.fft.rfft2(_image(a, lo, shape, res)), np.fft.rfft2(_image(b, lo, shape, res))
    corr = np.fft.irfft2(fb * np.conj(fa), s=shape)
    i, j = np.unravel_index(int(np.argmax(corr)), corr.shape)
    di = i if i < shape[0] // 2 else i - shape[0]
    dj = j if j < shape[1] // 2 else j - shape[1]
    return np.array([di * res, dj * res]), float(corr[i, j])


def _floor(z: np.ndarray, res: float) -> float | None:
    """Height of the lowest dense horizontal layer (≥ 25% of the densest): the floor a ground robot drove on."""
    if len(z) < 20:
        return None
    lo = float(z.min())
    h = np.bincount(np.floor((z - lo) / res).astype(np.int64))
    k = int(np.flatnonzero(h >= 0.25 * h.max())[0])
    sel = z[(z >= lo + k * res) & (z < lo + (k + 1) * res)]
    return float(np.median(sel))


def manhattan_candidates(src: np.ndarray, src_n: np.ndarray, dst: np.ndarray, dst_n: np.ndarray,
                         res: float = 0.1) -> list[np.ndarray]:
    """Up to four (4, 4) transforms src → dst (see the module doc); [] when no wall direction shows.

    Shapes:
        src, src_n: (n, 3) points and unit normals; dst, dst_n: (m, 3)
    """
    a_src, a_dst = _azimuth(src_n), _azimuth(dst_n)
    if a_src is None or a_dst is None:
        return []
    out = []
    src_v = np.abs(src_n[:, 2]) < 0.3
    dst_v = np.abs(dst_n[:, 2]) < 0.3
    src_h = np.abs(src_n[:, 2]) > 0.9
    dst_h = dst_n[:, 2] > 0.9  # up-facing (the reference's normals are signed face normals)
    for k in range(4):
        yaw = a_dst - a_src + k * np.pi / 2
        c, s = np.cos(yaw), np.sin(yaw)
        rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        moved = src @ rot.T
        dxy, _ = _shift_2d(moved[src_v, :2], dst[dst_v, :2], res, dst[:, :2].min(0))
        f_src, f_dst = _floor(moved[src_h, 2], res / 2), _floor(dst[dst_h, 2], res / 2)
        dz = 0.0 if f_src is None or f_dst is None else f_dst - f_src
        t = np.eye(4)
        t[:3, :3] = rot
        t[:3, 3] = [dxy[0], dxy[1], dz]
        out.append(t)
    return out
