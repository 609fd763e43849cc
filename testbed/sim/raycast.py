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
        """Distance along each ray (world-frame angles) to the first surface; inf where none within range.

        With evenly spaced angles (a lidar's), each shape is tested only against the rays inside the
        angle its bounding circle subtends, rather than against every ray.
        """
        origin = np.asarray(origin, dtype=float)
        angles_rad = np.asarray(angles_rad, dtype=float)
        best = np.full(len(angles_rad), np.inf)
        offset = self.bound_centres - origin
        distance = np.linalg.norm(offset, axis=1)
        reach = distance - self.bound_radii <= max_range_m
        rays, shapes = self._pairs(angles_rad, offset, distance, reach)
        if len(rays):
            directions = np.column_stack([np.cos(angles_rad[rays]), np.sin(angles_rad[rays])])
            n_circles = len(self.radii)
            circle = shapes < n_circles
            t = np.full(len(rays), np.inf)
            if circle.any():
                t[circle] = _pair_circles(origin, directions[circle], self.centres[shapes[circle]],
                                          self.radii[shapes[circle]])
            if (~circle).any():
                b = shapes[~circle] - n_circles
                t[~circle] = _pair_boxes(origin, directions[~circle], self.box_centres[b], self.box_half[b],
                                         self.box_cos[b], self.box_sin[b])
            np.minimum.at(best, rays, t)
        best[best > max_range_m] = np.inf
        return best

    def _pairs(self, angles: np.ndarray, offset: np.ndarray, distance: np.ndarray,
               reach: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(ray index, shape index) of every ray that can meet a shape's bounding circle."""
        count = len(angles)
        spacing = float(angles[1] - angles[0]) if count > 1 else 1.0
        uniform = count > 1 and spacing > 0 and np.allclose(np.diff(angles), spacing, rtol=0, atol=1e-9)
        within = reach & (distance <= self.bound_radii)
        within[: len(self.radii)] = False  # a ray starting inside a circle sees nothing of it
        everywhere = np.flatnonzero(within)  # inside a box's bounding circle: any ray may meet the box
        index = np.flatnonzero(reach & (distance > self.bound_radii))
        if not uniform:  # any angles: every ray against every shape in range
            index = np.concatenate([index, everywhere])
            return np.repeat(np.arange(count), len(index)), np.tile(index, count)
        half = np.arcsin(np.clip(self.bound_radii[index] / distance[index], 0.0, 1.0))
        relative = np.mod(np.arctan2(offset[index, 1], offset[index, 0]) - angles[0], 2 * np.pi)
        rays_out, shapes_out = [], []
        for shift in (-2 * np.pi, 0.0, 2 * np.pi):  # intervals that straddle the first ray's angle, either way
            lo = np.maximum(np.ceil((relative + shift - half) / spacing - 1e-9).astype(np.int64), 0)
            hi = np.minimum(np.floor((relative + shift + half) / spacing + 1e-9).astype(np.int64), count - 1)
            lengths = np.maximum(hi - lo + 1, 0)
            total = int(lengths.sum())
            if total:
                shapes_out.append(np.repeat(index, lengths))
                rays_out.append(np.repeat(lo - np.cumsum(lengths) + lengths, lengths) + np.arange(total))
        if len(everywhere):
            rays_out.append(np.repeat(np.arange(count), len(everywhere)))
            shapes_out.append(np.tile(everywhere, count))
        if not rays_out:
            return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
        return np.concatenate(rays_out), np.concatenate(shapes_out)


def _pair_circles(origin: np.ndarray, directions: np.ndarray, centres: np.ndarray, radii: np.ndarray) -> np.ndarray:
    """Entry distance of ray k into circle k (rows paired), inf where it misses."""
    offset = centres - origin
    along = np.einsum("ij,ij->i", directions, offset)
    inside_sq = radii**2 - (np.einsum("ij,ij->i", offset, offset) - along * along)
    with np.errstate(invalid="ignore"):
        t = along - np.sqrt(inside_sq)
    return np.where((inside_sq >= 0) & (t >= 0), t, np.inf)


def _pair_boxes(origin: np.ndarray, directions: np.ndarray, centres: np.ndarray, half: np.ndarray,
                cos: np.ndarray, sin: np.ndarray) -> np.ndarray:
    """Entry distance of ray k into box k (rows paired): the slab test in the box's frame."""
    rel = origin[None, :] - centres
    o = np.column_stack([cos * rel[:, 0] + sin * rel[:, 1], -sin * rel[:, 0] + cos * rel[:, 1]])
    d = np.column_stack([cos * directions[:, 0] + sin * directions[:, 1],
                         -sin * directions[:, 0] + cos * directions[:, 1]])
    t_near = np.full(len(o), -np.inf)
    t_far = np.full(len(o), np.inf)
    for axis in range(2):
        with np.errstate(divide="ignore", invalid="ignore"):
            t1 = (-half[:, axis] - o[:, axis]) / d[:, axis]
            t2 = (half[:, axis] - o[:, axis]) / d[:, axis]
        parallel = np.abs(d[:, axis]) < 1e-15
        inside = np.abs(o[:, axis]) <= half[:, axis]
        t_near = np.maximum(t_near, np.where(parallel, np.where(inside, -np.inf, np.inf), np.minimum(t1, t2)))
        t_far = np.minimum(t_far, np.where(parallel, np.where(inside, np.inf, -np.inf), np.maximum(t1, t2)))
    return np.where((t_near <= t_far) & (t_near >= 0), t_near, np.inf)
