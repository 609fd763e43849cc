"""Where the estimate's movers will be: the clearance of a robot's future poses to movers carried on by their
velocities (constant, over a short horizon), each mover a disc and the robot its circumscribed disc."""

from __future__ import annotations

import math
from collections.abc import Callable
from functools import lru_cache

import numpy as np

from planners.base import Movers
from planners.compiled import compiled


def predicted_gaps(poses: np.ndarray, times_s: np.ndarray, movers: Movers, footprint_radius_m: float) -> np.ndarray:
    """Clearance (K, T) between the robot at poses (K, T, 3), reached at times_s (T,) from now, and the nearest
    mover where its velocity takes it by then; inf with no movers."""
    poses = np.asarray(poses, dtype=float)
    if not len(movers.disc_radii_m):
        return np.full(poses.shape[:-1], np.inf)
    times = np.ascontiguousarray(times_s, dtype=float)
    flat = np.ascontiguousarray(poses.reshape(-1, times.shape[0], poses.shape[-1]))
    gaps = _gaps_kernel()(flat, times, np.ascontiguousarray(movers.disc_centres_m, dtype=float),
                          np.ascontiguousarray(movers.disc_velocities_m_s, dtype=float),
                          np.ascontiguousarray(movers.disc_radii_m, dtype=float), float(footprint_radius_m))
    if poses.ndim >= 3:
        return gaps.reshape(poses.shape[:-1])
    return gaps.reshape(np.broadcast_shapes(poses.shape[:-1] + (1,), (1, len(times), 1))[:-1])  # numpy's shape


def _nearest_gaps(poses: np.ndarray, times: np.ndarray, centres: np.ndarray, velocities: np.ndarray,
                  radii: np.ndarray, footprint_radius_m: float) -> np.ndarray:
    """`predicted_gaps` pose by pose and disc by disc (compiled) for poses (K, T, 3), without the (K, T, D, 2)
    offsets: the numpy expression's floats (`tests/test_predict.py` checks). Each disc's place at a time is
    worked out once for all K poses; a disc whose squared distance shows it farther than the least gap so far
    (by 1e-9 m, far more than the rounding) is passed over without its square root: it could not be the least."""
    out = np.empty(poses.shape[:2])
    xs, ys = np.empty(len(radii)), np.empty(len(radii))
    for j in range(poses.shape[1]):
        t = times[j]
        for d in range(len(radii)):
            xs[d], ys[d] = centres[d, 0] + t * velocities[d, 0], centres[d, 1] + t * velocities[d, 1]
        for k in range(poses.shape[0]):
            x, y = poses[k, j, 0], poses[k, j, 1]
            least = math.inf
            for d in range(len(radii)):
                ox, oy = x - xs[d], y - ys[d]
                squared = ox * ox + oy * oy
                bound = least + radii[d] + footprint_radius_m + 1e-9
                if bound > 0.0 and squared > bound * bound:
                    continue
                gap = math.sqrt(squared) - radii[d] - footprint_radius_m
                if gap < least:
                    least = gap
            out[k, j] = least
    return out


@lru_cache(maxsize=1)
def _gaps_kernel() -> Callable[..., np.ndarray]:
    """`_nearest_gaps` compiled by numba (cached on disk beside this module), on first use: not at import."""
    return compiled(_nearest_gaps)


def load_kernels() -> None:
    """Compile the gaps' loop, or load it compiled from the disk cache, now rather than at the first step."""
    _gaps_kernel()(np.zeros((1, 1, 3)), np.zeros(1), np.zeros((1, 2)), np.zeros((1, 2)), np.ones(1), 0.1)


def on_movers(points_m: np.ndarray, movers: Movers | None, slack_m: float) -> np.ndarray:
    """Which of the points (N, 2) lie on a mover: within its disc's radius plus `slack_m` of its centre."""
    points = np.asarray(points_m, dtype=float).reshape(-1, 2)
    if movers is None or not len(movers.disc_radii_m) or not len(points):
        return np.zeros(len(points), dtype=bool)
    offset = points[:, None, :] - movers.disc_centres_m[None, :, :]
    reach = movers.disc_radii_m + slack_m
    return np.any(np.einsum("ndi,ndi->nd", offset, offset) < reach * reach, axis=1)
