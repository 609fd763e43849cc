"""Planar obstacle shapes and exact distances, shared by planners and the testbed.

Every obstacle reduces to a disc or an oriented rectangle in the ground plane. Growing a
shape by the robot's footprint radius turns the robot into a point (configuration space).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Union

import numpy as np


@dataclass(frozen=True)
class Circle:
    centre: tuple[float, float]
    radius: float

    def outline(self, spacing_m: float = 0.05) -> np.ndarray:
        """Boundary polygon (K, 2), for drawing: vertices at most `spacing_m` apart (at least 16)."""
        count = max(16, int(math.ceil(2 * math.pi * self.radius / max(spacing_m, 1e-6))))
        angles = np.linspace(0.0, 2 * math.pi, count, endpoint=False)
        return np.asarray(self.centre) + self.radius * np.column_stack([np.cos(angles), np.sin(angles)])


@dataclass(frozen=True)
class Rectangle:
    centre: tuple[float, float]
    half_extents: tuple[float, float]
    yaw: float = 0.0

    def corners(self) -> np.ndarray:
        hx, hy = self.half_extents
        local = np.array([[hx, hy], [-hx, hy], [-hx, -hy], [hx, -hy]])
        return local @ _rot(self.yaw).T + np.asarray(self.centre)

    def outline(self, spacing_m: float = 0.05) -> np.ndarray:
        """Boundary polygon (4, 2), for drawing."""
        return self.corners()


Shape = Union[Circle, Rectangle]


def _rot(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s], [s, c]])


def _rect_local(rect: Rectangle, points: np.ndarray) -> np.ndarray:
    return (points - np.asarray(rect.centre)) @ _rot(rect.yaw)


def signed_distance(shape: Shape, points: np.ndarray) -> np.ndarray:
    """Distance from each point (..., 2) to the shape's boundary, negative inside."""
    points = np.asarray(points, dtype=float)
    if isinstance(shape, Circle):
        return np.linalg.norm(points - np.asarray(shape.centre), axis=-1) - shape.radius
    local = np.abs(_rect_local(shape, points)) - np.asarray(shape.half_extents)
    outside = np.linalg.norm(np.maximum(local, 0.0), axis=-1)
    inside = np.minimum(np.max(local, axis=-1), 0.0)
    return outside + inside


def nearest_point(shape: Shape, point: np.ndarray) -> np.ndarray:
    """The point of the shape's boundary nearest to `point` (the paper's P_i)."""
    point = np.asarray(point, dtype=float)
    if isinstance(shape, Circle):
        centre = np.asarray(shape.centre)
        offset = point - centre
        norm = float(np.linalg.norm(offset))
        direction = offset / norm if norm > 1e-12 else np.array([1.0, 0.0])
        return centre + shape.radius * direction
    h = np.asarray(shape.half_extents)
    local = _rect_local(shape, point[None])[0]
    clamped = np.clip(local, -h, h)
    if np.any(np.abs(local) > h):
        boundary = clamped
    else:  # inside: project to the nearest side
        axis = int(np.argmin(h - np.abs(local)))
        boundary = local.copy()
        boundary[axis] = np.copysign(h[axis], local[axis])
    return boundary @ _rot(shape.yaw).T + np.asarray(shape.centre)


def _point_segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    ab = b - a
    denom = np.einsum("...i,...i->...", ab, ab)
    t = np.where(denom > 0, np.einsum("...i,...i->...", p - a, ab) / np.where(denom > 0, denom, 1), 0.0)
    t = np.clip(t, 0.0, 1.0)
    return np.linalg.norm(a + t[..., None] * ab - p, axis=-1)


def _segment_distance(shape: Shape, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    if isinstance(shape, Circle):
        return _point_segment_distance(np.asarray(shape.centre), a, b) - shape.radius
    la, lb = _rect_local(shape, a), _rect_local(shape, b)
    h = np.asarray(shape.half_extents)
    # Endpoints to the rectangle, and the rectangle's corners to the segment.
    d = np.minimum(_box_distance(la, h), _box_distance(lb, h))
    for corner in np.array([[h[0], h[1]], [-h[0], h[1]], [-h[0], -h[1]], [h[0], -h[1]]]):
        d = np.minimum(d, _point_segment_distance(corner, la, lb))
    return np.where(_segment_crosses_box(la, lb, h), 0.0, d)


def _box_distance(p: np.ndarray, h: np.ndarray) -> np.ndarray:
    q = np.abs(p) - h
    return np.linalg.norm(np.maximum(q, 0.0), axis=-1) + np.minimum(np.max(q, axis=-1), 0.0)


def _segment_crosses_box(a: np.ndarray, b: np.ndarray, h: np.ndarray) -> np.ndarray:
    """Slab test: does segment a-b meet the axis-aligned box [-h, h]?"""
    d = b - a
    t0 = np.zeros(len(a))
    t1 = np.ones(len(a))
    for axis in range(2):
        with np.errstate(divide="ignore", invalid="ignore"):
            inv = 1.0 / d[:, axis]
            ta = (-h[axis] - a[:, axis]) * inv
            tb = (h[axis] - a[:, axis]) * inv
        parallel = np.abs(d[:, axis]) < 1e-15
        inside_slab = np.abs(a[:, axis]) <= h[axis]
        lo = np.where(parallel, np.where(inside_slab, -np.inf, np.inf), np.minimum(ta, tb))
        hi = np.where(parallel, np.where(inside_slab, np.inf, -np.inf), np.maximum(ta, tb))
        t0 = np.maximum(t0, lo)
        t1 = np.minimum(t1, hi)
    return t0 <= t1


@dataclass(frozen=True)
class GrownShape:
    """A shape grown by a margin (Minkowski sum with a disc): the robot becomes a point."""

    core: Shape
    margin_m: float

    def signed_distance(self, points: np.ndarray) -> np.ndarray:
        return signed_distance(self.core, points) - self.margin_m

    def segment_distance(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        return _segment_distance(self.core, np.atleast_2d(a), np.atleast_2d(b)) - self.margin_m

    def corner_discs(self) -> list[Circle]:
        """Discs whose boundary arcs make up the curved part of the grown boundary."""
        if isinstance(self.core, Circle):
            return [Circle(self.core.centre, self.core.radius + self.margin_m)]
        return [Circle((float(x), float(y)), self.margin_m) for x, y in self.core.corners()]

    def outline(self, spacing_m: float = 0.05) -> np.ndarray:
        """Boundary polygon of the grown shape (rounded corners), for drawing."""
        if isinstance(self.core, Circle):
            return Circle(self.core.centre, self.core.radius + self.margin_m).outline(spacing_m)
        corners = self.core.corners()  # counter-clockwise
        steps = max(2, int(math.ceil(math.pi / 2 * self.margin_m / spacing_m)))
        points = []
        for k, corner in enumerate(corners):
            start = self.core.yaw + math.pi / 2 * k  # corner k's arc spans the quarter turn after its outward normal
            angles = start + np.linspace(0.0, math.pi / 2, steps)
            points.append(corner + self.margin_m * np.column_stack([np.cos(angles), np.sin(angles)]))
        return np.vstack(points)


CHUNK = 4096  # queries per batch, to bound memory on large worlds


class GrownSet:
    """Grown obstacles as arrays, for batched clearance: discs vectorised, rectangles one by one."""

    def __init__(self, grown: Sequence[GrownShape]) -> None:
        centres, radii = [], []
        for g in grown:
            if isinstance(g.core, Circle):
                centres.append(g.core.centre)
                radii.append(g.core.radius + g.margin_m)
        self.centres = np.array(centres, dtype=float).reshape(-1, 2)
        self.radii = np.array(radii, dtype=float)
        self.others = [g for g in grown if not isinstance(g.core, Circle)]

    def point_clearance(self, pts: np.ndarray) -> np.ndarray:
        best = np.full(len(pts), np.inf)
        for lo in range(0, len(pts), CHUNK):
            p = pts[lo:lo + CHUNK]
            if len(self.radii):
                d = np.linalg.norm(p[:, None, :] - self.centres[None], axis=2) - self.radii[None]
                best[lo:lo + CHUNK] = d.min(axis=1)
            for g in self.others:
                best[lo:lo + CHUNK] = np.minimum(best[lo:lo + CHUNK], g.signed_distance(p))
        return best

    def segment_clearance(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        best = np.full(len(a), np.inf)
        for lo in range(0, len(a), CHUNK):
            sa, sb = a[lo:lo + CHUNK], b[lo:lo + CHUNK]
            if len(self.radii):
                ab = sb - sa
                denom = np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-300)
                ap = self.centres[None] - sa[:, None]  # (S, N, 2)
                t = np.clip(np.einsum("snk,sk->sn", ap, ab) / denom[:, None], 0.0, 1.0)
                closest = sa[:, None] + t[..., None] * ab[:, None]
                d = np.linalg.norm(closest - self.centres[None], axis=2) - self.radii[None]
                best[lo:lo + CHUNK] = d.min(axis=1)
            for g in self.others:
                best[lo:lo + CHUNK] = np.minimum(best[lo:lo + CHUNK], g.segment_distance(sa, sb))
        return best


class ClearanceGrid:
    """Exact free-space tests for many single points and segments (a sampling planner's motion checks).

    The clearance at every cell centre of a grid over the bounds is computed once. Clearance is
    1-Lipschitz, so at a point it lies within half a cell diagonal of its cell's value: a segment whose
    samples all keep more than that plus half the sample spacing is free, one with a sample certainly
    inside is blocked, and only the rest (near a boundary) are measured exactly. The answers are the
    exact test's, to the last decision.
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

    def point_free(self, point: np.ndarray) -> bool:
        """Clearance > 0 (strictly outside every grown obstacle)."""
        value = self._value(float(point[0]), float(point[1]))
        if value is not None and value > self.slack_m:
            return True
        if value is not None and value < -self.slack_m:
            return False
        return bool(self.grown.point_clearance(np.asarray(point, dtype=float).reshape(1, 2))[0] > 0.0)

    def _value(self, x: float, y: float) -> float | None:
        """The clearance at the centre of the cell nearest to (x, y); None off the grid."""
        ix = math.floor((x - self._x0) * self._per_cell + 0.5)
        iy = math.floor((y - self._y0) * self._per_cell + 0.5)
        if 0 <= ix < self._nx and 0 <= iy < self._ny:
            return self._rows[ix][iy]
        return None

    def segment_free(self, a: np.ndarray, b: np.ndarray) -> bool:
        """Segment clearance > 0, as `GrownSet.segment_clearance(a, b) > 0`.

        Bisection: a piece is free when the free discs about its ends (radius: a lower bound of the
        clearance there) cover it; a midpoint certainly inside blocks it; a piece shorter than a
        quarter cell still uncovered lies at a boundary, and the exact test decides.
        """
        slack, shortest = self.slack_m, self.cell_m / 4
        ax, ay, bx, by = float(a[0]), float(a[1]), float(b[0]), float(b[1])
        va, vb = self._value(ax, ay), self._value(bx, by)
        if va is None or vb is None:
            return self._exact(a, b)
        if va + slack < 0 or vb + slack < 0:
            return False
        pieces = [(ax, ay, va - slack, bx, by, vb - slack)]
        while pieces:
            ax, ay, ca, bx, by, cb = pieces.pop()
            length = math.hypot(bx - ax, by - ay)
            if max(ca, 0.0) + max(cb, 0.0) > length:
                continue
            if length < shortest:
                return self._exact(a, b)
            mx, my = (ax + bx) / 2, (ay + by) / 2
            vm = self._value(mx, my)
            if vm is None:
                return self._exact(a, b)
            if vm + slack < 0:
                return False
            pieces.append((ax, ay, ca, mx, my, vm - slack))
            pieces.append((mx, my, vm - slack, bx, by, cb))
        return True

    def _exact(self, a: np.ndarray, b: np.ndarray) -> bool:
        return bool(self.grown.segment_clearance(np.asarray(a, float).reshape(1, 2),
                                                 np.asarray(b, float).reshape(1, 2))[0] > 0.0)
