"""Where the estimate's movers will be: the clearance of a robot's future poses to movers carried on by their
velocities (constant, over a short horizon), each mover a disc and the robot its circumscribed disc."""

from __future__ import annotations

import numpy as np

from planners.base import Movers


def predicted_gaps(poses: np.ndarray, times_s: np.ndarray, movers: Movers, footprint_radius_m: float) -> np.ndarray:
    """Clearance (K, T) between the robot at poses (K, T, 3), reached at times_s (T,) from now, and the nearest
    mover where its velocity takes it by then; inf with no movers."""
    poses = np.asarray(poses, dtype=float)
    if not len(movers.disc_radii_m):
        return np.full(poses.shape[:-1], np.inf)
    centres = movers.disc_centres_m[None, :, :] + np.asarray(times_s, dtype=float)[:, None, None] \
        * movers.disc_velocities_m_s[None, :, :]  # (T, D, 2)
    offset = poses[..., None, :2] - centres[None]  # (K, T, D, 2)
    distance = np.sqrt(np.einsum("ktdi,ktdi->ktd", offset, offset))
    return (distance - movers.disc_radii_m - footprint_radius_m).min(axis=-1)


def on_movers(points_m: np.ndarray, movers: Movers | None, slack_m: float) -> np.ndarray:
    """Which of the points (N, 2) lie on a mover: within its disc's radius plus `slack_m` of its centre."""
    points = np.asarray(points_m, dtype=float).reshape(-1, 2)
    if movers is None or not len(movers.disc_radii_m) or not len(points):
        return np.zeros(len(points), dtype=bool)
    offset = points[:, None, :] - movers.disc_centres_m[None, :, :]
    reach = movers.disc_radii_m + slack_m
    return np.any(np.einsum("ndi,ndi->nd", offset, offset) < reach * reach, axis=1)
