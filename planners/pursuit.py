"""Regulated pure pursuit (after Nav2's controller): follow a given path with a unicycle.

Given the obstacles, the follower also keeps to the path where it is tight: the clearance of
the robot's footprint (the rectangle, headed along the path) is measured once at every point
of the densified path; the lookahead then shrinks until the chord to the lookahead point
keeps within a fraction of that clearance of the path (pure pursuit cuts at most to the
chord), the speed is held to lookahead / lookahead time, and a backward pass lets the robot
brake in time for every tight place ahead. In the open it runs as plain regulated pursuit.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from functools import partial
from typing import Any

import numpy as np

from planners.base import Command, Observation, Planner, RobotLimits, Task
from planners.geometry import GrownSet, GrownShape, Shape, footprint_clearance, nearest_point_index, polyline_distance


@dataclass(frozen=True)
class PursuitParams:
    lookahead_time_s: float = 1.0  # lookahead distance = speed x this, clamped to the two below (Nav2's rule)
    min_lookahead_m: float = 0.4
    max_lookahead_m: float = 1.2
    regulated_radius_m: float = 1.5  # on tighter curvature the speed drops in proportion (Nav2's regulation)
    approach_m: float = 1.0  # within this of the path's end the speed ramps down
    rotate_to_heading_rad: float = 1.0  # a lookahead point further off the heading than this: turn in place
    start_align_rad: float = 0.15  # at the start, turn in place until the lookahead point is within this
    min_speed_fraction: float = 0.15
    direction_lookahead_m: float = 0.2  # the particle's direction: this far ahead along the path (one step)
    # With obstacles given: the chord to the lookahead point strays from the path by at most this fraction of
    # the footprint's clearance (less `safety_m`); the rest is left for the lag of the base.
    cut_fraction: float = 0.5
    safety_m: float = 0.01
    allowance_ahead_m: float = 2.0  # the clearance that bounds the allowance: this far ahead of a point ...
    allowance_behind_m: float = 0.3  # ... and this far behind it
    tight_min_lookahead_m: float = 0.15  # the shortest lookahead in tight places
    tight_speed_m_s: float = 0.25  # the slowest speed in tight places (the base still turns cleanly)
    full_speed_allowance_m: float = 0.3  # below this allowance the speed drops in proportion (lag grows with speed)
    # Commands keep v x w within this fraction of the robot's max_lateral_accel_m_s2 (beyond it a skid-steer
    # base slides instead of turning), and so does the speed profile on the path's own curvature.
    lateral_accel_fraction: float = 0.67
    curvature_window_m: float = 0.5  # the path's curvature: its heading change over this length
    brake_fraction: float = 0.5  # braking for a tight place ahead: this fraction of the robot's max_accel_m_s2


def densify(path: np.ndarray, spacing_m: float = 0.05) -> np.ndarray:
    """Points along the polyline at most `spacing_m` apart (its vertices kept)."""
    out = [path[0]]
    for a, b in zip(path[:-1], path[1:]):
        n = max(1, int(math.ceil(np.linalg.norm(b - a) / spacing_m)))
        out.extend(a + (b - a) * (k / n) for k in range(1, n + 1))
    return np.array(out)


def path_headings(path: np.ndarray) -> np.ndarray:
    """At each point, the heading of the segment that leaves it (the last point: of the one that arrives)."""
    d = np.diff(path, axis=0)
    heading = np.arctan2(d[:, 1], d[:, 0])
    return np.append(heading, heading[-1]) if len(heading) else np.zeros(len(path))


class PathFollower:
    """Tracks progress along the path; each call gives the command towards the lookahead point.

    With `obstacles` (shapes), or `surface_points` (a sensed map's), it slows and shortens its lookahead where
    the footprint's clearance along the path is small.
    """

    def __init__(self, path: np.ndarray, limits: RobotLimits, params: PursuitParams = PursuitParams(),
                 obstacles: Sequence[Shape] | None = None, surface_points: np.ndarray | None = None,
                 under_way: bool = False) -> None:
        if len(path) < 2:
            raise ValueError("a path needs at least two points")
        self.path = densify(np.asarray(path, dtype=float))
        self.arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(self.path, axis=0), axis=1))])
        self._arc_m = self.arc.tolist()  # plain floats: a bisection without numpy's per-call cost
        self.limits = limits
        self.params = params
        self.index = 0  # nearest path point so far: progress only goes forward
        self.max_error_m = 0.0  # the largest cross-track error seen at a call of act()
        # Set once the robot first faces its lookahead point (the start turn is done); a path planned again while
        # the robot drives (`under_way`) has no start turn: the follower's other rules still turn it where needed.
        self._aligned = under_way
        self.clearance_m: np.ndarray | None = None
        self.lookahead_cap_m = np.full(len(self.path), params.max_lookahead_m)
        self.allowance_m = np.full(len(self.path), np.inf)  # how far the robot may stray near each point
        self.speed_cap_m_s = np.full(len(self.path), limits.max_speed_m_s)
        clearance: Callable[[np.ndarray], np.ndarray] | None = None
        if obstacles:
            clearance = partial(GrownSet([GrownShape(s, 0.0) for s in obstacles]).footprint_clearance,
                                footprint=limits)
        elif surface_points is not None and len(surface_points):
            points = np.asarray(surface_points, dtype=float)
            clearance = partial(_clearance_to_points, points=points, limits=limits)
        if clearance is not None:
            headings = path_headings(self.path)
            self.clearance_m = clearance(np.column_stack([self.path, headings]))
            # At a vertex the robot holds both headings (it turns there): the smaller clearance counts.
            self.clearance_m[1:] = np.minimum(self.clearance_m[1:],
                                              clearance(np.column_stack([self.path[1:], headings[:-1]])))
            self._tight_profile()

    def _tight_profile(self) -> None:
        """Per path point: how far the robot may stray there, the longest lookahead whose chord keeps within
        that, and the speed for both."""
        assert self.clearance_m is not None
        p = self.params
        lengths = np.arange(p.max_lookahead_m, p.tight_min_lookahead_m - 1e-9, -0.05)
        n = len(self.path)
        # An error made here lasts a lookahead or two downstream: the allowance is the least clearance about it.
        lo = np.searchsorted(self.arc, self.arc - p.allowance_behind_m)
        hi = np.searchsorted(self.arc, self.arc + p.allowance_ahead_m, side="right")
        least = np.array([self.clearance_m[a:b].min() for a, b in zip(lo, hi)])
        self.allowance_m = np.maximum(p.cut_fraction * (least - p.safety_m), 0.0)
        for i in range(n):
            for length in lengths:
                k = min(int(np.searchsorted(self.arc, self.arc[i] + length)), n - 1)
                if k - i < 2 or _chord_deviation(self.path[i:k + 1]) <= self.allowance_m[i]:
                    self.lookahead_cap_m[i] = length
                    break
            else:
                self.lookahead_cap_m[i] = p.tight_min_lookahead_m
        top = self.limits.max_speed_m_s
        floor = min(p.tight_speed_m_s, top)
        cap = np.clip(self.lookahead_cap_m / p.lookahead_time_s, floor, top)
        cap[self.lookahead_cap_m >= p.max_lookahead_m - 1e-9] = top  # nothing tight within the longest lookahead
        cap = np.minimum(cap, np.maximum(top * np.clip(self.allowance_m / p.full_speed_allowance_m, 0, 1), floor))
        curvature = _path_curvature(self.path, self.arc, p.curvature_window_m)
        lateral = p.lateral_accel_fraction * self.limits.max_lateral_accel_m_s2
        cap = np.minimum(cap, np.maximum(np.sqrt(lateral / np.maximum(curvature, 1e-9)), floor))
        brake = max(p.brake_fraction * self.limits.max_accel_m_s2, 1e-3)
        for i in range(n - 2, -1, -1):  # brake in time: v^2 <= v_next^2 + 2 a ds
            cap[i] = min(cap[i], math.sqrt(cap[i + 1] ** 2 + 2 * brake * (self.arc[i + 1] - self.arc[i])))
        self.speed_cap_m_s = cap

    def _advance(self, position: np.ndarray) -> None:
        self.index += nearest_point_index(self.path[self.index:self.index + 200], position)[0]

    def cross_track_error_m(self, position: np.ndarray) -> float:
        """Distance from `position` to the path polyline."""
        return polyline_distance(self.path, position)

    def _local_error_m(self, position: np.ndarray) -> float:
        """Distance to the path near the current progress (what the follower is answerable for)."""
        lo, hi = max(0, self.index - 20), min(len(self.path), self.index + 40)
        return polyline_distance(self.path[lo:hi], position) if hi - lo >= 2 else float(
            np.linalg.norm(self.path[-1] - position))

    def _point_ahead(self, distance_m: float) -> np.ndarray:
        k = bisect.bisect_left(self._arc_m, self._arc_m[self.index] + distance_m)  # np.searchsorted's
        return self.path[min(k, len(self.path) - 1)]

    def lookahead_point(self, position: np.ndarray, speed_m_s: float) -> np.ndarray:
        p = self.params
        self._advance(position)
        distance = float(min(max(speed_m_s * p.lookahead_time_s, p.min_lookahead_m), p.max_lookahead_m))  # np.clip's
        return self._point_ahead(min(distance, float(self.lookahead_cap_m[self.index])))

    def act(self, obs: Observation, speed_m_s: float, rotate: bool = True) -> Command:
        """The command towards the lookahead point. With `rotate=False` the arc to it even where the path's
        allowance would have the robot turn in place first (not where the point lies behind: beyond
        `rotate_to_heading_rad`): what to drive where the footprint has no room to turn."""
        p = self.params
        position = obs.position_m
        point = self.lookahead_point(position, speed_m_s)
        self.max_error_m = max(self.max_error_m, self._local_error_m(position))
        offset = point - position
        c, s = math.cos(obs.yaw_rad), math.sin(obs.yaw_rad)
        dx, dy = c * offset[0] + s * offset[1], -s * offset[0] + c * offset[1]  # in the robot's frame
        norm = math.hypot(dx, dy)
        near = self._point_ahead(p.direction_lookahead_m) - position  # the particle keeps to the path itself
        near_norm = float(np.linalg.norm(near))
        direction = near / near_norm if near_norm > 1e-9 else np.zeros(2)
        bearing = math.atan2(dy, dx)
        w_max = self.limits.max_yaw_rate_rad_s
        # Turn in place where driving on would swing the robot off the path by more than it may stray there
        # (pure pursuit's arc to the lookahead point bulges by norm/2 tan(bearing/2); the base, turning at
        # about half the command while it speeds up, twice that).
        bulge = norm * math.tan(min(abs(bearing), 1.5) / 2)
        self._aligned = self._aligned or abs(bearing) <= p.start_align_rad
        if abs(bearing) > p.rotate_to_heading_rad or (rotate and (bulge > float(self.allowance_m[self.index])
                                                                  or not self._aligned)):
            return Command(direction, 0.0, math.copysign(w_max, bearing), {"lookahead": point})
        curvature = 2.0 * dy / max(norm * norm, 1e-9)
        v = min(self.limits.max_speed_m_s, float(self.speed_cap_m_s[self.index]))
        if abs(curvature) > 1.0 / p.regulated_radius_m:
            v *= 1.0 / (p.regulated_radius_m * abs(curvature))
        at_end = self.index >= len(self.path) - 1
        remaining = float(self.arc[-1] - self.arc[self.index]) + (
            float(np.linalg.norm(self.path[-1] - position)) if at_end else 0.0)
        if remaining < p.approach_m:
            v *= max(remaining / p.approach_m, p.min_speed_fraction)
        v = max(v, min(p.min_speed_fraction * self.limits.max_speed_m_s, float(self.speed_cap_m_s[self.index])))
        lateral = p.lateral_accel_fraction * self.limits.max_lateral_accel_m_s2
        if v * v * abs(curvature) > lateral:  # the base would slide rather than turn
            v = math.sqrt(lateral / abs(curvature))
        half_track = self.limits.track_width_m / 2
        if v * (1.0 + abs(curvature) * half_track) > self.limits.max_speed_m_s:  # keep the wheels within their limit
            v = self.limits.max_speed_m_s / (1.0 + abs(curvature) * half_track)
        w = v * curvature
        if abs(w) > w_max:
            w = math.copysign(w_max, w)
            v = abs(w / curvature)
        return Command(direction, v, w, {"lookahead": point})


def _clearance_to_points(poses: np.ndarray, points: np.ndarray, limits: RobotLimits) -> np.ndarray:
    """The footprint's clearance at each pose to the points near the path (those farther cannot be nearest)."""
    lo, hi = poses[:, :2].min(axis=0) - 2.0, poses[:, :2].max(axis=0) + 2.0
    near = points[np.all((points >= lo) & (points <= hi), axis=1)]
    return footprint_clearance(poses, near, limits)


def _chord_deviation(points: np.ndarray) -> float:
    """The farthest any of `points` lies from the segment joining the first and the last."""
    a, b = points[0], points[-1]
    ab = b - a
    denom = float(ab @ ab)
    if denom < 1e-18:
        return float(np.max(np.linalg.norm(points - a, axis=1)))
    t = np.clip((points - a) @ ab / denom, 0.0, 1.0)
    return float(np.max(np.linalg.norm(a + t[:, None] * ab - points, axis=1)))


def _path_curvature(path: np.ndarray, arc: np.ndarray, window_m: float) -> np.ndarray:
    """At each point, |heading change| / length over the window of `window_m` centred on it."""
    heading = np.unwrap(path_headings(path))
    lo = np.searchsorted(arc, arc - window_m / 2)
    hi = np.minimum(np.searchsorted(arc, arc + window_m / 2), len(path) - 1)
    span = np.maximum(arc[hi] - arc[lo], 1e-9)
    return np.abs(heading[hi] - heading[lo]) / np.maximum(span, window_m / 2)


class PathFollowing(Planner):
    """A planner that plans one path in `reset` (its subclass's work) and then only follows it."""

    def __init__(self, params: Any) -> None:
        super().__init__(params)
        self.path: np.ndarray | None = None
        self.follower: PathFollower | None = None
        self._stats: dict[str, Any] = {}
        self._speed_m_s = 0.0  # last commanded speed: sets the lookahead distance

    def reset(self, task: Task) -> None:
        super().reset(task)
        self.path, self.follower, self._stats = None, None, {}

    def follow(self, path: np.ndarray, task: Task, lookahead_time_s: float) -> None:
        """Start following `path`; the path's footprint clearance goes into the stats."""
        pursuit = replace(PursuitParams(), lookahead_time_s=lookahead_time_s)
        self.follower = PathFollower(path, task.robot, pursuit, obstacles=task.known_obstacles)
        self.path = path
        self._speed_m_s = task.robot.max_speed_m_s
        if self.follower.clearance_m is not None:
            self._stats["path_min_clearance_m"] = float(np.min(self.follower.clearance_m))

    def act(self, obs: Observation) -> Command:
        assert self.follower is not None, "reset() first"
        command = self.follower.act(obs, self._speed_m_s)
        self._speed_m_s = command.linear_m_s
        return command

    def stats(self) -> dict[str, Any]:
        out = dict(self._stats)
        if self.follower is not None:
            out["max_cross_track_m"] = self.follower.max_error_m
        return out

    def overlay(self) -> dict[str, np.ndarray]:
        return {"global_path": self.path} if self.path is not None else {}
