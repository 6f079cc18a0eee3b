"""Travel distance d_i (eq. 7) of live scans, from odometry as it arrives or a constant speed.

The same definition as a bag's (:mod:`lidarinspect.io._bag_distance`): the path length of the
odometry positions (a cumulative sum of the steps between them), linearly interpolated at the
scan's stamp; so a scan stream played live and read from its bag get the same d_i.
"""

from __future__ import annotations

import numpy as np

from ..core.errors import ParameterError

__all__ = ["LiveTravel"]


class LiveTravel:
    """d_i at a stamp (ns): from the odometry positions received so far, or ``speed`` m/s times the
    time since the first scan. :meth:`at` returns None while the odometry has not reached the stamp
    (the scan waits for it), unless ``late`` is set: then the path length so far is used."""

    def __init__(self, speed: float | None = None) -> None:
        if speed is not None and not speed > 0:
            raise ParameterError(f"speed must be > 0 m/s, got {speed}")
        self.speed = speed
        self.first_scan: int | None = None
        self.times: list[int] = []
        self.length: list[float] = []
        self._last: np.ndarray | None = None

    def add_odometry(self, stamp_ns: int, position: tuple[float, float, float]) -> None:
        """One odometry position (x, y, z metres) at ``stamp_ns``; older stamps than the last are ignored."""
        p = np.asarray(position, np.float64).reshape(1, 3)
        if self.times and stamp_ns < self.times[-1]:
            return
        step = 0.0 if self._last is None else float(np.linalg.norm(p - self._last, axis=1)[0])
        self.length.append((self.length[-1] if self.length else 0.0) + step)
        self.times.append(int(stamp_ns))
        self._last = p

    def at(self, stamp_ns: int, late: bool = False) -> float | None:
        """d_i at the scan stamp ``stamp_ns`` (see the class docstring)."""
        if self.first_scan is None:
            self.first_scan = int(stamp_ns)
        if self.speed is not None:
            return float(self.speed) * (stamp_ns - self.first_scan) * 1e-9
        if not self.times or (self.times[-1] < stamp_ns and not late):
            return None if not late else 0.0
        t0 = min(self.times[0], int(stamp_ns))
        knots = (np.asarray(self.times, np.int64) - t0).astype(np.float64)  # subtract first: epoch ns exceed 2^53
        return float(np.interp(float(stamp_ns - t0), knots, np.asarray(self.length)))
