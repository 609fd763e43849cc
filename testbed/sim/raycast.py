"""Exact planar ray casting against vertical prisms: the lidar's rays for cylinder and box obstacles.

Bullet casts a ray against a convex shape with an iterative convex cast, about 40 us a ray in a
BARN world (720 rays: 27 ms a scan, five times the physics of a control step). A horizontal ray
at the lidar's height meets a vertical cylinder or box exactly where its planar section does, so
those are cast here in closed form; anything else (a URDF's own geometry) still goes to Bullet.
`tests/test_sensing.py` checks the two against each other.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from planners.geometry import Circle, Rectangle, Shape


class PlanarRayCaster:
    """Ranges along rays in the plane to the nearest of a fixed set of circles and rectangles."""

    def __init__(self, shapes: Sequence[Shape]) -> None:
        circles = [s for s in shapes if isinstance(s, Circle)]
        boxes = [s for s in shapes if isinstance(s, Rectangle)]
        self.centres = np.array([c.centre for c in circles], dtype=float).reshape(-1, 2)
        self.radii = np.array([c.radius for c in circles], dtype=float)
        self.box_centres = np.array([b.centre for b in boxes], dtype=float).reshape(-1, 2)
        self.box_half = np.array([b.half_extents for b in boxes], dtype=float).reshape(-1, 2)
        self.box_cos = np.cos([b.yaw for b in boxes])
        self.box_sin = np.sin([b.yaw for b in boxes])
        # A bounding circle per shape, to skip the shapes out of range.
        self.bound_centres = np.vstack([self.centres, self.box_centres])
        self.bound_radii = np.concatenate([self.radii, np.linalg.norm(self.box_half, axis=1)])

    def __len__(self) -> int:
        return len(self.radii) + len(self.box_half)

    def ranges(self, origin: np.ndarray, angles_rad: np.ndarray, max_range_m: float) -> np.ndarray:
        """Distance along each ray (world-frame angles) to the first surface; inf where none within range."""
        origin = np.asarray(origin, dtype=float)
        directions = np.column_stack([np.cos(angles_rad), np.sin(angles_rad)])
        best = np.full(len(angles_rad), np.inf)
        reach = np.linalg.norm(self.bound_centres - origin, axis=1) - self.bound_radii <= max_range_m
        n_circles = len(self.radii)
        near_circles = np.flatnonzero(reach[:n_circles])
        if len(near_circles):
            best = np.minimum(best, _ray_circles(origin, directions, self.centres[near_circles],
                                                 self.radii[near_circles]))
        near_boxes = np.flatnonzero(reach[n_circles:])
        if len(near_boxes):
            best = np.minimum(best, _ray_boxes(origin, directions, self.box_centres[near_boxes],
                                               self.box_half[near_boxes], self.box_cos[near_boxes],
                                               self.box_sin[near_boxes]))
        best[best > max_range_m] = np.inf
        return best


def _ray_circles(origin: np.ndarray, directions: np.ndarray, centres: np.ndarray, radii: np.ndarray) -> np.ndarray:
    offset = centres - origin  # (C, 2)
    along = directions @ offset.T  # (R, C): distance along the ray to the closest approach
    across_sq = np.sum(offset * offset, axis=1)[None, :] - along * along
    inside_sq = radii[None, :] ** 2 - across_sq
    with np.errstate(invalid="ignore"):
        t = along - np.sqrt(inside_sq)
    t = np.where((inside_sq >= 0) & (t >= 0), t, np.inf)  # a ray starting inside a circle sees nothing of it
    return t.min(axis=1)


def _ray_boxes(origin: np.ndarray, directions: np.ndarray, centres: np.ndarray, half: np.ndarray,
               cos: np.ndarray, sin: np.ndarray) -> np.ndarray:
    """Slab test in each box's frame; the entry distance of rays that start outside the box."""
    rel = origin[None, :] - centres  # (B, 2)
    ox = cos * rel[:, 0] + sin * rel[:, 1]  # (B,)
    oy = -sin * rel[:, 0] + cos * rel[:, 1]
    dx = directions[:, :1] * cos[None, :] + directions[:, 1:] * sin[None, :]  # (R, B)
    dy = -directions[:, :1] * sin[None, :] + directions[:, 1:] * cos[None, :]
    t_near = np.full(dx.shape, -np.inf)
    t_far = np.full(dx.shape, np.inf)
    for o, d, h in ((ox, dx, half[:, 0]), (oy, dy, half[:, 1])):
        with np.errstate(divide="ignore", invalid="ignore"):
            t1 = (-h[None, :] - o[None, :]) / d
            t2 = (h[None, :] - o[None, :]) / d
        parallel = np.abs(d) < 1e-15
        inside = np.abs(o)[None, :] <= h[None, :]
        lo = np.where(parallel, np.where(inside, -np.inf, np.inf), np.minimum(t1, t2))
        hi = np.where(parallel, np.where(inside, np.inf, -np.inf), np.maximum(t1, t2))
        t_near = np.maximum(t_near, lo)
        t_far = np.minimum(t_far, hi)
    hit = (t_near <= t_far) & (t_near >= 0)
    return np.where(hit, t_near, np.inf).min(axis=1)
