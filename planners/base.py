"""The controller interface: a planner sees a pose, a goal and what the sensor gave.

Nothing here imports a physics engine, so every planner runs on hand-made inputs, in the
paper's point-mass model and on the wheeled robot alike.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, replace
from typing import Any, ClassVar

import numpy as np

from planners.geometry import Shape


@dataclass(frozen=True)
class RobotLimits:
    footprint_radius_m: float  # circumscribed: the robot fits in this disc at any heading
    max_speed_m_s: float
    max_yaw_rate_rad_s: float
    # The footprint rectangle about the base origin (half length along x, half width); None: the disc only.
    half_extents_m: tuple[float, float] | None = None
    max_accel_m_s2: float = 2.0  # what a planner may ask of the base (the dynamic window)
    max_yaw_accel_rad_s2: float = 6.0
    max_lateral_accel_m_s2: float = 1.5  # v x w beyond this and a skid-steer base slides instead of turning
    track_width_m: float = 0.0  # > 0: a wheel's rim speed |v| + |w| track/2 is held to max_speed_m_s

    @property
    def inscribed_radius_m(self) -> float:
        return min(self.half_extents_m) if self.half_extents_m is not None else self.footprint_radius_m


@dataclass(frozen=True)
class Task:
    """What a planner is told once, before the episode."""

    start_m: tuple[float, float]
    goal_m: tuple[float, float]
    bounds: tuple[float, float, float, float]
    goal_tolerance_m: float
    robot: RobotLimits
    seed: int
    known_obstacles: tuple[Shape, ...] | None = None  # given only to planners that use a map
    # The map is out of date (the world has obstacles it leaves out): a planner given it should watch for them.
    prior_map: bool = False
    control_period_s: float = 0.05  # the time between two act() calls: how long a command holds (20 Hz here)


LOCAL_RADIUS_M = 6.0


@dataclass(frozen=True)
class Rays:
    """One lidar scan in the world frame: what a costmap needs to clear the free space it saw."""

    origin_m: np.ndarray  # (2,): the sensor
    ends_m: np.ndarray  # (R, 2): each ray's hit, or its end at the sensor's range
    hit: np.ndarray  # (R,) bool: the ray hit something at its end


@dataclass(frozen=True)
class Tracks:
    """The small obstacles the estimate follows across scans, each with a velocity and classed moving or not."""

    positions_m: np.ndarray  # (K, 2): centre
    velocities_m_s: np.ndarray  # (K, 2)
    radii_m: np.ndarray  # (K,): the circle fitted to its latest points
    moving: np.ndarray  # (K,) bool

    @staticmethod
    def empty() -> Tracks:
        return Tracks(np.zeros((0, 2)), np.zeros((0, 2)), np.zeros(0), np.zeros(0, dtype=bool))


@dataclass(frozen=True)
class Movers:
    """What of the estimate moves, with velocities: the last rows of an observation's points are theirs.

    `surface_m` are the last rows of `Observation.surface_points_m`; each mover is also a disc (centre,
    velocity, radius), for checks against where it will be, and the last D rows of
    `Observation.obstacle_points_m` are the D movers' nearest points, in the discs' order."""

    surface_m: np.ndarray  # (M, 2)
    surface_velocity_m_s: np.ndarray  # (M, 2)
    disc_centres_m: np.ndarray  # (D, 2)
    disc_velocities_m_s: np.ndarray  # (D, 2)
    disc_radii_m: np.ndarray  # (D,)


@dataclass(frozen=True)
class Observation:
    """What a planner is told at every control step."""

    position_m: np.ndarray  # (2,)
    yaw_rad: float
    time_s: float
    obstacle_points_m: np.ndarray  # (N, 2): each obstacle's surface point nearest to the robot
    # (M, 2): every estimated surface sample within LOCAL_RADIUS_M of the robot (what a local planner checks arcs
    # against); empty where the model has none to give.
    surface_points_m: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    rays: Rays | None = None  # this step's scan, where the model has a lidar (a sensed map is built from it)
    tracks: Tracks | None = None  # followed clusters, where the model estimates them (movers' points are in the above)
    movers: Movers | None = None  # where something is seen to move: which of the points above are movers'

    def static_surface_m(self) -> np.ndarray:
        """`surface_points_m` without the movers' points."""
        if self.movers is None or not len(self.movers.surface_m):
            return self.surface_points_m
        return self.surface_points_m[: len(self.surface_points_m) - len(self.movers.surface_m)]


def predicted(obs: Observation, horizon_s: float) -> Observation:
    """The observation with every mover's points (and discs) where its velocity takes them in `horizon_s`."""
    m = obs.movers
    if m is None or horizon_s == 0:
        return obs
    surface = np.array(obs.surface_points_m, dtype=float)
    if len(m.surface_m):
        surface[len(surface) - len(m.surface_m):] += m.surface_velocity_m_s * horizon_s
    points = np.array(obs.obstacle_points_m, dtype=float)
    if len(m.disc_velocities_m_s):
        points[len(points) - len(m.disc_velocities_m_s):] += m.disc_velocities_m_s * horizon_s
    moved = replace(m, surface_m=m.surface_m + m.surface_velocity_m_s * horizon_s,
                    disc_centres_m=m.disc_centres_m + m.disc_velocities_m_s * horizon_s)
    return replace(obs, obstacle_points_m=points, surface_points_m=surface, movers=moved)


@dataclass(frozen=True)
class Command:
    """A unit direction of motion (for the particle) and a unicycle command (for the robot)."""

    direction: np.ndarray  # (2,), unit length, or zero where the planner has no direction
    linear_m_s: float
    angular_rad_s: float
    # Figures for the overlays and the record; two the episode acts on: "waiting" (standing still on purpose, not
    # a vanishing force) and "hold_s" (planning charged to simulated time: the last command holds this long first).
    info: Mapping[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class UnicycleParams:
    heading_gain: float = 2.5  # angular command per radian of heading error
    turn_in_place_rad: float = math.pi / 2  # beyond this heading error, rotate without advancing


def unicycle_command(direction: np.ndarray, yaw_rad: float, limits: RobotLimits,
                     params: UnicycleParams, speed_m_s: float | None = None) -> tuple[float, float]:
    """Turn a desired direction of motion into (linear, angular) velocity."""
    norm = float(np.linalg.norm(direction))
    if norm < 1e-12:
        return 0.0, 0.0
    error = wrap_angle(math.atan2(direction[1], direction[0]) - yaw_rad)
    angular = float(np.clip(params.heading_gain * error, -limits.max_yaw_rate_rad_s, limits.max_yaw_rate_rad_s))
    top = limits.max_speed_m_s if speed_m_s is None else min(speed_m_s, limits.max_speed_m_s)
    if abs(error) >= params.turn_in_place_rad:
        return 0.0, angular
    linear = top * math.cos(error) * (1.0 - abs(error) / params.turn_in_place_rad)
    return max(linear, 0.0), angular


def wrap_angle(angle: float) -> float:
    return (angle + math.pi) % (2 * math.pi) - math.pi


class PlanningError(RuntimeError):
    """No path: the planner cannot start (or, on a sensed map, keeps what it had)."""


class Planner:
    """Base class. Subclasses set `name`, `Params` (a frozen dataclass) and `uses_map`."""

    name: ClassVar[str]
    Params: ClassVar[type]
    uses_map: ClassVar[bool] = False  # True: the planner can be given the world's true obstacles (map=known)

    def __init__(self, params: Any) -> None:
        self.params = params
        self.task: Task | None = None

    def reset(self, task: Task) -> None:
        self.task = task

    def act(self, obs: Observation) -> Command:
        raise NotImplementedError

    def overlay(self) -> dict[str, np.ndarray]:
        """Geometry worth drawing (e.g. a global path), keyed by what it is."""
        return {}

    def stats(self) -> dict[str, Any]:
        """Figures about the planner's own work in this episode (planning time, tree size...)."""
        return {}


@dataclass(frozen=True)
class PlannerEntry:
    """A planner as the catalogue lists it: `build(params)` makes a fresh instance per episode."""

    name: str
    description: str
    params_type: type
    build: Callable[[Any], Planner]
    uses_map: bool
    presets: tuple[str, ...] = ()  # NAME=VALUE set before the caller's own (a variant: `apf-tangential@safety=off`)
    # What the planner may know of the obstacles (MAP_MODES), its default first; () means ("known",) for a planner
    # that uses a map and ("none",) for one that sees only the lidar's estimate.
    map_modes: tuple[str, ...] = ()

    def modes(self) -> tuple[str, ...]:
        return self.map_modes or (("known",) if self.uses_map else ("none",))

    def map_mode(self, params: Any) -> str:
        """What this planner, with these parameters, knows of the obstacles: one of MAP_MODES."""
        mode = getattr(params, "map", None)
        return mode if mode in self.modes() else self.modes()[0]


# known: the world's true obstacles, before the episode; prior: a map of the world without the obstacles marked
# in_map: false (out of date); sensed: a map built from the lidar alone during the episode; none: no map at all,
# only the lidar's estimate of the obstacles near the robot.
MAP_MODES = ("known", "prior", "sensed", "none")
