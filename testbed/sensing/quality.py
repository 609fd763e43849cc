"""How good the obstacle estimate is, judged against the true obstacles after an episode.

Two figures that hold in clutter (walls of touching cylinders, boxes, anything with a shape):
- surface error: the distance from each estimated surface sample to the nearest true surface;
- coverage: the share of the true surface that the sensor could have seen (within its range of
  some pose of the trajectory, on the side facing that pose, on the outside of the union of all
  obstacles) that has an estimated sample within `COVERED_M`.
Occlusion is not modelled, so coverage is a lower bound of what a perfect estimator would get.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import numpy as np

from planners.compiled import compiled
from planners.geometry import Circle, GrownSet, GrownShape, Shape, signed_distance
from testbed.scenario.motion import shape_extent

SURFACE_SPACING_M = 0.05  # the true surface is sampled this finely
COVERED_M = 0.1  # a true surface sample is covered by an estimate sample this close
ON_SURFACE_M = 1e-6


def _surface_samples(shapes: Sequence[Shape], union: GrownSet) -> tuple[np.ndarray, np.ndarray]:
    """Points on the outer boundary of the obstacles' union, and the outward normal at each."""
    points, normals = [], []
    for shape in shapes:
        outline = _densify(shape.outline(SURFACE_SPACING_M), SURFACE_SPACING_M)
        h = 1e-5
        grad = np.column_stack([
            signed_distance(shape, outline + [h, 0.0]) - signed_distance(shape, outline - [h, 0.0]),
            signed_distance(shape, outline + [0.0, h]) - signed_distance(shape, outline - [0.0, h]),
        ])
        norm = np.linalg.norm(grad, axis=1, keepdims=True)
        points.append(outline)
        normals.append(grad / np.where(norm > 0, norm, 1.0))
    if not points:
        return np.zeros((0, 2)), np.zeros((0, 2))
    p, n = np.vstack(points), np.vstack(normals)
    outer = union.point_clearance(p) >= -ON_SURFACE_M  # not inside a neighbour
    return p[outer], n[outer]


def _densify(polygon: np.ndarray, spacing_m: float) -> np.ndarray:
    """The closed polygon's edges sampled at most `spacing_m` apart (each edge's start included)."""
    a = polygon
    b = np.roll(polygon, -1, axis=0)
    counts = np.maximum(1, np.ceil(np.linalg.norm(b - a, axis=1) / spacing_m).astype(int))
    edge = np.repeat(np.arange(len(a)), counts)
    step = (np.arange(counts.sum()) - np.repeat(np.cumsum(counts) - counts, counts)) / counts[edge]
    return a[edge] + (b[edge] - a[edge]) * step[:, None]


def estimate_quality(estimated_m: np.ndarray, shapes: Sequence[Shape], trajectory_xy: np.ndarray,
                     range_m: float) -> dict[str, float | None]:
    """`surface_error_mean_m`, `surface_error_p95_m` and `coverage` (None where there is nothing to judge)."""
    from scipy.spatial import cKDTree

    estimated_m = np.asarray(estimated_m, dtype=float).reshape(-1, 2)
    union = GrownSet([GrownShape(s, 0.0) for s in shapes])
    out: dict[str, float | None] = {"surface_error_mean_m": None, "surface_error_p95_m": None, "coverage": None}
    if len(estimated_m) and shapes:
        error = np.abs(union.point_clearance(estimated_m))
        out["surface_error_mean_m"] = float(np.mean(error))
        out["surface_error_p95_m"] = float(np.percentile(error, 95))
    surface, normals = _surface_samples(shapes, union)
    poses = np.asarray(trajectory_xy, dtype=float).reshape(-1, 2)
    if len(surface) == 0 or len(poses) == 0:
        return out
    visible = np.zeros(len(surface), dtype=bool)
    for lo in range(0, len(poses), 256):
        offset = poses[None, lo:lo + 256] - surface[:, None]  # (S, P, 2)
        near = np.einsum("spk,spk->sp", offset, offset) <= range_m * range_m
        facing = np.einsum("spk,sk->sp", offset, normals) > 0
        visible |= np.any(near & facing, axis=1)
    if not visible.any():
        return out
    if len(estimated_m) == 0:
        out["coverage"] = 0.0
        return out
    distance, _ = cKDTree(estimated_m).query(surface[visible], k=1, distance_upper_bound=COVERED_M)
    out["coverage"] = float(np.mean(distance <= COVERED_M))
    return out


# --- obstacles that move --------------------------------------------------------------------------

PHANTOM_M = 0.1  # an estimated surface sample farther than this from every true surface stands where nothing is
MATCH_M = 1.0  # a moving track this near a true mover's centre is taken for it
PHANTOM_EVERY = 20  # scans between two phantom counts (1 s at 20 Hz)


class TrackingQuality:
    """How well the tracks follow the true movers, scan by scan: the velocity error of the tracks taken for a
    mover, the delay from the first hit on a mover to a moving track on it, and the share of the estimated
    surface that stands where nothing is (a mover's smear; counted every PHANTOM_EVERY scans)."""

    def __init__(self, movers: Sequence[int], shapes: Sequence[Shape]) -> None:
        """`shapes`: every obstacle's, as the world gives it (a mover's radius is its own whatever its place)."""
        self.movers = list(movers)
        self._disc_radii = {i: shape.radius for i in self.movers if isinstance(shape := shapes[i], Circle)}
        self._rows = {i: k for k, i in enumerate(self.movers)}
        # For the phantom count: the discs that stand still, the movers' disc rows, and what else stands still.
        moving = set(self.movers)
        static_discs = [s for i, s in enumerate(shapes) if i not in moving and isinstance(s, Circle)]
        self._static_centres = np.array([s.centre for s in static_discs], dtype=float).reshape(-1, 2)
        self._static_radii = np.array([s.radius for s in static_discs], dtype=float)
        self._disc_rows = np.array([k for k, i in enumerate(self.movers) if i in self._disc_radii], dtype=np.int64)
        self._mover_disc_radii = np.array([self._disc_radii[self.movers[k]] for k in self._disc_rows], dtype=float)
        self._static_others = [s for i, s in enumerate(shapes) if i not in moving and not isinstance(s, Circle)]
        self._other_movers = [i for i in self.movers if i not in self._disc_radii]
        self._unhit = list(self.movers)  # not hit yet, in the movers' order
        self.first_hit_s: dict[int, float] = {}
        self.confirmed_s: dict[int, float] = {}
        self.velocity_errors: list[float] = []
        self.phantom_shares: list[float] = []
        self._scans = 0

    def observe(self, time_s: float, centres: np.ndarray, shapes: Callable[[], Sequence[Shape]],
                velocity_of: Callable[[int], tuple[float, float]], hits: np.ndarray, positions: np.ndarray,
                velocities: np.ndarray, surface: Callable[[], np.ndarray]) -> None:
        """`centres`: each mover's centre at time_s (M, 2); `shapes()`: every true obstacle at time_s (asked for
        only when a shape other than a disc is to be hit or the phantoms are counted); `velocity_of(i)`: mover
        i's (asked for only where a track is taken for it); `positions`, `velocities`: each moving track's (K, 2);
        `surface()`: the whole estimated surface (asked for only when counted)."""
        asked: list[Sequence[Shape]] = []

        def placed() -> Sequence[Shape]:  # asked of the caller at most once a scan
            if not asked:
                asked.append(shapes())
            return asked[0]

        if len(hits) and self._unhit:
            hit = self._hit_now(self._unhit, centres, placed, hits)
            for i in hit:
                self.first_hit_s[i] = time_s
            if hit:
                self._unhit = [i for i in self._unhit if i not in self.first_hit_s]
        centres = centres.reshape(-1, 2)
        if len(positions) and len(centres):
            positions = positions.reshape(-1, 2)
            # Per track the row of the nearest mover if within MATCH_M (else -1), per mover whether a track is.
            rows, near = _kernels().match(np.ascontiguousarray(positions, dtype=float),
                                          np.ascontiguousarray(centres, dtype=float), MATCH_M)
            if len(self.confirmed_s) < len(self.first_hit_s):  # a mover hit before, not tracked yet
                for k in np.flatnonzero(near).tolist():  # a moving track near it: it is tracked from now
                    i = self.movers[k]
                    if i in self.first_hit_s and i not in self.confirmed_s:
                        self.confirmed_s[i] = time_s
            matched = np.flatnonzero(rows >= 0)
            if len(matched):  # each track taken for a mover: its velocity's error against the mover's
                # |estimated - true| as np.linalg.norm gives it (sqrt of dx * dx + dy * dy), in plain floats.
                estimated = np.asarray(velocities, dtype=float).reshape(-1, 2)[matched].tolist()
                errors, movers = self.velocity_errors, self.movers
                for (vx, vy), j in zip(estimated, rows[matched].tolist()):
                    tx, ty = velocity_of(movers[j])
                    dx, dy = vx - tx, vy - ty  # (an int's difference with a float: the float's own)
                    errors.append(math.sqrt(dx * dx + dy * dy))
        if self._scans % PHANTOM_EVERY == 0:
            estimate = surface()
            if len(estimate):
                estimate = np.ascontiguousarray(estimate, dtype=float)
                # Each point farther than PHANTOM_M from every true boundary: the discs (those that stand still,
                # the movers' at their centres now) at once, any other shape on its own.
                far = _kernels().far_from_discs(estimate, self._static_centres, self._static_radii, PHANTOM_M)
                far &= _kernels().far_from_discs(estimate, np.ascontiguousarray(centres[self._disc_rows]),
                                                 self._mover_disc_radii, PHANTOM_M)
                others = self._static_others + ([placed()[i] for i in self._other_movers] if self._other_movers else [])
                for s in others:  # only the points still far and within its box grown by PHANTOM_M can change
                    (cx, cy), (ex, ey) = s.centre, shape_extent(s)  # (a point's distance is its own)
                    ex, ey = ex + PHANTOM_M + 1e-6, ey + PHANTOM_M + 1e-6
                    rows = np.flatnonzero(far & (np.abs(estimate[:, 0] - cx) <= ex)
                                          & (np.abs(estimate[:, 1] - cy) <= ey))
                    # (One row of several is measured as one of two: numpy's product of a single row takes another
                    # BLAS path, which can round the last bit otherwise.)
                    picked = rows if len(rows) != 1 or len(estimate) == 1 else np.repeat(rows, 2)
                    far[rows] = (np.abs(signed_distance(s, estimate[picked])) > PHANTOM_M)[:len(rows)]
                self.phantom_shares.append(float(np.mean(far)))
        self._scans += 1

    def _hit_now(self, movers: list[int], centres: np.ndarray, shapes: Callable[[], Sequence[Shape]],
                 hits: np.ndarray) -> list[int]:
        """The movers among `movers` that one of `hits` lies on (within PHANTOM_M of its boundary): the discs
        at once, each distance as `signed_distance` gives it; any other shape on its own."""
        discs = [i for i in movers if i in self._disc_radii]
        others = [i for i in movers if i not in self._disc_radii]
        placed = shapes() if others else ()
        hit = {i for i in others if np.any(np.abs(signed_distance(placed[i], hits)) < PHANTOM_M)}
        if discs:
            disc_centres = np.ascontiguousarray(centres[[self._rows[i] for i in discs]], dtype=float)
            radii = np.array([self._disc_radii[i] for i in discs], dtype=float)
            on = _kernels().discs_hit(np.ascontiguousarray(hits, dtype=float), disc_centres, radii, PHANTOM_M)
            hit |= {i for i, o in zip(discs, on.tolist()) if o}
        return [i for i in movers if i in hit]

    def figures(self) -> dict[str, float | int | None]:
        latencies = [self.confirmed_s[i] - self.first_hit_s[i] for i in self.confirmed_s]
        return {"mover_velocity_error_m_s": float(np.mean(self.velocity_errors)) if self.velocity_errors else None,
                "track_latency_s": float(np.mean(latencies)) if latencies else None,
                "movers_tracked": len(self.confirmed_s),
                "phantom_fraction": float(np.mean(self.phantom_shares)) if self.phantom_shares else None}


# --- compiled loops (numba, on first use; `tests/test_quality.py` holds them to the numpy they replaced) ----------


def _match(positions: np.ndarray, centres: np.ndarray, match_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Per track (row of `positions`) the index of its nearest centre (the first of equals) if that is nearer
    than `match_m`, else -1; per centre whether some track is nearer than `match_m`. Each distance as
    np.linalg.norm gives it."""
    rows = np.full(len(positions), -1, dtype=np.int64)
    near = np.zeros(len(centres), dtype=np.bool_)
    for k in range(len(positions)):
        closest, nearest = 0, np.inf
        for m in range(len(centres)):
            dx, dy = positions[k, 0] - centres[m, 0], positions[k, 1] - centres[m, 1]
            gap = np.sqrt(dx * dx + dy * dy)
            if m == 0 or gap < nearest:
                closest, nearest = m, gap
            if gap < match_m:
                near[m] = True
        if nearest < match_m:
            rows[k] = closest
    return rows, near


def _discs_hit(hits: np.ndarray, centres: np.ndarray, radii: np.ndarray, tolerance_m: float) -> np.ndarray:
    """Per disc, whether one of `hits` lies within `tolerance_m` of its boundary (as `signed_distance` gives it)."""
    out = np.zeros(len(radii), dtype=np.bool_)
    for d in range(len(radii)):
        for h in range(len(hits)):
            dx, dy = hits[h, 0] - centres[d, 0], hits[h, 1] - centres[d, 1]
            if abs(np.sqrt(dx * dx + dy * dy) - radii[d]) < tolerance_m:
                out[d] = True
                break
    return out


def _far_from_discs(points: np.ndarray, centres: np.ndarray, radii: np.ndarray, tolerance_m: float) -> np.ndarray:
    """Per point, whether it is farther than `tolerance_m` from every disc's boundary (as `signed_distance`)."""
    out = np.ones(len(points), dtype=np.bool_)
    for p in range(len(points)):
        for d in range(len(radii)):
            dx, dy = points[p, 0] - centres[d, 0], points[p, 1] - centres[d, 1]
            if not abs(np.sqrt(dx * dx + dy * dy) - radii[d]) > tolerance_m:
                out[p] = False
                break
    return out


@dataclass(frozen=True)
class _Kernels:
    match: Callable[..., Any]
    discs_hit: Callable[..., Any]
    far_from_discs: Callable[..., Any]


@lru_cache(maxsize=1)
def _kernels() -> _Kernels:
    """The loops above compiled by numba (cached on disk beside this module), on first use: not at import."""
    return _Kernels(compiled(_match), compiled(_discs_hit), compiled(_far_from_discs))


def load_kernels() -> None:
    """Compile the loops, or load them compiled from the disk cache, now rather than at the first scan."""
    points, radii = np.zeros((1, 2)), np.ones(1)
    _kernels().match(points, points, MATCH_M)
    _kernels().discs_hit(points, points, radii, PHANTOM_M)
    _kernels().far_from_discs(points, points, radii, PHANTOM_M)
