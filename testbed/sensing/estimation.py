"""Online obstacle estimation from lidar scans: the only view of obstacles a controller gets.

Per scan, in two steps:

1. **Segment.** The hits, in scan order, are split where two neighbouring hits are farther apart than
   an adaptive breakpoint (Borges & Aldon: the gap a surface seen at `worst_incidence_rad` would
   leave between two rays at that range, plus 3 sigma of range noise; never less than
   `split_distance_m`). On a full-circle scan the last group continues the first when the two meet
   across the seam.
2. **Associate**, group by group in scan order. A group joins every tracked obstacle that has a
   sample within `association_m` of one of its points, or whose fitted circle one of its points lies
   on (within `association_m` / 2: the grazing rays of a cylinder already tracked). The obstacles it
   joins merge into the earliest tracked; a group that joins none starts a new obstacle.

Each tracked obstacle keeps its surface samples in the world frame on a 5 cm grid, averaged per cell,
and a circle fitted to them (Kasa's algebraic least squares). The loops over points are compiled
(numba, on first use); `tests/test_sensing.py` checks the result against a plain numpy reference.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from functools import lru_cache
from itertools import accumulate
from typing import Any

import numpy as np

from planners.compiled import compiled
from testbed.sim.simulation import LidarScan
from testbed.sim.simulation import load_kernels as load_scan_kernels

CELL_M = 0.05
KEY_OFFSET = 2**31  # a cell's key: (cx << 32) + cy + offset, so sorted keys hold each column's cells in order of cy


@dataclass(frozen=True)
class EstimatorParams:
    split_distance_m: float = 0.2  # neighbouring hits closer than this always stay in one group
    worst_incidence_rad: float = 0.26  # adaptive breakpoint (Borges & Aldon): surfaces seen at > 15 deg
    range_noise_m: float = 0.01  # the sensor's range noise; 3 sigma are added to the breakpoint
    association_m: float = 0.25  # a group joins a tracked obstacle closer than this
    max_circle_radius_m: float = 3.0  # larger fits (walls) fall back to the enclosing circle


def fit_circle(points: np.ndarray, max_radius_m: float) -> tuple[np.ndarray, float]:
    """Algebraic (Kasa) least-squares circle; the enclosing circle when the fit is degenerate."""
    if not len(points):
        return points.mean(axis=0), 0.0
    # The mean, [local, 1] and |local|^2 (local = points - mean) as numpy's expressions give them, in one pass.
    centroid, a, b = _kernels().circle_system(points)
    if len(points) >= 3:
        sol, *_ = np.linalg.lstsq(a, b, rcond=None)
        centre_local = sol[:2] / 2
        radius_sq = sol[2] + centre_local @ centre_local
        if radius_sq > 0 and np.sqrt(radius_sq) <= max_radius_m:
            return centroid + centre_local, float(np.sqrt(radius_sq))
    return centroid, float(_kernels().enclosing_radius(points, centroid))


class TrackedObstacle:
    """One estimated obstacle: its surface samples on a 5 cm grid, averaged per cell, and a fitted circle.

    The map itself holds every obstacle's cells in one stack (`ObstacleMap`); this is its read-out by obstacle
    (`ObstacleMap.tracks`), and the per-obstacle reference the stacked steps are tested against. The cells' keys
    are kept sorted; the circle is fitted when first asked for after a change.
    """

    def __init__(self, max_radius_m: float) -> None:
        self.keys = np.zeros(0, dtype=np.int64)  # (K,) sorted cell keys
        self.sums = np.zeros((0, 2))  # (K, 2) sum of the points that fell in each cell
        self.counts = np.zeros(0)  # (K,) how many did
        self.box = (np.inf, np.inf, -np.inf, -np.inf)  # the samples' bounding box: low x, low y, high x, high y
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

    def add_points(self, points: np.ndarray, box: tuple[float, float, float, float]) -> None:
        """Add surface samples whose bounding box is `box`."""
        self.keys, self.sums, self.counts, self._points = _kernels().absorb_points(self.keys, self.sums, self.counts,
                                                                                   points, CELL_M, KEY_OFFSET)
        self._grow(box)

    def keep(self, mask: np.ndarray) -> None:
        """Only the cells where `mask` is true (free space seen where the others were)."""
        self._keep(mask, 0, True)

    def drop(self, cleared: np.ndarray, start: int) -> None:
        """Only the cells i where cleared[start + i] is false."""
        self._keep(cleared, start, False)

    def _keep(self, flags: np.ndarray, start: int, kept: bool) -> None:
        self.keys, self.sums, self.counts, self._points, self.box = _kernels().kept(self.keys, self.sums,
                                                                                    self.counts, flags, start, kept)
        self._circle = None

    def _grow(self, box: tuple[float, float, float, float]) -> None:
        self.box = (min(self.box[0], box[0]), min(self.box[1], box[1]), max(self.box[2], box[2]),
                    max(self.box[3], box[3]))
        self._circle = None


class ObstacleMap:
    """World-frame map of the obstacles seen so far."""

    def __init__(self, params: EstimatorParams = EstimatorParams()) -> None:
        self.params = params
        # Every tracked obstacle's cells laid end to end (each obstacle's sorted by key, as TrackedObstacle keeps
        # them), in the obstacles' order: one set of arrays, so that adding, forgetting and looking up are one
        # compiled call a group or a scan, not several per obstacle. Changed only by add_groups and forget.
        self._keys = np.zeros(0, dtype=np.int64)
        self._sums = np.zeros((0, 2))
        self._counts = np.zeros(0)
        self._points = np.zeros((0, 2))  # sums / counts
        self._starts = np.zeros(0, dtype=np.int64)  # the row each obstacle's cells begin at
        self._boxes = np.zeros((0, 4))  # each obstacle's box (TrackedObstacle.box)
        self._circles = np.zeros((0, 3))  # each one's fitted circle (centre x, y, radius), where _fitted
        self._fitted = np.zeros(0, dtype=bool)  # (fitted once asked for, kept until the obstacle changes)
        self._sines: tuple[float, Any, Any] | None = None  # a spacing, and the sines its breakpoints take

    @property
    def tracks(self) -> list[TrackedObstacle]:
        """The tracked obstacles, each on its own (copies of its cells)."""
        out = []
        for k in range(len(self._starts)):
            start, stop = self._run(k)
            track = TrackedObstacle(self.params.max_circle_radius_m)
            track.keys, track.sums = self._keys[start:stop].copy(), self._sums[start:stop].copy()
            track.counts, track._points = self._counts[start:stop].copy(), self._points[start:stop].copy()
            lo_x, lo_y, hi_x, hi_y = self._boxes[k].tolist()
            track.box = (lo_x, lo_y, hi_x, hi_y)
            track._circle = self._circle(k)
            out.append(track)
        return out

    @property
    def track_count(self) -> int:
        return len(self._starts)

    def _run(self, k: int) -> tuple[int, int]:
        starts = self._starts
        return int(starts[k]), int(starts[k + 1]) if k + 1 < len(starts) else len(self._keys)

    def _circle(self, k: int) -> tuple[np.ndarray, float]:
        if not self._fitted[k]:
            start, stop = self._run(k)
            centre, radius = fit_circle(self._points[start:stop], self.params.max_circle_radius_m)
            self._circles[k, :2], self._circles[k, 2], self._fitted[k] = centre, radius, True
        return self._circles[k, :2].copy(), float(self._circles[k, 2])

    def segment(self, scan: LidarScan) -> list[np.ndarray]:
        """Groups of world-frame hit points, in scan order, split where neighbouring hits jump apart."""
        return self.segment_runs(scan)[0]

    def segment_runs(self, scan: LidarScan) -> tuple[list[np.ndarray], tuple[np.ndarray, np.ndarray, np.ndarray]]:
        """`segment(scan)`, and the groups laid end to end: the points, and the row each group begins and ends at."""
        points = scan.hit_points()
        if not len(points):
            return [], (points, np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64))
        ranges = scan.ranges_m
        spacing = scan.spacing_rad
        if self._sines is None or self._sines[0] != spacing:
            self._sines = (spacing, np.sin(spacing), np.sin(self.params.worst_incidence_rad - spacing))
        _, sine, incidence_sine = self._sines
        p = self.params
        edges = _kernels().edges(ranges, points, sine, incidence_sine, 3 * p.range_noise_m, p.split_distance_m)
        bounds = edges.tolist()
        groups = [points[a:b] for a, b in zip(bounds[:-1], bounds[1:])]  # np.split's views, without its overhead
        if scan.full_circle and len(groups) > 1 and math.isfinite(ranges[0]) and math.isfinite(ranges[-1]):
            if np.linalg.norm(points[0] - points[-1]) <= self._breakpoint(ranges[-1:], spacing)[0]:
                groups[0] = np.concatenate([groups.pop(), groups[0]])  # one group across the seam
                stacked = np.concatenate(groups)
                starts = run_starts(np.array([len(g) for g in groups], dtype=np.int64))
                return groups, (stacked, starts, np.append(starts[1:], len(stacked)))
        return groups, (points, edges[:-1], edges[1:])

    def _breakpoint(self, ranges: np.ndarray, spacing_rad: float) -> np.ndarray:
        p = self.params
        adaptive = ranges * np.sin(spacing_rad) / np.sin(p.worst_incidence_rad - spacing_rad) + 3 * p.range_noise_m
        return np.maximum(p.split_distance_m, adaptive)

    def update(self, scan: LidarScan) -> None:
        groups, runs = self.segment_runs(scan)
        self.add_groups(runs, np.zeros(len(groups), dtype=bool))

    def add_group(self, group: np.ndarray) -> None:
        """The group joins the obstacles it touches (merged into the earliest), or starts a new one."""
        self.add_groups((group, np.zeros(1, dtype=np.int64), np.full(1, len(group), dtype=np.int64)),
                        np.zeros(1, dtype=bool))

    def add_groups(self, runs: tuple[np.ndarray, np.ndarray, np.ndarray], withheld: np.ndarray) -> None:
        """`add_group` of each group but those `withheld`, in order: the groups laid end to end (the points, and
        the row each group begins and ends at, as `segment_runs` gives them). One compiled call does them all,
        but for the circles it needs fitted on the way (each a call back here)."""
        hits, group_starts, group_stops = runs
        first = 0
        while first >= 0:
            (self._keys, self._sums, self._counts, self._points, self._starts, self._boxes, self._circles,
             self._fitted, first, fit) = _kernels().add_groups(
                self._keys, self._sums, self._counts, self._points, self._starts, self._boxes, self._circles,
                self._fitted, hits, group_starts, group_stops, withheld, first, self.params.association_m, CELL_M,
                KEY_OFFSET)
            if first >= 0:
                self._circle(fit)

    def forget(self, cleared: np.ndarray, counts: np.ndarray | None = None) -> None:
        """Drop the samples where `cleared` (one flag per row of `surface_points()`) is true, and the
        obstacles left with none; `counts`, where given: how many flags each obstacle's rows hold."""
        starts = self._starts
        if counts is None:
            counts = np.add.reduceat(cleared.astype(np.int64), starts) if len(starts) else np.zeros(0, dtype=np.int64)
        (self._keys, self._sums, self._counts, self._points, self._starts, self._boxes,
         kept) = _kernels().forget_cells(self._keys, self._sums, self._counts, self._points, starts, self._boxes,
                                         cleared, counts)
        self._circles, self._fitted = self._circles[kept], (self._fitted & (counts == 0))[kept]

    def nearest_points(self, position: np.ndarray) -> np.ndarray:
        """Each tracked obstacle's surface sample nearest to `position`, (N, 2): the paper's P_i."""
        if not len(self._starts):
            return np.zeros((0, 2))
        points = self._points
        return points[nearest_in_runs(points, self._starts, position)]

    def surface_points(self) -> np.ndarray:
        """Every tracked obstacle's surface samples, (M, 2), in the tracks' order."""
        return self._points

    def surface_runs(self) -> tuple[np.ndarray, np.ndarray]:
        """`surface_points()`, and the row each tracked obstacle's samples begin at."""
        return self._points, self._starts

    def circles(self) -> tuple[np.ndarray, np.ndarray]:
        """Centres (N, 2) and radii (N,) of the circle estimates."""
        if not len(self._starts):
            return np.zeros((0, 2)), np.zeros(0)
        fitted = [self._circle(k) for k in range(len(self._starts))]
        return np.array([c for c, _ in fitted]), np.array([r for _, r in fitted])


def run_starts(sizes: list[int] | np.ndarray) -> np.ndarray:
    """The row each run of rows begins at, runs of these sizes laid end to end (one run, at 0, for none)."""
    if isinstance(sizes, np.ndarray):
        starts = np.zeros(max(len(sizes), 1), dtype=np.int64)
        np.add.accumulate(sizes[:-1], out=starts[1:])
        return starts
    return np.array(list(accumulate(sizes[:-1], initial=0)), dtype=np.int64)


def nearest_in_runs(points: np.ndarray, starts: np.ndarray, position: np.ndarray) -> np.ndarray:
    """Per run of `points` (each from its row in `starts` to the next's), the row nearest `position`."""
    return _kernels().nearest_per_run(points, starts, float(position[0]), float(position[1]))


def carried_runs(points: np.ndarray, starts: np.ndarray, velocities: np.ndarray, carried_s: np.ndarray,
                 position: np.ndarray, radius_m: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Runs of points (each from its row in `starts` to the next's), each carried on by its velocity for its
    `carried_s` (nan: left as it is), in one compiled pass: the carried points; each run's point nearest
    `position` (the first of equals); the points within `radius_m` of it; and the run each of those is from."""
    return _kernels().carried_runs(points, starts, velocities, carried_s, float(position[0]), float(position[1]),
                                   radius_m * radius_m)


# The loops over points, compiled by _kernels.


def _carried_runs(points: np.ndarray, starts: np.ndarray, velocities: np.ndarray, carried_s: np.ndarray, x: float,
                  y: float, radius_sq: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """See carried_runs: a carried point is point + velocity * carried_s, a squared distance dx * dx + dy * dy."""
    count = len(points)
    out = np.empty((count, 2))
    nearest = np.empty((len(starts), 2))
    keep = np.zeros(count, dtype=np.bool_)
    n = 0
    for k in range(len(starts)):
        end = starts[k + 1] if k + 1 < len(starts) else count
        carried = not np.isnan(carried_s[k])
        shift_x, shift_y = velocities[k, 0] * carried_s[k], velocities[k, 1] * carried_s[k]
        best, best_sq = starts[k], np.inf
        for i in range(starts[k], end):
            px, py = points[i, 0], points[i, 1]
            if carried:
                px, py = px + shift_x, py + shift_y
            out[i, 0], out[i, 1] = px, py
            dx, dy = px - x, py - y
            sq = dx * dx + dy * dy
            if sq < best_sq:
                best, best_sq = i, sq
            keep[i] = sq <= radius_sq
            n += keep[i]
        if end > starts[k]:
            nearest[k, 0], nearest[k, 1] = out[best, 0], out[best, 1]
    local = np.empty((n, 2))
    owner = np.empty(n, dtype=np.int64)
    j = 0
    for k in range(len(starts)):
        end = starts[k + 1] if k + 1 < len(starts) else count
        for i in range(starts[k], end):
            if keep[i]:
                local[j, 0], local[j, 1] = out[i, 0], out[i, 1]
                owner[j] = k
                j += 1
    return out, nearest, local, owner


def _nearest_per_run(points: np.ndarray, starts: np.ndarray, x: float, y: float) -> np.ndarray:
    """Per run of rows (each from its start to the next's), the row nearest (x, y): the first of equals."""
    out = np.empty(len(starts), dtype=np.int64)
    for k in range(len(starts)):
        end = starts[k + 1] if k + 1 < len(starts) else len(points)
        best, best_sq = starts[k], np.inf
        for i in range(starts[k], end):
            dx, dy = points[i, 0] - x, points[i, 1] - y
            sq = dx * dx + dy * dy
            if sq < best_sq:
                best, best_sq = i, sq
        out[k] = best
    return out


def _edges(ranges: np.ndarray, points: np.ndarray, sine: float, incidence_sine: float, noise_m: float,
           split_m: float) -> np.ndarray:
    """Where the groups of hits (`points`: the finite `ranges`, in order) begin and the last ends: 0, each hit
    farther from the one before than that one's breakpoint or not on the next ray, and the count; in one pass.
    The breakpoint at range r is max(split_m, r * sine / incidence_sine + noise_m), as ObstacleMap._breakpoint."""
    edges = np.empty(len(points) + 1, dtype=np.int64)
    edges[0] = 0
    n = 1
    hit, last_ray, last_range = 0, -2, 0.0
    for ray in range(len(ranges)):
        if not np.isfinite(ranges[ray]):
            continue
        if hit > 0:
            dx, dy = points[hit, 0] - points[hit - 1, 0], points[hit, 1] - points[hit - 1, 1]
            if ray - last_ray != 1 or np.sqrt(dx * dx + dy * dy) > max(split_m, last_range * sine / incidence_sine
                                                                      + noise_m):
                edges[n] = hit
                n += 1
        hit, last_ray, last_range = hit + 1, ray, ranges[ray]
    edges[n] = len(points)
    return edges[:n + 1]


def _kept(keys: np.ndarray, sums: np.ndarray, counts: np.ndarray, flags: np.ndarray, start: int, kept: bool) -> tuple[
        np.ndarray, np.ndarray, np.ndarray, np.ndarray, tuple[float, float, float, float]]:
    """The cells i where flags[start + i] is `kept`, their points (sums / counts) and the points' box (as
    _bounds): one pass for what indexing, dividing and reducing gave."""
    n = 0
    for i in range(len(keys)):
        n += 1 if flags[start + i] == kept else 0
    out_keys, out_sums, out_counts = np.empty(n, dtype=np.int64), np.empty((n, 2)), np.empty(n)
    points = np.empty((n, 2))
    lo_x, lo_y, hi_x, hi_y = np.inf, np.inf, -np.inf, -np.inf
    j = 0
    for i in range(len(keys)):
        if flags[start + i] == kept:
            out_keys[j], out_sums[j, 0], out_sums[j, 1], out_counts[j] = keys[i], sums[i, 0], sums[i, 1], counts[i]
            x, y = sums[i, 0] / counts[i], sums[i, 1] / counts[i]
            points[j, 0], points[j, 1] = x, y
            lo_x, lo_y, hi_x, hi_y = min(lo_x, x), min(lo_y, y), max(hi_x, x), max(hi_y, y)
            j += 1
    return out_keys, out_sums, out_counts, points, (lo_x, lo_y, hi_x, hi_y)


def _circle_system(points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """fit_circle's mean (a column's sum in row order, as numpy's reduction along the rows takes it, over the
    count), and its least-squares system: rows [x, y, 1] and x * x + y * y of the points less the mean."""
    n = len(points)
    sum_x, sum_y = points[0, 0], points[0, 1]
    for i in range(1, n):
        sum_x += points[i, 0]
        sum_y += points[i, 1]
    centroid = np.array([sum_x / n, sum_y / n])
    a = np.empty((n, 3))
    b = np.empty(n)
    for i in range(n):
        x, y = points[i, 0] - centroid[0], points[i, 1] - centroid[1]
        a[i, 0], a[i, 1], a[i, 2] = x, y, 1.0
        b[i] = x * x + y * y
    return centroid, a, b


def _enclosing_radius(points: np.ndarray, centroid: np.ndarray) -> float:
    """fit_circle's enclosing circle about the mean: the farthest point's distance, each as np.linalg.norm takes it
    (the square root of x * x + y * y); 0 for no points."""
    farthest = 0.0
    for i in range(len(points)):
        x, y = points[i, 0] - centroid[0], points[i, 1] - centroid[1]
        distance = math.sqrt(x * x + y * y)
        if math.isnan(distance):
            return distance  # (np.max's)
        farthest = distance if distance > farthest else farthest
    return farthest


@dataclass(frozen=True)
class _Kernels:
    nearest_per_run: Callable[..., Any]
    kept: Callable[..., Any]
    edges: Callable[..., Any]
    carried_runs: Callable[..., Any]
    circle_system: Callable[..., Any]
    enclosing_radius: Callable[..., Any]
    absorb_points: Callable[..., Any]
    forget_cells: Callable[..., Any]
    add_groups: Callable[..., Any]


@lru_cache(maxsize=1)
def _kernels() -> _Kernels:
    """This module's loops compiled by numba (cached on disk beside it) and map_kernels' (compiled there), on
    first use: not at import."""
    from testbed.sensing import map_kernels as stacked  # (it compiles the loops its steps call)

    return _Kernels(compiled(_nearest_per_run), compiled(_kept), compiled(_edges), compiled(_carried_runs),
                    compiled(_circle_system), compiled(_enclosing_radius), stacked.absorb_points, stacked.forget_cells,
                    stacked.add_groups)


def load_kernels() -> None:
    """Compile the loops, or load them compiled from the disk cache, now rather than at the first scan (the scan's
    own too)."""
    load_scan_kernels()
    track = TrackedObstacle(1.0)
    track.add_points(np.array([[0.0, 0.0], [0.1, 0.0], [0.0, 0.1]]), (0.0, 0.0, 0.1, 0.1))
    fit_circle(np.zeros((1, 2)), 1.0)
    track.keep(np.array([True, False, True]))
    track.drop(np.array([True, False]), 0)
    estimate = ObstacleMap()
    estimate.add_group(np.array([[0.0, 0.0], [0.1, 0.0], [0.0, 0.1]]))
    estimate.add_group(np.array([[2.0, 0.0], [2.1, 0.0], [2.0, 0.1]]))
    estimate.add_group(np.array([[1.0, 0.0], [1.1, 0.0], [1.0, 0.1]]))
    estimate.add_group(np.array([[0.0, 0.05], [2.05, 0.05]]))  # near both: they merge
    estimate.forget(np.arange(len(estimate.surface_points())) % 2 == 0)
    _kernels().edges(np.ones(2), np.zeros((2, 2)), np.sin(0.01), np.sin(0.25), 0.03, 0.2)
    _kernels().nearest_per_run(np.zeros((1, 2)), np.zeros(1, dtype=np.int64), 0.0, 0.0)
    carried_runs(np.zeros((1, 2)), np.zeros(1, dtype=np.int64), np.zeros((1, 2)), np.zeros(1), np.zeros(2), 1.0)
