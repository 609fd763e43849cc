"""Accelerated free-space queries, answering as the exact ones of planners.geometry.

Two kinds of query, each with its exact implementation and the accelerated ones behind the same calls:

- Grown obstacles, the robot a point (`FreeSpace`: `points_free`, `segments_free`, free where the
  clearance is at least -tolerance_m). Exact: `geometry.GrownSet`. Accelerated: `ClearanceGrid`
  (a sampling planner's many single motion checks) and `TreeFreeSpace` (the tangent graph's large
  batches of points and segments).
- The robot's footprint at poses against a point set (the sensed surface). Exact:
  `geometry.footprint_clearance`. Accelerated: `PointIndex` (a k-d tree and a bound).

The footprint at poses against shapes (a follower's clearance along its path, computed once) has
only the exact `GrownSet.footprint_clearance`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Protocol

import numpy as np

from planners.geometry import GrownSet, GrownShape, RobotFootprint, footprint_distances


class FreeSpace(Protocol):
    """Which points and segments keep clear of a set of grown obstacles: clearance >= -tolerance_m."""

    def points_free(self, points: np.ndarray, tolerance_m: float = 0.0) -> np.ndarray: ...

    def segments_free(self, a: np.ndarray, b: np.ndarray, tolerance_m: float = 0.0) -> np.ndarray: ...


# --- grown obstacles: a grid of clearances ----------------------------------------------------------


class ClearanceGrid:
    """Exact free-space tests for many single points and segments (a sampling planner's motion checks).

    The clearance at every cell centre of a grid over the bounds is computed once. Clearance is
    1-Lipschitz, so at a point it lies within half a cell diagonal of its cell's value: a segment whose
    samples all keep more than that plus half the sample spacing is free, one with a sample certainly
    inside is blocked, and only the rest (near a boundary) are measured exactly. The answers are the
    exact test's (`GrownSet`), to the last decision.
    """

    BUDGET = 30_000_000  # cells x obstacles: about a second to build; beyond it every check is exact

    @classmethod
    def within_budget(cls, grown: GrownSet, bounds: Sequence[float], cell_m: float = 0.05) -> ClearanceGrid:
        """The grid, or one of a single cell (every answer then exact) where the grid would cost too much."""
        xmin, ymin, xmax, ymax = bounds
        cells = (xmax - xmin + 1.0) * (ymax - ymin + 1.0) / cell_m**2
        if cells * max(1, len(grown.radii) + 4 * len(grown.others)) <= cls.BUDGET:
            return cls(grown, bounds, cell_m)
        return cls(grown, (xmin, ymin, xmin, ymin), cell_m=max(xmax - xmin, ymax - ymin) + 1.0, margin_m=0.0)

    def __init__(self, grown: GrownSet, bounds: Sequence[float], cell_m: float = 0.05, margin_m: float = 0.5) -> None:
        xmin, ymin, xmax, ymax = bounds
        self.grown = grown
        self.cell_m = cell_m
        self.origin = np.array([xmin - margin_m, ymin - margin_m])
        self.shape = (int(math.ceil((xmax - xmin + 2 * margin_m) / cell_m)) + 1,
                      int(math.ceil((ymax - ymin + 2 * margin_m) / cell_m)) + 1)
        xs = self.origin[0] + cell_m * np.arange(self.shape[0])
        ys = self.origin[1] + cell_m * np.arange(self.shape[1])
        centres = np.stack(np.meshgrid(xs, ys, indexing="ij"), axis=-1).reshape(-1, 2)
        self.clearance = grown.point_clearance(centres).reshape(self.shape)
        self.slack_m = cell_m * math.sqrt(2) / 2  # the farthest a point lies from its cell's centre
        self._rows = self.clearance.tolist()  # plain floats: scalar look-ups without numpy's per-call cost
        self._x0, self._y0 = float(self.origin[0]), float(self.origin[1])
        self._per_cell = 1.0 / cell_m
        self._nx, self._ny = self.shape

    def points_free(self, points: np.ndarray, tolerance_m: float = 0.0) -> np.ndarray:
        return np.array([self.point_free(p, tolerance_m) for p in np.asarray(points, dtype=float)], dtype=bool)

    def segments_free(self, a: np.ndarray, b: np.ndarray, tolerance_m: float = 0.0) -> np.ndarray:
        return np.array([self.segment_free(p, q, tolerance_m) for p, q in zip(np.asarray(a, dtype=float),
                                                                               np.asarray(b, dtype=float))], dtype=bool)

    def point_free(self, point: np.ndarray, tolerance_m: float = 0.0) -> bool:
        """One point's `points_free`, without numpy's per-call cost where the grid decides."""
        value = self._value(float(point[0]), float(point[1]))
        if value is not None and value + tolerance_m > self.slack_m:
            return True
        if value is not None and value + tolerance_m < -self.slack_m:
            return False
        return bool(self.grown.points_free(np.asarray(point, dtype=float).reshape(1, 2), tolerance_m)[0])

    def _value(self, x: float, y: float) -> float | None:
        """The clearance at the centre of the cell nearest to (x, y); None off the grid."""
        ix = math.floor((x - self._x0) * self._per_cell + 0.5)
        iy = math.floor((y - self._y0) * self._per_cell + 0.5)
        if 0 <= ix < self._nx and 0 <= iy < self._ny:
            return self._rows[ix][iy]
        return None

    def segment_free(self, a: np.ndarray, b: np.ndarray, tolerance_m: float = 0.0) -> bool:
        """One segment's `segments_free`.

        Bisection: a piece is free when the free discs about its ends (radius: a lower bound of the
        clearance there) cover it; a midpoint certainly inside blocks it; a piece shorter than a
        quarter cell still uncovered lies at a boundary, and the exact test decides.
        """
        slack, shortest = self.slack_m, self.cell_m / 4
        ax, ay, bx, by = float(a[0]), float(a[1]), float(b[0]), float(b[1])
        va, vb = self._value(ax, ay), self._value(bx, by)
        if va is None or vb is None:
            return self._exact(a, b, tolerance_m)
        va, vb = va + tolerance_m, vb + tolerance_m
        if va + slack < 0 or vb + slack < 0:
            return False
        pieces = [(ax, ay, va - slack, bx, by, vb - slack)]
        while pieces:
            ax, ay, ca, bx, by, cb = pieces.pop()
            length = math.hypot(bx - ax, by - ay)
            if max(ca, 0.0) + max(cb, 0.0) > length:
                continue
            if length < shortest:
                return self._exact(a, b, tolerance_m)
            mx, my = (ax + bx) / 2, (ay + by) / 2
            vm = self._value(mx, my)
            if vm is None:
                return self._exact(a, b, tolerance_m)
            vm += tolerance_m
            if vm + slack < 0:
                return False
            pieces.append((ax, ay, ca, mx, my, vm - slack))
            pieces.append((mx, my, vm - slack, bx, by, cb))
        return True

    def _exact(self, a: np.ndarray, b: np.ndarray, tolerance_m: float) -> bool:
        return bool(self.grown.segments_free(np.asarray(a, float).reshape(1, 2), np.asarray(b, float).reshape(1, 2),
                                             tolerance_m)[0])


# --- grown obstacles: k-d trees of disc centres -------------------------------------------------------


SMALL_WORK = 200_000  # queries x discs below which plain vectorised distances beat trees and culling
DISC_BLOCK = 16  # discs per step of the segment test: a blocked segment is dropped after its block


class TreeFreeSpace:
    """Free-space tests for large batches of points and segments (the tangent graph's), as `GrownSet`'s.

    Points: per radius class of discs, a k-d tree's nearest centre (exact, in C); rectangles one by one.
    Segments: one with a sample point not free is blocked (a cheap tree query); the rest are measured
    against the discs a block at a time, each segment dropped once it is blocked. Small batches go to
    `GrownSet` directly.
    """

    def __init__(self, grown: Sequence[GrownShape]) -> None:
        from scipy.spatial import cKDTree

        self.exact = GrownSet(grown)
        centres, radii = self.exact.centres, self.exact.radii
        self.classes = []
        for radius in np.unique(np.round(radii, 9)):
            members = np.abs(radii - radius) < 5e-10
            self.classes.append((float(radii[members].min()), cKDTree(centres[members])))
        self.brute = len(self.classes) > 32  # many different radii: trees would not pay

    def points_free(self, points: np.ndarray, tolerance_m: float = 0.0) -> np.ndarray:
        if len(points) == 0:
            return np.zeros(0, dtype=bool)
        if self.brute or len(points) * len(self.exact.radii) < SMALL_WORK:
            return self.exact.points_free(points, tolerance_m)
        free = np.ones(len(points), dtype=bool)
        for radius, tree in self.classes:
            d, _ = tree.query(points, k=1, distance_upper_bound=radius + 1.0)  # farther: free anyway
            free &= d - radius >= -tolerance_m
        for g in self.exact.others:
            free &= g.signed_distance(points) >= -tolerance_m
        return free

    def segments_free(self, a: np.ndarray, b: np.ndarray, tolerance_m: float = 0.0) -> np.ndarray:
        free = np.ones(len(a), dtype=bool)
        if len(a) == 0:
            return free
        if len(a) * len(self.exact.radii) < SMALL_WORK:
            return self.exact.segments_free(a, b, tolerance_m)
        for t in (0.5, 0.25, 0.75, 0.125, 0.375, 0.625, 0.875):
            alive = np.flatnonzero(free)
            free[alive] = self.points_free(a[alive] + t * (b[alive] - a[alive]), tolerance_m)
        for lo in range(0, len(self.exact.radii), DISC_BLOCK):
            alive = np.flatnonzero(free)
            if len(alive) == 0:
                break
            gap = self.exact.disc_gaps(a[alive], b[alive], slice(lo, lo + DISC_BLOCK))
            free[alive] = np.all(gap >= -tolerance_m, axis=1)
        for g in self.exact.others:
            alive = np.flatnonzero(free)
            free[alive] = g.segment_distance(a[alive], b[alive]) >= -tolerance_m
        return free


# --- the footprint against a point set ---------------------------------------------------------------


class PointIndex:
    """The footprint's clearance to a fixed set of points, exact up to `cap_m` (larger values: cap_m).

    `geometry.footprint_clearance`, capped, and faster: a k-d tree gives each pose its nearest points by
    centre distance; the rectangle's distance is computed exactly to those k. A point not among the k
    nearest lies at least (k-th centre distance - circumscribed radius) from the footprint, so the minimum
    of the two is a lower bound, exact wherever the nearest point is among the k; where the bound decides
    (a wall along the rectangle's side), the pose is done again with 16 k points.
    """

    def __init__(self, points: np.ndarray, footprint: RobotFootprint, cap_m: float, k: int = 8) -> None:
        from scipy.spatial import cKDTree

        self.points = np.asarray(points, dtype=float).reshape(-1, 2)
        self.footprint = footprint
        self.cap_m = cap_m
        self.k = max(1, min(k, len(self.points)))
        self.tree = cKDTree(self.points) if len(self.points) else None

    def clearance(self, poses: np.ndarray) -> np.ndarray:
        poses = np.asarray(poses, dtype=float)
        shape = poses.shape[:-1]
        flat = poses.reshape(-1, 3)
        out = np.full(len(flat), self.cap_m)
        if self.tree is None or len(flat) == 0:
            return out.reshape(shape)
        reach = self.footprint.footprint_radius_m + self.cap_m
        d1, _ = self.tree.query(flat[:, :2], k=1, distance_upper_bound=reach)
        close = np.flatnonzero(np.isfinite(d1))
        if len(close) == 0:
            return out.reshape(shape)
        best, loose = self._nearest_k(flat[close], self.k, reach)
        if loose.any():
            # Alongside a wall the k nearest by centre distance need not hold the nearest to the rectangle's
            # side (k = 8 points 5 cm apart cover +-0.2 m of a 0.51 m side): the bound went negative there
            # and hid every arc's real clearance. Those poses are done again with many more points.
            again = close[loose]
            best[loose], _ = self._nearest_k(flat[again], min(len(self.points), 16 * self.k), reach)
        out[close] = np.minimum(best, self.cap_m)
        return out.reshape(shape)

    def _nearest_k(self, flat: np.ndarray, k: int, reach: float) -> tuple[np.ndarray, np.ndarray]:
        """The clearance to the k points nearest each pose's centre, bounded by the k-th (a lower bound for the
        rest), and whether that bound is what decided it (the exact answer may lie beyond the k)."""
        assert self.tree is not None
        half, radius = self.footprint.half_extents_m, self.footprint.footprint_radius_m
        d, idx = self.tree.query(flat[:, :2], k=k, distance_upper_bound=reach)
        d, idx = d.reshape(len(flat), k), idx.reshape(len(flat), k)
        valid = np.isfinite(d)
        if half is None:
            exact = np.where(valid, d - radius, np.inf)
        else:
            exact = np.where(valid, footprint_distances(flat, self.points[np.where(valid, idx, 0)], half, hypot=True),
                             np.inf)
        best = exact.min(axis=1)
        bound = np.where(valid[:, -1], d[:, -1] - radius, np.inf)  # beyond the k-th: at least this
        return np.minimum(best, bound), bound < best


def bounds_clearance(poses: np.ndarray, bounds: tuple[float, float, float, float], radius_m: float) -> np.ndarray:
    """How far the circumscribed disc at each pose keeps inside the world's bounds (leaving them ends the run)."""
    xmin, ymin, xmax, ymax = bounds
    x, y = poses[..., 0], poses[..., 1]
    return np.minimum(np.minimum(x - xmin, xmax - x), np.minimum(y - ymin, ymax - y)) - radius_m
