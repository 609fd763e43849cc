"""Unicycle arcs: the rollout of a command, the sensed points an arc can meet, the base's rim-speed limit
and the poses of a turn in place, one each for the safety layer and the dynamic window.

Shared by the safety layer and the dynamic window: both ask "if the robot kept this (v, w)
for a while, how close would its footprint come to what the lidar has seen?" (the footprint's
clearance at the arc's poses: planners.geometry.footprint_clearance). Arcs are in closed form
(constant v and w), so there is no integration error to tune.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from functools import lru_cache
from typing import overload

import numpy as np

from planners.base import RobotLimits
from planners.compiled import compiled


def rollout(pose: tuple[float, float, float], linear_m_s: np.ndarray, angular_rad_s: np.ndarray,
            times_s: np.ndarray) -> np.ndarray:
    """Poses (K, T, 3) reached after `times_s` (T,) under each of K constant commands."""
    x, y, yaw = pose
    v = np.asarray(linear_m_s, dtype=float).reshape(-1)
    w = np.asarray(angular_rad_s, dtype=float).reshape(-1)
    if v.shape != w.shape:
        v, w = np.broadcast_arrays(v, w)
    return _kernels().rollout(float(x), float(y), float(yaw), np.ascontiguousarray(v), np.ascontiguousarray(w),
                              np.ascontiguousarray(np.asarray(times_s, dtype=float).reshape(-1)))


def _rollout_arcs(x: float, y: float, yaw: float, v: np.ndarray, w: np.ndarray, t: np.ndarray) -> np.ndarray:
    """`rollout` command by command and time by time (compiled): on a circle of radius v/w, a straight line
    where w is (nearly) zero; the floats of the numpy expression it replaced (`tests/test_safety.py` checks)."""
    out = np.empty((len(v), len(t), 3))
    cos_yaw, sin_yaw = math.cos(yaw), math.sin(yaw)
    for k in range(len(v)):
        for j in range(len(t)):
            heading = yaw + w[k] * t[j]
            if abs(w[k]) < 1e-9:
                dx, dy = v[k] * t[j] * cos_yaw, v[k] * t[j] * sin_yaw
            else:
                dx = v[k] / w[k] * (math.sin(heading) - sin_yaw)
                dy = -v[k] / w[k] * (math.cos(heading) - cos_yaw)
            out[k, j, 0], out[k, j, 1], out[k, j, 2] = x + dx, y + dy, heading
    return out


def _within(points: np.ndarray, x: float, y: float, reach2: float) -> np.ndarray:
    """`near_points` point by point (compiled): those whose squared offset from (x, y), summed as the numpy
    expression it replaced sums it, is at most `reach2`; in their order."""
    keep = np.empty(len(points), dtype=np.bool_)
    count = 0
    for i in range(len(points)):
        ox, oy = points[i, 0] - x, points[i, 1] - y
        keep[i] = ox * ox + oy * oy <= reach2
        count += keep[i]
    out = np.empty((count, 2))
    j = 0
    for i in range(len(points)):
        if keep[i]:
            out[j, 0], out[j, 1] = points[i, 0], points[i, 1]
            j += 1
    return out


def depth_inside(poses: np.ndarray, count: int, bounds: tuple[float, float, float, float],
                 radius_m: float) -> np.ndarray:
    """The least depth (K,) of a disc of `radius_m` inside the bounds (xmin, ymin, xmax, ymax) over the first
    `count` of each arc's poses (K, T, 3): negative where the disc comes out of them."""
    xmin, ymin, xmax, ymax = (float(b) for b in bounds)
    return _kernels().depth(np.ascontiguousarray(poses, dtype=float), int(count), xmin, ymin, xmax, ymax,
                            float(radius_m))


def _depth(poses: np.ndarray, count: int, xmin: float, ymin: float, xmax: float, ymax: float,
           r: float) -> np.ndarray:
    """`depth_inside` pose by pose (compiled): each the least of its four sides' depths, each as
    `x - xmin - r` or `xmax - r - x` sums it."""
    out = np.empty(poses.shape[0])
    for k in range(poses.shape[0]):
        least = math.inf
        for j in range(min(count, poses.shape[1])):
            x, y = poses[k, j, 0], poses[k, j, 1]
            depth = min(min(x - xmin - r, xmax - r - x), min(y - ymin - r, ymax - r - y))
            if depth < least:
                least = depth
        out[k] = least
    return out


@dataclass(frozen=True)
class _Kernels:
    rollout: Callable[..., np.ndarray]
    within: Callable[..., np.ndarray]
    depth: Callable[..., np.ndarray]


@lru_cache(maxsize=1)
def _kernels() -> _Kernels:
    """The loops above compiled by numba (cached on disk beside this module), on first use: not at import."""
    return _Kernels(compiled(_rollout_arcs), compiled(_within), compiled(_depth))


def load_kernels() -> None:
    """Compile the rollout's, the near points' and the depth inside the bounds' loops, or load them compiled from
    the disk cache, now rather than at the first step."""
    rollout((0.0, 0.0, 0.0), np.array([1.0, 1.0]), np.array([0.0, 1.0]), np.linspace(0.0, 1.0, 3))
    near_points(np.zeros((2, 2)), np.zeros(2), 1.0)
    depth_inside(np.zeros((1, 2, 3)), 1, (-1.0, -1.0, 1.0, 1.0), 0.1)


def near_points(points: np.ndarray, centre: np.ndarray, radius_m: float) -> np.ndarray:
    """The points within `radius_m` of `centre`: what an arc of that reach can meet."""
    points = np.ascontiguousarray(np.asarray(points, dtype=float).reshape(-1, 2))
    return _kernels().within(points, float(centre[0]), float(centre[1]), float(radius_m * radius_m))


@overload
def rim_limited(linear_m_s: float, angular_rad_s: float, limits: RobotLimits) -> float: ...
@overload
def rim_limited(linear_m_s: np.ndarray, angular_rad_s: np.ndarray, limits: RobotLimits) -> np.ndarray: ...


def rim_limited(linear_m_s, angular_rad_s, limits):
    """The linear speed the base will actually give with this turn rate (a wheel's rim speed is capped to the
    top speed): for one command, or elementwise for arrays of them."""
    if limits.track_width_m <= 0:
        return linear_m_s
    if isinstance(linear_m_s, float) and isinstance(angular_rad_s, float):  # numpy's steps on plain floats: faster
        room = limits.max_speed_m_s - abs(angular_rad_s) * limits.track_width_m / 2
        room = 0.0 if 0.0 > room else room  # np.maximum's
        return float(min(max(linear_m_s, -room), room))  # np.clip's on floats, signed zeros too (tests/test_safety)
    room = np.maximum(0.0, limits.max_speed_m_s - np.abs(angular_rad_s) * limits.track_width_m / 2)
    limited = np.clip(linear_m_s, -room, room)
    return float(limited) if np.ndim(limited) == 0 else limited


def turn_in_place_poses(pose: tuple[float, float, float], sense: float, sweep_rad: float, count: int) -> np.ndarray:
    """(count - 1, 3): the base turning in place from `pose` through `sweep_rad` the way `sense` (+1 left, -1
    right) says, at `count` evenly spaced headings, the start left out (it is where the robot stands)."""
    angles = pose[2] + sense * np.linspace(0.0, sweep_rad, count)[1:]
    return np.column_stack([np.full(len(angles), pose[0]), np.full(len(angles), pose[1]), angles])
