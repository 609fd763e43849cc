"""Planar obstacle shapes and exact distances: the geometry kernel of planners and testbed.

Every obstacle reduces to a disc or an oriented rectangle in the ground plane. Growing a
shape by the robot's footprint radius turns the robot into a point (configuration space).
Each distance is written once here: the box distance (`box_distance`, which obstacles, the
robot's footprint and the world generators all use), the point-segment distance, the robot's
rectangle at poses against points (`footprint_clearance`) and the walls that fence the
bounds (`bound_walls`). `GrownSet` answers the exact batched queries; planners.freespace
holds the accelerated ones behind the same interface.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import lru_cache
from typing import Protocol, Union

import numpy as np

from planners.compiled import compiled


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


def in_box_frame(points: np.ndarray, centre: np.ndarray | Sequence[float], yaw: float) -> np.ndarray:
    """Points (..., 2) in the frame of a box at `centre` turned by `yaw` (centre broadcasts: many boxes at once).

    A matrix product (BLAS, which may fuse the multiply-adds), where `in_pose_frames` writes the products out:
    the two can differ in the last bit, and each keeps what its callers have always had.
    """
    return (points - np.asarray(centre)) @ _rot(yaw)


def _rect_local(rect: Rectangle, points: np.ndarray) -> np.ndarray:
    return in_box_frame(points, rect.centre, rect.yaw)


def signed_distance(shape: Shape, points: np.ndarray) -> np.ndarray:
    """Distance from each point (..., 2) to the shape's boundary, negative inside."""
    points = np.asarray(points, dtype=float)
    if isinstance(shape, Circle):
        return np.linalg.norm(points - np.asarray(shape.centre), axis=-1) - shape.radius
    return box_distance(_rect_local(shape, points), shape.half_extents)


def box_distance(local: np.ndarray, half_extents: Sequence[float] | np.ndarray, *, hypot: bool = False) -> np.ndarray:
    """Distance from points in a box's own frame (..., 2) to the box [-h, h] x [-h', h'], negative inside.

    The one rectangle distance: the Euclidean length of the offset beyond the sides, plus the depth (the
    nearest side's distance) inside. `hypot`: that length by np.hypot rather than np.linalg.norm. The two
    differ in the last bit in a sixth of the corner region, and followers and the safety layer carry such a
    bit into whole trajectories; the footprint against sensed points has always used np.hypot, the shapes
    np.linalg.norm, and each keeps its own so that every result stays as it was.
    """
    h = np.asarray(half_extents, dtype=float)
    if hypot:
        return _box_distance_by_hypot(np.abs(local[..., 0]) - h[0], np.abs(local[..., 1]) - h[1])
    q = np.abs(local) - h
    return np.linalg.norm(np.maximum(q, 0.0), axis=-1) + np.minimum(np.max(q, axis=-1), 0.0)


def _box_distance_by_hypot(qx: np.ndarray, qy: np.ndarray) -> np.ndarray:
    """box_distance's hypot spelling on the two coordinates apart (|x| - h, |y| - h'): no (..., 2) stack, which
    the footprint's many poses x points would pay for twice."""
    return np.hypot(np.maximum(qx, 0.0), np.maximum(qy, 0.0)) + np.minimum(np.maximum(qx, qy), 0.0)


def circumradius(shape: Shape) -> float:
    """The radius of the least circle about the shape's centre that holds it."""
    return float(shape.radius) if isinstance(shape, Circle) else float(math.hypot(*shape.half_extents))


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


def point_segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance from points p to segments a-b (..., 2, broadcast together); a point where a segment has no length."""
    ab = b - a
    denom = np.einsum("...i,...i->...", ab, ab)
    t = np.where(denom > 0, np.einsum("...i,...i->...", p - a, ab) / np.where(denom > 0, denom, 1), 0.0)
    t = np.clip(t, 0.0, 1.0)
    return np.linalg.norm(a + t[..., None] * ab - p, axis=-1)


def _segment_distance(shape: Shape, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    if isinstance(shape, Circle):
        return point_segment_distance(np.asarray(shape.centre), a, b) - shape.radius
    la, lb = _rect_local(shape, a), _rect_local(shape, b)
    h = np.asarray(shape.half_extents)
    # Endpoints to the rectangle, and the rectangle's corners to the segment.
    d = np.minimum(box_distance(la, h), box_distance(lb, h))
    for corner in np.array([[h[0], h[1]], [-h[0], h[1]], [-h[0], -h[1]], [h[0], -h[1]]]):
        d = np.minimum(d, point_segment_distance(corner, la, lb))
    return np.where(_segment_crosses_box(la, lb, h), 0.0, d)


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


# --- the robot's footprint at poses -----------------------------------------------------------------


class RobotFootprint(Protocol):
    """The robot's outline: the rectangle `half_extents_m` about its centre where known, else the disc of
    `footprint_radius_m` (planners.base.RobotLimits is one)."""

    @property
    def footprint_radius_m(self) -> float: ...

    @property
    def half_extents_m(self) -> tuple[float, float] | None: ...


def in_pose_frames(poses: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Points in the frame of each pose (x forward, y left): poses (P, 3); points (M, 2) shared or (P, M, 2)
    per pose; (P, M, 2)."""
    return np.stack(_pose_frame_coordinates(poses, points), axis=-1)


def _pose_frame_coordinates(poses: np.ndarray, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """`in_pose_frames`' two coordinates apart, (P, M) each: along each pose's heading, and to its left."""
    offset = points - poses[:, None, :2]
    c, s = np.cos(poses[:, 2])[:, None], np.sin(poses[:, 2])[:, None]
    return c * offset[..., 0] + s * offset[..., 1], -s * offset[..., 0] + c * offset[..., 1]


def from_pose_frames(poses: np.ndarray, local: np.ndarray) -> np.ndarray:
    """Points (K, 2) given in each pose's frame, in the world: (P, K, 2); the inverse of `in_pose_frames`."""
    c, s = np.cos(poses[:, 2])[:, None], np.sin(poses[:, 2])[:, None]
    return poses[:, None, :2] + np.stack([c * local[:, 0] - s * local[:, 1], s * local[:, 0] + c * local[:, 1]],
                                         axis=-1)


def footprint_distances(poses: np.ndarray, points: np.ndarray, half_extents_m: Sequence[float], *,
                        hypot: bool = False) -> np.ndarray:
    """Distance from the rectangle at each pose (P, 3) to each point ((M, 2), or (P, M, 2) per pose): (P, M),
    negative inside. `hypot`: as box_distance's."""
    if not hypot:
        return box_distance(in_pose_frames(poses, points), half_extents_m)
    along, across = _pose_frame_coordinates(poses, points)
    return _box_distance_by_hypot(np.abs(along) - half_extents_m[0], np.abs(across) - half_extents_m[1])


def footprint_clearance(poses: np.ndarray, points: np.ndarray, footprint: RobotFootprint) -> np.ndarray:
    """Distance from the footprint at each pose (..., 3) to the nearest point (M, 2); inf with no points.

    The rectangle where it is known, the circumscribed disc otherwise; negative inside the footprint
    (how deep the deepest point lies). Exact; planners.freespace.PointIndex answers the same, faster.
    """
    poses = np.asarray(poses, dtype=float)
    shape = poses.shape[:-1]
    flat = poses.reshape(-1, 3)
    points = np.asarray(points, dtype=float).reshape(-1, 2)
    if len(points) == 0 or len(flat) == 0:
        return np.full(shape, np.inf)
    if footprint.half_extents_m is None:
        offset = points[None, :, :] - flat[:, None, :2]  # (P, M, 2)
        distance = np.sqrt(np.einsum("pmi,pmi->pm", offset, offset)) - footprint.footprint_radius_m
        return distance.min(axis=1).reshape(shape)
    h = footprint.half_extents_m
    nearest = _kernels().footprint_nearest(np.ascontiguousarray(flat), np.cos(flat[:, 2]), np.sin(flat[:, 2]),
                                           np.ascontiguousarray(points), float(h[0]), float(h[1]))
    return nearest.reshape(shape)


def pose_clearance(pose: tuple[float, float, float], points: np.ndarray, footprint: RobotFootprint) -> float:
    """`footprint_clearance` at one pose (x, y, yaw), as a float; without a batch's array handling."""
    points = np.asarray(points, dtype=float).reshape(-1, 2)
    if footprint.half_extents_m is None or len(points) == 0:
        return float(footprint_clearance(np.array(pose, dtype=float), points, footprint))
    poses = np.array([pose], dtype=float)
    h = footprint.half_extents_m
    return float(_kernels().footprint_nearest(poses, np.cos(poses[:, 2]), np.sin(poses[:, 2]),
                                              np.ascontiguousarray(points), float(h[0]), float(h[1]))[0])


def first_pose_within(poses: np.ndarray, points: np.ndarray, footprint: RobotFootprint, floor_m: float) -> int:
    """The index of the first of the poses (P, 3) where the footprint comes nearer than `floor_m` to one of the
    points (M, 2), -1 where none does: `footprint_clearance(poses, points, footprint) < floor_m`'s first, found
    without measuring the poses after it (a check along an arc asks only where it is first blocked)."""
    poses = np.asarray(poses, dtype=float).reshape(-1, 3)
    points = np.asarray(points, dtype=float).reshape(-1, 2)
    if footprint.half_extents_m is None or len(points) == 0 or len(poses) == 0:
        blocked = np.flatnonzero(footprint_clearance(poses, points, footprint) < floor_m)
        return int(blocked[0]) if len(blocked) else -1
    h = footprint.half_extents_m
    return int(_kernels().first_within(np.ascontiguousarray(poses), np.cos(poses[:, 2]), np.sin(poses[:, 2]),
                                       np.ascontiguousarray(points), float(h[0]), float(h[1]), float(floor_m)))


def _footprint_nearest(poses: np.ndarray, cos: np.ndarray, sin: np.ndarray, points: np.ndarray, half_x: float,
                       half_y: float) -> np.ndarray:
    """Per pose, the least of `footprint_distances(..., hypot=True)` over the points, pose by pose and point
    by point without the (P, M) arrays (compiled): the same floats, `tests/test_geometry.py` checks. A point
    whose larger box offset max(qx, qy) is no less than the least so far is passed over: its distance is at
    least that (a rounded hypot is never below its larger leg), so it could not be the new least."""
    out = np.empty(poses.shape[0])
    for k in range(poses.shape[0]):
        x, y, c, s = poses[k, 0], poses[k, 1], cos[k], sin[k]
        least = math.inf
        for m in range(len(points)):
            ox, oy = points[m, 0] - x, points[m, 1] - y
            qx = abs(c * ox + s * oy) - half_x
            qy = abs(-s * ox + c * oy) - half_y
            if max(qx, qy) >= least:
                continue
            distance = math.hypot(max(qx, 0.0), max(qy, 0.0)) + min(max(qx, qy), 0.0)
            if distance < least:
                least = distance
        out[k] = least
    return out


def _first_within(poses: np.ndarray, cos: np.ndarray, sin: np.ndarray, points: np.ndarray, half_x: float,
                  half_y: float, floor: float) -> int:
    """`first_pose_within` pose by pose (compiled): the first pose with a point whose distance, as
    `_footprint_nearest` measures it, is below `floor`; -1 if none. Points outside the poses' bounding box grown
    by `floor`, the rectangle's circumradius and 1e-9 m (far more than the rounding) are left out first: they lie
    farther than that from every pose's centre, so their distance is above `floor` at every pose."""
    reach = floor + math.sqrt(half_x * half_x + half_y * half_y) + 1e-9
    kept = np.empty(len(points), dtype=np.int64)
    count = 0
    if reach > 0.0 and poses.shape[0] > 0:
        lo_x, hi_x, lo_y, hi_y = poses[0, 0], poses[0, 0], poses[0, 1], poses[0, 1]
        for k in range(1, poses.shape[0]):
            lo_x, hi_x = min(lo_x, poses[k, 0]), max(hi_x, poses[k, 0])
            lo_y, hi_y = min(lo_y, poses[k, 1]), max(hi_y, poses[k, 1])
        lo_x, hi_x, lo_y, hi_y = lo_x - reach, hi_x + reach, lo_y - reach, hi_y + reach
        for m in range(len(points)):
            if lo_x <= points[m, 0] <= hi_x and lo_y <= points[m, 1] <= hi_y:
                kept[count] = m
                count += 1
    else:
        for m in range(len(points)):
            kept[m] = m
        count = len(points)
    for k in range(poses.shape[0]):
        x, y, c, s = poses[k, 0], poses[k, 1], cos[k], sin[k]
        for i in range(count):
            m = kept[i]
            ox, oy = points[m, 0] - x, points[m, 1] - y
            qx = abs(c * ox + s * oy) - half_x
            qy = abs(-s * ox + c * oy) - half_y
            if max(qx, qy) >= floor:
                continue
            if math.hypot(max(qx, 0.0), max(qy, 0.0)) + min(max(qx, qy), 0.0) < floor:
                return k
    return -1


# --- nearest points along a path ------------------------------------------------------------------


def nearest_point_index(points: np.ndarray, position: np.ndarray) -> tuple[int, float]:
    """The index of the nearest of the points (N, 2, at least one) to `position`, and its distance: the argmin and
    the min of `np.linalg.norm(points - position, axis=1)`, to the bit."""
    points = np.ascontiguousarray(points, dtype=float).reshape(-1, 2)
    index, distance = _kernels().nearest(points, float(position[0]), float(position[1]))
    return int(index), float(distance)


def polyline_distance(path: np.ndarray, position: np.ndarray) -> float:
    """Distance from `position` to the polyline through the points of `path` (N >= 2, 2): the least over its
    segments of the distance to the segment's nearest point (the numpy expression it replaced, to the bit)."""
    path = np.ascontiguousarray(path, dtype=float).reshape(-1, 2)
    return float(_kernels().polyline(path, float(position[0]), float(position[1])))


def _nearest(points: np.ndarray, x: float, y: float) -> tuple[int, float]:
    """`nearest_point_index` point by point (compiled): the first of the least distances, as numpy's norm sums them."""
    best, index = math.inf, 0
    for i in range(len(points)):
        dx, dy = points[i, 0] - x, points[i, 1] - y
        distance = math.sqrt(dx * dx + dy * dy)
        if distance < best:
            best, index = distance, i
    return index, best


def _polyline(path: np.ndarray, x: float, y: float) -> float:
    """`polyline_distance` segment by segment (compiled): each segment's parameter of the nearest point,
    clamped to [0, 1] (a segment of no length counts as one of 1e-12 squared), then the distance to it."""
    best = math.inf
    for i in range(len(path) - 1):
        ax, ay = path[i, 0], path[i, 1]
        abx, aby = path[i + 1, 0] - ax, path[i + 1, 1] - ay
        length2 = abx * abx + aby * aby
        t = ((x - ax) * abx + (y - ay) * aby) / (length2 if length2 > 1e-12 else 1e-12)
        t = t if t > 0.0 else 0.0
        t = t if t < 1.0 else 1.0
        qx, qy = ax + t * abx - x, ay + t * aby - y
        distance = math.sqrt(qx * qx + qy * qy)
        if distance < best:
            best = distance
    return best


@dataclass(frozen=True)
class _Kernels:
    footprint_nearest: Callable[..., np.ndarray]
    first_within: Callable[..., int]
    nearest: Callable[..., tuple[int, float]]
    polyline: Callable[..., float]


@lru_cache(maxsize=1)
def _kernels() -> _Kernels:
    """The loops above compiled by numba (cached on disk beside this module), on first use: not at import."""
    return _Kernels(compiled(_footprint_nearest), compiled(_first_within), compiled(_nearest), compiled(_polyline))


def load_kernels() -> None:
    """Compile the footprint's and the path's loops, or load them compiled from the disk cache, now rather than at
    the first step."""
    kernels = _kernels()
    kernels.footprint_nearest(np.zeros((1, 3)), np.ones(1), np.zeros(1), np.zeros((1, 2)), 0.1, 0.1)
    kernels.first_within(np.zeros((1, 3)), np.ones(1), np.zeros(1), np.zeros((1, 2)), 0.1, 0.1, 0.0)
    kernels.nearest(np.zeros((2, 2)), 0.0, 0.0)
    kernels.polyline(np.zeros((2, 2)), 0.0, 0.0)


def outline_samples(half_extents_m: Sequence[float], spacing_m: float = 0.01) -> np.ndarray:
    """Points (K, 2) along the rectangle [-h, h] x [-h', h'] at most about `spacing_m` apart, corners included."""
    h = np.asarray(half_extents_m, dtype=float)
    n = max(2, int(math.ceil(4 * float(h.sum()) / spacing_m)))
    t = np.linspace(0.0, 1.0, n, endpoint=False)
    corners = np.array([[h[0], h[1]], [-h[0], h[1]], [-h[0], -h[1]], [h[0], -h[1]], [h[0], h[1]]])
    return np.vstack([a + (b - a) * t[:, None] for a, b in zip(corners[:-1], corners[1:])])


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


def bound_walls(bounds: Sequence[float], radius_m: float, thickness_m: float = 1.0) -> list[Rectangle]:
    """Four walls just outside the bounds whose faces, grown by `radius_m`, lie on the bounds.

    An exact shortest path ignores bounds; with these walls (grown by the same radius) it keeps the
    robot's centre inside them and cannot go round a wall's end. Left, right, bottom, top.
    """
    xmin, ymin, xmax, ymax = bounds
    r, t = radius_m, thickness_m
    cx, cy = (xmin + xmax) / 2, (ymin + ymax) / 2
    hx, hy = (xmax - xmin) / 2 + r + t, (ymax - ymin) / 2 + r + t
    return [Rectangle((xmin - r - t / 2, cy), (t / 2, hy)), Rectangle((xmax + r + t / 2, cy), (t / 2, hy)),
            Rectangle((cx, ymin - r - t / 2), (hx, t / 2)), Rectangle((cx, ymax + r + t / 2), (hx, t / 2))]


CHUNK = 4096  # queries per batch, to bound memory on large worlds


PRUNE_SLACK_M = 1e-9  # a bound this near the least so far is measured all the same (the bound's own rounding)


class GrownSet:
    """Grown obstacles as arrays, for exact batched queries: discs vectorised, rectangles one by one.

    The exact implementation of the free-space queries (planners.freespace.FreeSpace): a point or a
    segment is free where its clearance is at least -tolerance_m. planners.freespace holds the
    accelerated implementations, which give the same answers.
    """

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
                best[lo:lo + CHUNK] = self.disc_gaps(sa, sb, slice(None)).min(axis=1)
            for g in self.others:
                best[lo:lo + CHUNK] = np.minimum(best[lo:lo + CHUNK], g.segment_distance(sa, sb))
        return best

    def disc_gaps(self, a: np.ndarray, b: np.ndarray, discs: slice) -> np.ndarray:
        """Clearance of each segment a-b (S, 2) to each of the selected discs: (S, K)."""
        centres, radii = self.centres[discs], self.radii[discs]
        return point_segment_distance(centres[None], a[:, None], b[:, None]) - radii[None]

    def points_free(self, points: np.ndarray, tolerance_m: float = 0.0) -> np.ndarray:
        """Whether each point (N, 2) keeps clear of every grown obstacle: clearance >= -tolerance_m."""
        return self.point_clearance(points) >= -tolerance_m

    def segments_free(self, a: np.ndarray, b: np.ndarray, tolerance_m: float = 0.0) -> np.ndarray:
        """Whether each segment a-b (N, 2) keeps clear of every grown obstacle: clearance >= -tolerance_m."""
        return self.segment_clearance(a, b) >= -tolerance_m

    def footprint_clearance(self, poses: np.ndarray, footprint: RobotFootprint) -> np.ndarray:
        """Distance from the robot's footprint at each pose (P, 3) to the nearest grown obstacle; negative: overlap.

        The disc of the footprint radius where no rectangle is known. Discs are exact (the box distance of
        the centre in the robot's frame); rectangles are measured at the robot's outline (every 1 cm) and
        at their corners, exact to that spacing.
        """
        poses = np.asarray(poses, dtype=float).reshape(-1, 3)
        if footprint.half_extents_m is None:
            return self.point_clearance(poses[:, :2]) - footprint.footprint_radius_m
        half = footprint.half_extents_m
        best = np.full(len(poses), np.inf)
        if len(self.radii):
            for lo in range(0, len(poses), CHUNK):
                distance = footprint_distances(poses[lo:lo + CHUNK], self.centres, half) - self.radii[None]
                best[lo:lo + CHUNK] = distance.min(axis=1)
        if self.others:
            samples = outline_samples(half)
            # The footprint is at least its centre's distance from a rectangle less the circumscribed radius (its
            # outline and corners too, inside included): a rectangle is measured only at the poses where that bound
            # is under the least so far, the one with the lowest bound first. Each pose's figures are its own and
            # the least does not depend on the order, so this is what measuring every pose against every one gives.
            reach_m = max(footprint.footprint_radius_m, math.hypot(*half))  # circumscribed, whatever it says
            lower = np.array([g.signed_distance(poses[:, :2]) for g in self.others]) - reach_m
            lowest = np.argmin(lower, axis=0)
            for first in (True, False):
                for k, g in enumerate(self.others):
                    assert isinstance(g.core, Rectangle)  # every shape but a disc
                    rows = np.flatnonzero(((lowest == k) == first) & (lower[k] <= best + PRUNE_SLACK_M))
                    if not len(rows):
                        continue
                    near = poses[rows]
                    outline = g.signed_distance(from_pose_frames(near, samples)).min(axis=1)
                    corners = footprint_distances(near, g.core.corners(), half).min(axis=1) - g.margin_m
                    best[rows] = np.minimum(np.minimum(best[rows], outline), corners)
        return best
