"""How good the obstacle estimate is, judged against the true obstacles after an episode.

Two figures that hold in clutter (walls of touching cylinders, boxes, anything with a shape):
- surface error: the distance from each estimated surface sample to the nearest true surface;
- coverage: the share of the true surface that the sensor could have seen (within its range of
  some pose of the trajectory, on the side facing that pose, on the outside of the union of all
  obstacles) that has an estimated sample within `COVERED_M`.
Occlusion is not modelled, so coverage is a lower bound of what a perfect estimator would get.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from planners.geometry import GrownSet, GrownShape, Shape, signed_distance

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
