"""Exact planar ray casting against vertical prisms: the lidar's rays for cylinder and box obstacles.

Bullet casts a ray against a convex shape with an iterative convex cast, about 40 us a ray in a
BARN world (720 rays: 27 ms a scan, five times the physics of a control step). A horizontal ray
at the lidar's height meets a vertical cylinder or box exactly where its planar section does, so
those are cast here in closed form; anything else (a URDF's own geometry) still goes to Bullet.
`tests/test_sensing.py` checks the two against each other.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Callable, Sequence
from functools import lru_cache
from typing import NamedTuple

import numpy as np

from planners.compiled import compiled
from planners.geometry import Circle, Rectangle, Shape


class PlanarRayCaster:
    """Ranges along rays in the plane to the nearest of a fixed set of circles and rectangles."""

    def __init__(self, shapes: Sequence[Shape]) -> None:
        circles = [s for s in shapes if isinstance(s, Circle)]
        boxes = [s for s in shapes if isinstance(s, Rectangle)]
        self._circle_rows = np.array([i for i, s in enumerate(shapes) if isinstance(s, Circle)], dtype=np.int64)
        self._box_rows = np.array([i for i, s in enumerate(shapes) if isinstance(s, Rectangle)], dtype=np.int64)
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

    def translated(self, offsets: np.ndarray) -> PlanarRayCaster:
        """The same shapes, each moved by its row of `offsets` (N, 2), in the order they were given:
        a mover's shape where it is now, without building the caster again."""
        out = copy.copy(self)
        out.centres, out.box_centres, out.bound_centres = self._moved_centres(offsets)
        return out

    def _moved_centres(self, offsets: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The circles', the boxes' and the bounding circles' centres, each shape moved by its row of `offsets`."""
        centres = self.centres + offsets[self._circle_rows].reshape(-1, 2)
        box_centres = self.box_centres + offsets[self._box_rows].reshape(-1, 2)
        return centres, box_centres, np.concatenate((centres, box_centres)) if len(box_centres) else centres

    def lower_translated(self, best: np.ndarray, origin: np.ndarray, angles_rad: np.ndarray, cos_rays: np.ndarray,
                         sin_rays: np.ndarray, max_range_m: float, offsets: np.ndarray) -> None:
        """`translated(offsets).lower(...)` without building the moved caster (a mover's shapes, every scan)."""
        centres, box_centres, bound_centres = self._moved_centres(offsets)
        self._lower(best, origin, angles_rad, cos_rays, sin_rays, max_range_m, centres, box_centres, bound_centres)

    def ranges(self, origin: np.ndarray, angles_rad: np.ndarray, max_range_m: float) -> np.ndarray:
        """Distance along each ray (world-frame angles) to the first surface; inf where none within range.

        With evenly spaced angles (a lidar's), each shape is tested only against the rays inside the
        angle its bounding circle subtends, rather than against every ray.
        """
        angles_rad = np.asarray(angles_rad, dtype=float)
        best = np.full(len(angles_rad), np.inf)
        self.lower(best, origin, angles_rad, np.cos(angles_rad), np.sin(angles_rad), max_range_m)
        best[best > max_range_m] = np.inf
        return best

    def lower(self, best: np.ndarray, origin: np.ndarray, angles_rad: np.ndarray, cos_rays: np.ndarray,
              sin_rays: np.ndarray, max_range_m: float) -> None:
        """`ranges` into `best`: each ray's range lowered to its first surface where that is nearer (the cosines
        and sines of the angles given, for several casters of one scan). Beyond the range too: the caller's to drop."""
        self._lower(best, origin, angles_rad, cos_rays, sin_rays, max_range_m, self.centres, self.box_centres,
                    self.bound_centres)

    def _lower(self, best: np.ndarray, origin: np.ndarray, angles_rad: np.ndarray, cos_rays: np.ndarray,
               sin_rays: np.ndarray, max_range_m: float, centres: np.ndarray, box_centres: np.ndarray,
               bound_centres: np.ndarray) -> None:
        kernels = _kernels()
        ox, oy = float(origin[0]), float(origin[1])
        shapes, first, last = kernels.runs(ox, oy, np.asarray(angles_rad, dtype=float), bound_centres,
                                           self.bound_radii, len(self.radii), float(max_range_m))
        if len(shapes):
            kernels.cast(ox, oy, cos_rays, sin_rays, shapes, first, last, centres, self.radii,
                         box_centres, self.box_half, self.box_cos, self.box_sin, best)


def _runs(ox: float, oy: float, angles: np.ndarray, bound_centres: np.ndarray, bound_radii: np.ndarray,
          n_circles: int, max_range_m: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(shape index, first ray, last ray) of every run of rays that can meet a shape's bounding circle
    (compiled): only shapes in range; every ray for a box whose bounding circle holds the origin (any ray may
    meet it) and for every shape where the angles are not evenly spaced; none for a circle holding the origin (a
    ray starting inside it sees nothing of it). A run may reach past the shape: `_cast_runs` decides each ray."""
    count = len(angles)
    n = len(bound_radii)
    spacing = angles[1] - angles[0] if count > 1 else 1.0
    uniform = count > 1 and spacing > 0
    for i in range(count - 1):
        if not uniform:
            break
        uniform = abs((angles[i + 1] - angles[i]) - spacing) <= 1e-9
    turn = 2 * math.pi
    shapes = np.empty(3 * n, dtype=np.int64)
    first = np.empty(3 * n, dtype=np.int64)
    last = np.empty(3 * n, dtype=np.int64)
    m = 0
    for s in range(n):
        dx, dy = bound_centres[s, 0] - ox, bound_centres[s, 1] - oy
        distance = math.sqrt(dx * dx + dy * dy)
        radius = bound_radii[s]
        if distance - radius > max_range_m or (distance <= radius and s < n_circles):
            continue
        if distance <= radius or not uniform:
            shapes[m], first[m], last[m] = s, 0, count - 1
            m += 1
            continue
        half = math.asin(min(radius / distance, 1.0))
        relative = (math.atan2(dy, dx) - angles[0]) % turn
        for shift in (-turn, 0.0, turn):  # runs that straddle the first ray's angle, either way
            lo = max(int(math.ceil((relative + shift - half) / spacing - 1e-9)), 0)
            hi = min(int(math.floor((relative + shift + half) / spacing + 1e-9)), count - 1)
            if hi >= lo:
                shapes[m], first[m], last[m] = s, lo, hi
                m += 1
    return shapes[:m], first[:m], last[:m]


def _cast_runs(ox: float, oy: float, cos_rays: np.ndarray, sin_rays: np.ndarray, shapes: np.ndarray,
               first: np.ndarray, last: np.ndarray, centres: np.ndarray, radii: np.ndarray, box_centres: np.ndarray,
               box_half: np.ndarray, box_cos: np.ndarray, box_sin: np.ndarray, best: np.ndarray) -> None:
    """Lowers `best[ray]` to the entry distance into shape `shapes[k]` of each ray `first[k]..last[k]`
    (compiled): the circle's quadratic, the box's slab test in its own frame. `tests/test_sensing.py` holds it
    to the numpy expressions it replaced, to the bit."""
    n_circles = len(radii)
    for k in range(len(shapes)):
        s = shapes[k]
        if s < n_circles:
            cx, cy = centres[s, 0] - ox, centres[s, 1] - oy
            radius_sq = radii[s] * radii[s]
            offset_sq = cx * cx + cy * cy
            for ray in range(first[k], last[k] + 1):
                along = cos_rays[ray] * cx + sin_rays[ray] * cy
                inside_sq = radius_sq - (offset_sq - along * along)
                if inside_sq >= 0:
                    t = along - math.sqrt(inside_sq)
                    if t >= 0 and t < best[ray]:
                        best[ray] = t
            continue
        b = s - n_circles
        c, sn = box_cos[b], box_sin[b]
        rx, ry = ox - box_centres[b, 0], oy - box_centres[b, 1]
        o = (c * rx + sn * ry, -sn * rx + c * ry)
        for ray in range(first[k], last[k] + 1):
            dx, dy = cos_rays[ray], sin_rays[ray]
            d = (c * dx + sn * dy, -sn * dx + c * dy)
            t_near, t_far = -math.inf, math.inf
            for axis in range(2):
                h, oa, da = box_half[b, axis], o[axis], d[axis]
                if abs(da) < 1e-15:  # parallel to this slab: inside it for good, or never
                    if abs(oa) > h:
                        t_near, t_far = math.inf, -math.inf
                    continue
                t1, t2 = (-h - oa) / da, (h - oa) / da
                t_near = max(t_near, min(t1, t2))
                t_far = min(t_far, max(t1, t2))
            if t_near <= t_far and t_near >= 0 and t_near < best[ray]:
                best[ray] = t_near


class _Kernels(NamedTuple):
    runs: Callable[..., tuple[np.ndarray, np.ndarray, np.ndarray]]
    cast: Callable[..., None]


@lru_cache(maxsize=1)
def _kernels() -> _Kernels:
    """`_runs` and `_cast_runs` compiled by numba (cached on disk beside this module), on first use: not at import."""
    return _Kernels(compiled(_runs), compiled(_cast_runs))


def load_kernels() -> None:
    """Compile (or load from the disk cache) now: a process's one-off cost, not a scan's."""
    PlanarRayCaster([Circle((1.0, 0.0), 0.2), Rectangle((0.0, 1.0), (0.2, 0.1), 0.3)]).ranges(
        np.zeros(2), np.linspace(-math.pi, math.pi, 8, endpoint=False), 5.0)
