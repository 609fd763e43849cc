"""Two models of the same task behind one small step interface (after Gymnasium).

`PhysicsEnv`: the wheeled robot in PyBullet, sensing with its lidar; the planner sees the
online obstacle estimate only. `PointMassEnv`: the paper's particle, moved a fixed step
along the commanded direction among the true obstacles grown by the robot's radius.
`terminated` (goal, collision, out of bounds) is kept apart from `truncated` (time limit).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from planners.base import Command, Observation
from planners.geometry import Circle, GrownSet, GrownShape, nearest_point
from testbed.estimation import ObstacleMap
from testbed.robots import RobotSpec
from testbed.shapes import world_shapes
from testbed.sim import CONTROL_DT_S, PHYSICS_DT_S, Simulation
from testbed.world import CylinderObstacle, World

SEEN_TOLERANCE_M = 0.1  # a hit this close to a true cylinder's surface counts as seeing it


@dataclass(frozen=True)
class Step:
    observation: Observation
    terminated: bool
    truncated: bool
    outcome: str | None  # 'goal', 'collision', 'out_of_bounds' (terminated) or 'timeout' (truncated)


def judge(obs: Observation, world: World, *, collided: bool, goal_radius_m: float, out_of_time: bool) -> Step:
    """The episode rules, the same in both models: what ends it, and how."""
    x, y = obs.position_m
    if collided:
        return Step(obs, True, False, "collision")
    if not world.inside_bounds(x, y):
        return Step(obs, True, False, "out_of_bounds")
    if math.dist((x, y), world.goal) <= goal_radius_m:
        return Step(obs, True, False, "goal")
    if out_of_time:
        return Step(obs, False, True, "timeout")
    return Step(obs, False, False, None)


class _Recording:
    """The trajectory rows (time_s, x, y, yaw) and the smallest clearance seen so far."""

    _rows: list[tuple[float, float, float, float]]
    _clearance: float

    def trajectory(self) -> np.ndarray:
        return np.array(self._rows)

    def min_clearance_m(self) -> float:
        return self._clearance


class Env(Protocol):
    model: str
    stuck_window_s: float
    stuck_progress_m: float
    time_s: float
    collisions: int

    def reset(self) -> Observation: ...
    def step(self, command: Command) -> Step: ...
    def trajectory(self) -> np.ndarray: ...  # (T, 4): time_s, x, y, yaw
    def min_clearance_m(self) -> float: ...
    def estimation_errors_m(self) -> list[float]: ...
    def close(self) -> None: ...


class PhysicsEnv(_Recording):
    model = "pybullet"
    stuck_window_s = 15.0
    stuck_progress_m = 0.25

    def __init__(self, world: World, robot: RobotSpec, rng: np.random.Generator, *, stop_on_collision: bool = True) -> None:
        self.world = world
        self.robot = robot
        self.rng = rng
        self.stop_on_collision = stop_on_collision
        self.substeps = int(round(CONTROL_DT_S / PHYSICS_DT_S))
        self.sim = Simulation(world, robot)
        self.map = ObstacleMap()
        self.time_s = 0.0
        self.collisions = 0
        self._in_contact = False
        self._rows: list[tuple[float, float, float, float]] = []
        self._clearance = math.inf
        self._cylinders = [o for o in world.obstacles if isinstance(o, CylinderObstacle)]
        self._seen = np.zeros(len(self._cylinders), dtype=bool)
        self.estimate_ms: list[float] = []
        self.last_hits = np.zeros((0, 2))

    def _observe(self) -> Observation:
        pose = self.sim.pose()
        scan = self.sim.scan(self.rng)
        started = time.perf_counter()
        self.map.update(scan)
        points = self.map.nearest_points(pose.xy)
        self.estimate_ms.append((time.perf_counter() - started) * 1e3)
        self.last_hits = scan.hit_points()
        if self._cylinders and len(self.last_hits):
            centres = np.array([c.xy for c in self._cylinders])
            radii = np.array([c.radius for c in self._cylinders])
            gap = np.abs(np.linalg.norm(self.last_hits[:, None, :] - centres[None], axis=2) - radii[None])
            self._seen |= np.any(gap < SEEN_TOLERANCE_M, axis=0)
        self._rows.append((self.time_s, pose.x, pose.y, pose.yaw))
        self._clearance = min(self._clearance, self.sim.clearance_m())
        return Observation(pose.xy, pose.yaw, self.time_s, points)

    def reset(self) -> Observation:
        return self._observe()

    def step(self, command: Command) -> Step:
        self.sim.drive(command.linear_m_s, command.angular_rad_s)
        touched = self.sim.step(self.substeps)
        self.time_s = round(self.time_s + self.substeps * self.sim.physics_dt_s, 9)
        if touched and not self._in_contact:
            self.collisions += 1
        self._in_contact = touched
        obs = self._observe()
        return judge(obs, self.world, collided=touched and self.stop_on_collision,
                     goal_radius_m=self.world.goal_tolerance, out_of_time=self.time_s >= self.world.time_limit_s - 1e-9)

    def estimation_errors_m(self) -> list[float]:
        """Per seen true cylinder: distance from its centre to the centre of its estimate."""
        errors = []
        for cyl, seen in zip(self._cylinders, self._seen):
            if not seen:
                continue
            centre = np.asarray(cyl.xy)
            best = math.inf
            for track in self.map.tracks:
                near_surface = np.abs(np.linalg.norm(track.points - centre, axis=1) - cyl.radius) < SEEN_TOLERANCE_M
                if near_surface.any():
                    best = min(best, float(np.linalg.norm(track.centre - centre)))
            if math.isfinite(best):
                errors.append(best)
        return errors

    def close(self) -> None:
        self.sim.close()


class PointMassEnv(_Recording):
    """The paper's model: X <- X + l F/|F|; goal within one step; known, grown obstacles."""

    model = "pointmass"

    def __init__(self, world: World, robot: RobotSpec, *, step_m: float = 0.2, max_iterations: int = 200,
                 stuck_window_steps: int = 25) -> None:
        self.world = world
        self.robot = robot
        self.step_m = step_m
        self.max_iterations = max_iterations
        self.nominal_speed_m_s = robot.max_speed_m_s
        self.stuck_window_s = stuck_window_steps * step_m / self.nominal_speed_m_s
        self.stuck_progress_m = step_m
        self.shapes = world_shapes(world)
        self.grown = GrownSet([GrownShape(s, robot.footprint_radius_m) for s in self.shapes])
        circles = [s for s in self.shapes if isinstance(s, Circle)]
        self._centres = np.array([c.centre for c in circles], dtype=float).reshape(-1, 2)
        self._radii = np.array([c.radius for c in circles], dtype=float)
        self._others = [s for s in self.shapes if not isinstance(s, Circle)]
        self.position = np.asarray(world.start, dtype=float)
        self.yaw = world.start_yaw
        self.iterations = 0
        self.time_s = 0.0
        self.collisions = 0
        self._rows = [(0.0, *self.position, self.yaw)]
        self._clearance = self._clearance_at(self.position)

    def _clearance_at(self, x: np.ndarray) -> float:
        """Distance from the footprint circle at x to the nearest true obstacle."""
        return float(self.grown.point_clearance(x[None])[0])

    def _observe(self) -> Observation:
        """The true obstacles' nearest points (the paper's known obstacles), circles first."""
        offset = self.position[None] - self._centres
        norm = np.maximum(np.linalg.norm(offset, axis=1), 1e-12)
        on_circles = self._centres + self._radii[:, None] * offset / norm[:, None]
        others = [nearest_point(s, self.position) for s in self._others]
        points = np.vstack([on_circles, np.array(others).reshape(-1, 2)])
        return Observation(self.position.copy(), self.yaw, self.time_s, points)

    def reset(self) -> Observation:
        return self._observe()

    def step(self, command: Command) -> Step:
        direction = np.asarray(command.direction, dtype=float)
        norm = float(np.linalg.norm(direction))
        previous = self.position
        if norm > 1e-12:
            self.position = previous + self.step_m * direction / norm
            self.yaw = math.atan2(direction[1], direction[0])
        self.iterations += 1
        self.time_s = self.iterations * self.step_m / self.nominal_speed_m_s
        self._rows.append((self.time_s, *self.position, self.yaw))
        self._clearance = min(self._clearance, self._clearance_at(self.position))
        obs = self._observe()
        collided = float(self.grown.segment_clearance(previous[None], self.position[None])[0]) < 0
        self.collisions += int(collided)
        out_of_time = self.iterations >= self.max_iterations or self.time_s >= self.world.time_limit_s - 1e-9
        return judge(obs, self.world, collided=collided, goal_radius_m=max(self.step_m, self.world.goal_tolerance),
                     out_of_time=out_of_time)

    def estimation_errors_m(self) -> list[float]:
        return []  # the particle knows the true obstacles

    def close(self) -> None:
        pass

