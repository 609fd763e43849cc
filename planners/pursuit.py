"""Regulated pure pursuit (after Nav2's controller): follow a given path with a unicycle."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from planners.base import Command, Observation, RobotLimits


@dataclass(frozen=True)
class PursuitParams:
    lookahead_time_s: float = 1.0  # lookahead distance = speed x this, clamped to the two below (Nav2's rule)
    min_lookahead_m: float = 0.4
    max_lookahead_m: float = 1.2
    regulated_radius_m: float = 1.5  # on tighter curvature the speed drops in proportion (Nav2's regulation)
    approach_m: float = 1.0  # within this of the path's end the speed ramps down
    rotate_to_heading_rad: float = 1.0  # a lookahead point further off the heading than this: turn in place
    min_speed_fraction: float = 0.15
    direction_lookahead_m: float = 0.2  # the particle's direction: this far ahead along the path (one step)


def densify(path: np.ndarray, spacing_m: float = 0.05) -> np.ndarray:
    """Points along the polyline at most `spacing_m` apart (its vertices kept)."""
    out = [path[0]]
    for a, b in zip(path[:-1], path[1:]):
        n = max(1, int(math.ceil(np.linalg.norm(b - a) / spacing_m)))
        out.extend(a + (b - a) * (k / n) for k in range(1, n + 1))
    return np.array(out)


class PathFollower:
    """Tracks progress along the path; each call gives the command towards the lookahead point."""

    def __init__(self, path: np.ndarray, limits: RobotLimits, params: PursuitParams = PursuitParams()) -> None:
        if len(path) < 2:
            raise ValueError("a path needs at least two points")
        self.path = densify(np.asarray(path, dtype=float))
        self.arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(self.path, axis=0), axis=1))])
        self.limits = limits
        self.params = params
        self.index = 0  # nearest path point so far: progress only goes forward

    def _advance(self, position: np.ndarray) -> None:
        window = slice(self.index, min(len(self.path), self.index + 200))
        d = np.linalg.norm(self.path[window] - position, axis=1)
        self.index += int(np.argmin(d))

    def cross_track_error_m(self, position: np.ndarray) -> float:
        """Distance from `position` to the path polyline."""
        a, b = self.path[:-1], self.path[1:]
        ab = b - a
        t = np.clip(np.einsum("ij,ij->i", position - a, ab) / np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-12), 0, 1)
        return float(np.min(np.linalg.norm(a + t[:, None] * ab - position, axis=1)))

    def _point_ahead(self, distance_m: float) -> np.ndarray:
        k = int(np.searchsorted(self.arc, self.arc[self.index] + distance_m))
        return self.path[min(k, len(self.path) - 1)]

    def lookahead_point(self, position: np.ndarray, speed_m_s: float) -> np.ndarray:
        p = self.params
        self._advance(position)
        return self._point_ahead(float(np.clip(speed_m_s * p.lookahead_time_s, p.min_lookahead_m, p.max_lookahead_m)))

    def act(self, obs: Observation, speed_m_s: float) -> Command:
        p = self.params
        position = obs.position_m
        point = self.lookahead_point(position, speed_m_s)
        offset = point - position
        c, s = math.cos(obs.yaw_rad), math.sin(obs.yaw_rad)
        dx, dy = c * offset[0] + s * offset[1], -s * offset[0] + c * offset[1]  # in the robot's frame
        norm = math.hypot(dx, dy)
        near = self._point_ahead(p.direction_lookahead_m) - position  # the particle keeps to the path itself
        near_norm = float(np.linalg.norm(near))
        direction = near / near_norm if near_norm > 1e-9 else np.zeros(2)
        bearing = math.atan2(dy, dx)
        w_max = self.limits.max_yaw_rate_rad_s
        if abs(bearing) > p.rotate_to_heading_rad:
            return Command(direction, 0.0, math.copysign(w_max, bearing), {"lookahead": point})
        curvature = 2.0 * dy / max(norm * norm, 1e-9)
        v = self.limits.max_speed_m_s
        if abs(curvature) > 1.0 / p.regulated_radius_m:
            v *= 1.0 / (p.regulated_radius_m * abs(curvature))
        remaining = float(self.arc[-1] - self.arc[self.index]) + float(np.linalg.norm(self.path[-1] - position)) * (
            self.index >= len(self.path) - 1)
        if remaining < p.approach_m:
            v *= max(remaining / p.approach_m, p.min_speed_fraction)
        v = max(v, p.min_speed_fraction * self.limits.max_speed_m_s)
        w = v * curvature
        if abs(w) > w_max:
            w = math.copysign(w_max, w)
            v = abs(w / curvature)
        return Command(direction, v, w, {"lookahead": point})
