"""Online obstacle estimation from lidar scans: the only view of obstacles a controller gets.

Each scan's hits are split into groups where neighbouring points jump apart; every group is
associated with the tracked obstacles it touches (or starts a new one), and each tracked
obstacle keeps its surface samples on a 5 cm grid (averaged per cell) in the world frame,
with a circle fitted to them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from testbed.sim.simulation import LidarScan

CELL_M = 0.05


@dataclass(frozen=True)
class EstimatorParams:
    split_distance_m: float = 0.2  # neighbouring hits closer than this always stay in one group
    worst_incidence_rad: float = 0.26  # adaptive breakpoint (Borges & Aldon): surfaces seen at > 15 deg
    range_noise_m: float = 0.01  # the sensor's range noise; 3 sigma are added to the breakpoint
    association_m: float = 0.25  # a group joins a tracked obstacle closer than this
    max_circle_radius_m: float = 3.0  # larger fits (walls) fall back to the enclosing circle


def fit_circle(points: np.ndarray, max_radius_m: float) -> tuple[np.ndarray, float]:
    """Algebraic (Kasa) least-squares circle; the enclosing circle when the fit is degenerate."""
    centroid = points.mean(axis=0)
    if len(points) >= 3:
        local = points - centroid
        a = np.column_stack([local, np.ones(len(local))])
        b = np.sum(local**2, axis=1)
        sol, *_ = np.linalg.lstsq(a, b, rcond=None)
        centre_local = sol[:2] / 2
        radius_sq = sol[2] + centre_local @ centre_local
        if radius_sq > 0 and np.sqrt(radius_sq) <= max_radius_m:
            return centroid + centre_local, float(np.sqrt(radius_sq))
    radius = float(np.max(np.linalg.norm(points - centroid, axis=1))) if len(points) else 0.0
    return centroid, radius


KEY_OFFSET = 2**31  # keys = (cx << 32) + cy + offset: sorted keys hold each column's cells in order of cy


def _cell_keys(points: np.ndarray) -> np.ndarray:
    cells = np.floor(points / CELL_M).astype(np.int64)
    return (cells[:, 0] << 32) + (cells[:, 1] + KEY_OFFSET)


class TrackedObstacle:
    """One estimated obstacle: its surface samples on a 5 cm grid, averaged per cell, and a fitted circle.

    Cell keys are kept sorted, so new samples find their cells by binary search; the points and
    the circle are computed when first asked for after a change (the circle only where it is used).
    """

    def __init__(self, max_radius_m: float) -> None:
        self.keys = np.zeros(0, dtype=np.int64)  # (K,) sorted grid-cell keys
        self.sums = np.zeros((0, 2))  # (K, 2) sum of the points that fell in each cell
        self.counts = np.zeros(0)  # (K,)
        self.lo = np.full(2, np.inf)  # bounding box of the samples
        self.hi = np.full(2, -np.inf)
        self.max_radius_m = max_radius_m
        self._points: np.ndarray | None = None
        self._circle: tuple[np.ndarray, float] | None = None

    @property
    def points(self) -> np.ndarray:
        if self._points is None:
            self._points = self.sums / self.counts[:, None]
        return self._points

    @property
    def centre(self) -> np.ndarray:
        return self._fitted()[0]

    @property
    def radius(self) -> float:
        return self._fitted()[1]

    def _fitted(self) -> tuple[np.ndarray, float]:
        if self._circle is None:
            self._circle = fit_circle(self.points, self.max_radius_m)
        return self._circle

    def absorb(self, keys: np.ndarray, sums: np.ndarray, counts: np.ndarray) -> None:
        """Add per-cell sums and counts; cells already held are averaged together."""
        unique, inverse = np.unique(keys, return_inverse=True)
        add_sums = np.column_stack([np.bincount(inverse, weights=sums[:, i], minlength=len(unique)) for i in range(2)])
        add_counts = np.bincount(inverse, weights=counts, minlength=len(unique))
        at = np.searchsorted(self.keys, unique)
        held = at < len(self.keys)
        held[held] = self.keys[at[held]] == unique[held]
        self.sums[at[held]] += add_sums[held]
        self.counts[at[held]] += add_counts[held]
        new = ~held
        if new.any():
            self.keys = np.insert(self.keys, at[new], unique[new])
            self.sums = np.insert(self.sums, at[new], add_sums[new], axis=0)
            self.counts = np.insert(self.counts, at[new], add_counts[new])
        self._points = None
        self._circle = None

    def add_points(self, points: np.ndarray) -> None:
        self.absorb(_cell_keys(points), points, np.ones(len(points)))
        self.lo = np.minimum(self.lo, points.min(axis=0))
        self.hi = np.maximum(self.hi, points.max(axis=0))

    def merge(self, other: TrackedObstacle) -> None:
        self.absorb(other.keys, other.sums, other.counts)
        self.lo = np.minimum(self.lo, other.lo)
        self.hi = np.maximum(self.hi, other.hi)


class ObstacleMap:
    """World-frame map of the obstacles seen so far."""

    def __init__(self, params: EstimatorParams = EstimatorParams()) -> None:
        self.params = params
        self.tracks: list[TrackedObstacle] = []

    def segment(self, scan: LidarScan) -> list[np.ndarray]:
        """Groups of world-frame hit points, split where neighbouring hits jump apart."""
        hit = np.isfinite(scan.ranges_m)
        if not hit.any():
            return []
        points = scan.hit_points()
        ranges = scan.ranges_m[hit]
        index = np.flatnonzero(hit)
        spacing = float(np.mean(np.diff(scan.angles_rad))) if len(scan.angles_rad) > 1 else 0.0
        gap = np.linalg.norm(np.diff(points, axis=0), axis=1)
        limit = self._breakpoint(ranges[:-1], spacing)
        contiguous = np.diff(index) == 1
        breaks = np.flatnonzero(~contiguous | (gap > limit)) + 1
        groups = np.split(points, breaks)
        full_circle = abs(scan.angles_rad[-1] - scan.angles_rad[0] + spacing - 2 * np.pi) < 1e-6
        if full_circle and len(groups) > 1 and index[0] == 0 and index[-1] == len(hit) - 1:
            wrap_gap = np.linalg.norm(points[0] - points[-1])
            if wrap_gap <= self._breakpoint(ranges[-1:], spacing)[0]:
                groups[0] = np.concatenate([groups.pop(), groups[0]])
        return groups

    def _breakpoint(self, ranges: np.ndarray, spacing_rad: float) -> np.ndarray:
        p = self.params
        adaptive = ranges * np.sin(spacing_rad) / np.sin(p.worst_incidence_rad - spacing_rad) + 3 * p.range_noise_m
        return np.maximum(p.split_distance_m, adaptive)

    def update(self, scan: LidarScan) -> None:
        for group in self.segment(scan):
            self._associate(group)

    def _associate(self, group: np.ndarray) -> TrackedObstacle:
        reach = self.params.association_m
        lo, hi = group.min(axis=0) - reach, group.max(axis=0) + reach
        overlapping: list[int] = []
        if self.tracks:
            boxes = np.array([np.concatenate([t.lo, t.hi]) for t in self.tracks])
            overlap = np.all(boxes[:, :2] <= hi, axis=1) & np.all(lo <= boxes[:, 2:], axis=1)
            overlapping = np.flatnonzero(overlap).tolist()
        matched = [
            i for i in overlapping
            if _near(group, self.tracks[i], reach)
            or _on_circle(group, self.tracks[i].centre, self.tracks[i].radius, reach / 2)
        ]
        if not matched:
            self.tracks.append(TrackedObstacle(self.params.max_circle_radius_m))
            matched = [len(self.tracks) - 1]
        keep = self.tracks[matched[0]]
        for i in matched[1:]:
            keep.merge(self.tracks[i])
        keep.add_points(group)
        for i in reversed(matched[1:]):
            del self.tracks[i]
        return keep

    def nearest_points(self, position: np.ndarray) -> np.ndarray:
        """Each tracked obstacle's surface sample nearest to `position`, (N, 2): the paper's P_i."""
        if not self.tracks:
            return np.zeros((0, 2))
        out = np.empty((len(self.tracks), 2))
        for i, t in enumerate(self.tracks):
            pts = t.points
            out[i] = pts[np.argmin(np.sum((pts - position) ** 2, axis=1))]
        return out

    def circles(self) -> tuple[np.ndarray, np.ndarray]:
        """Centres (N, 2) and radii (N,) of the circle estimates."""
        if not self.tracks:
            return np.zeros((0, 2)), np.zeros(0)
        return np.array([t.centre for t in self.tracks]), np.array([t.radius for t in self.tracks])


def _on_circle(points: np.ndarray, centre: np.ndarray, radius: float, tolerance_m: float) -> bool:
    """Does any point lie on the circle estimate (grazing rays of an already-tracked cylinder)?"""
    return bool(np.any(np.abs(np.linalg.norm(points - centre, axis=1) - radius) < tolerance_m))


def _near(group: np.ndarray, track: TrackedObstacle, reach_m: float) -> bool:
    """Is any of a track's samples closer than `reach_m` to the group?

    A sample lies in its cell, so only samples in cells within `reach_m` (plus one cell) of a group
    point's cell can be; the sorted keys give each column's run of such cells by binary search.
    """
    keys = np.unique(_cell_keys(group))
    cells = np.column_stack([keys >> 32, (keys & 0xFFFFFFFF) - KEY_OFFSET])
    if 2 * math.sqrt(2) * CELL_M < reach_m:  # a sample in a neighbouring cell is near for certain
        starts, ends = _cell_runs(track.keys, cells, 1)
        if np.any(ends > starts):
            return True
    starts, ends = _cell_runs(track.keys, cells, int(np.ceil(reach_m / CELL_M)) + 1)
    counts = ends - starts
    total = int(counts.sum())
    if total == 0:
        return False
    first = np.repeat(starts - np.cumsum(counts) + counts, counts)
    candidates = np.unique(first + np.arange(total))
    return _min_distance(group, track.points[candidates]) < reach_m


def _cell_runs(keys: np.ndarray, cells: np.ndarray, span: int) -> tuple[np.ndarray, np.ndarray]:
    """Index ranges [start, end) of the sorted keys in the (2 span + 1)^2 cells about each cell."""
    dx = np.arange(-span, span + 1)
    column = ((cells[:, 0][:, None] + dx[None, :]) << 32).ravel()
    cy = np.repeat(cells[:, 1], len(dx)) + KEY_OFFSET
    return (np.searchsorted(keys, column + cy - span, side="left"),
            np.searchsorted(keys, column + cy + span, side="right"))


def _min_distance(a: np.ndarray, b: np.ndarray) -> float:
    d2 = np.sum((a[:, None, :] - b[None, :, :]) ** 2, axis=2)
    return float(np.sqrt(d2.min()))
