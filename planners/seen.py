"""The space the lidar saw free over the last moments: what the robot may back into among movers.

A lidar that does not see behind (the compact's 270 degrees) leaves the space behind the robot unseen,
and a mover may come into it unseen: the safety layer had backed at speed, away from a mover ahead,
into one that had come from behind (most of its collisions by the robot on the generated worlds).
A point counts as seen free when, in one of the scans kept, the ray nearest its bearing from that
scan's origin reached past it (by a margin where the ray hit something)."""

from __future__ import annotations

import math
from collections import deque
from typing import Any

import numpy as np

from planners.base import Rays


class RecentFreeSpace:
    """The scans of the last `memory_s` seconds. Each is kept as given and worked out (bearings and free lengths
    sorted by bearing) only when a query first needs it: most steps ask nothing."""

    def __init__(self, memory_s: float, margin_m: float) -> None:
        if memory_s < 0 or margin_m < 0:
            raise ValueError("memory_s and margin_m must be non-negative")
        self.memory_s = memory_s
        self.margin_m = margin_m
        self._scans: deque[list[Any]] = deque()  # [time, rays, worked out or None]

    def add(self, time_s: float, rays: Rays | None) -> None:
        """Keep this scan (once a time: a second call of the same step is ignored), forget the old ones."""
        if rays is None or len(rays.ends_m) == 0 or (self._scans and self._scans[-1][0] >= time_s):
            return
        self._scans.append([time_s, rays, None])
        while self._scans and self._scans[0][0] < time_s - self.memory_s - 1e-9:
            self._scans.popleft()

    def _worked_out(self, rays: Rays) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
        origin = np.asarray(rays.origin_m, dtype=float)
        offsets = rays.ends_m - origin
        bearings = np.arctan2(offsets[:, 1], offsets[:, 0])
        free = np.hypot(offsets[:, 0], offsets[:, 1]) - np.where(rays.hit, self.margin_m, 0.0)
        order = np.argsort(bearings, kind="stable")
        # The rays' usual spacing (the median gap: the blind sector is one gap, wherever it falls). A point between
        # two rays is free only as far as the shorter of them reached; between two rays farther apart than 1.5
        # spacings (either edge of the blind sector), it is unseen.
        spacing = float(np.median(np.diff(bearings[order]))) if len(bearings) > 1 else math.pi
        return origin, bearings[order], free[order], spacing

    def seen_free(self, points_m: np.ndarray) -> np.ndarray:
        """(K,) bool: each point seen free in at least one of the scans kept."""
        points = np.asarray(points_m, dtype=float).reshape(-1, 2)
        seen = np.zeros(len(points), dtype=bool)
        for scan in self._scans:
            if scan[2] is None:
                scan[2] = self._worked_out(scan[1])
            origin, bearings, free, spacing = scan[2]
            offsets = points - origin
            bearing = np.arctan2(offsets[:, 1], offsets[:, 0])
            distance = np.hypot(offsets[:, 0], offsets[:, 1])
            after = np.searchsorted(bearings, bearing) % len(bearings)  # the rays either side (wrapping round)
            before = (after - 1) % len(bearings)
            gap_after = np.abs(np.angle(np.exp(1j * (bearings[after] - bearing))))
            gap_before = np.abs(np.angle(np.exp(1j * (bearing - bearings[before]))))
            within = (gap_after + gap_before) <= spacing * 1.5 + 1e-12
            reach = np.minimum(free[after], free[before])
            seen |= within & (distance <= reach)
        return seen
