"""The controller interface: a planner sees a pose, a goal and what the sensor gave.

Nothing here imports a physics engine, so every planner runs on hand-made inputs, in the
paper's point-mass model and on the wheeled robot alike.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from typing import Any, Callable, ClassVar, Mapping, Sequence

import numpy as np

from planners.geometry import Shape
from planners.registry import Registry


@dataclass(frozen=True)
class RobotLimits:
    footprint_radius_m: float
    max_speed_m_s: float
    max_yaw_rate_rad_s: float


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


@dataclass(frozen=True)
class Observation:
    """What a planner is told at every control step."""

    position_m: np.ndarray  # (2,)
    yaw_rad: float
    time_s: float
    obstacle_points_m: np.ndarray  # (N, 2): each obstacle's surface point nearest to the robot


@dataclass(frozen=True)
class Command:
    """A unit direction of motion (for the particle) and a unicycle command (for the robot)."""

    direction: np.ndarray  # (2,), unit length, or zero where the planner has no direction
    linear_m_s: float
    angular_rad_s: float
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


class Planner:
    """Base class. Subclasses set `name`, `Params` (a frozen dataclass) and `uses_map`."""

    name: ClassVar[str]
    Params: ClassVar[type]
    uses_map: ClassVar[bool] = False  # True: the planner is given the world's true obstacles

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


# --- parameters ---------------------------------------------------------------------------


class ParamError(ValueError):
    pass


def parse_params(params_type: type, assignments: Sequence[str], planner: str) -> Any:
    """`['k=100', 'n=2']` to a Params instance; unknown names list the known ones."""
    known = {f.name: f for f in fields(params_type)}
    values: dict[str, Any] = {}
    for text in assignments:
        if "=" not in text:
            raise ParamError(f"--param {text!r}: expected NAME=VALUE")
        name, raw = (s.strip() for s in text.split("=", 1))
        if name not in known:
            raise ParamError(f"--param {name!r}: unknown parameter for planner {planner!r}; "
                             f"known: {', '.join(sorted(known))}")
        values[name] = _convert(raw, known[name].type, name)
    try:
        return params_type(**values)
    except ValueError as exc:
        raise ParamError(f"--param: {exc}") from None


def _convert(raw: str, annotation: Any, name: str) -> Any:
    kind = annotation if isinstance(annotation, str) else getattr(annotation, "__name__", str(annotation))
    try:
        if kind == "bool":
            if raw.lower() in ("1", "true", "yes", "on"):
                return True
            if raw.lower() in ("0", "false", "no", "off"):
                return False
            raise ValueError
        if kind == "int":
            return int(raw)
        if kind == "float":
            value = float(raw)
            if not math.isfinite(value):
                raise ValueError
            return value
        if kind == "str":
            return raw
    except ValueError:
        raise ParamError(f"--param {name}={raw!r}: expected a finite {kind}") from None
    raise ParamError(f"--param {name}: cannot be set from the command line")


def params_dict(params: Any) -> dict[str, Any]:
    return {f.name: getattr(params, f.name) for f in fields(params)}


@dataclass(frozen=True)
class PlannerEntry:
    name: str
    description: str
    params_type: type
    build: Callable[[Any], Planner]
    uses_map: bool


PLUGIN_ENV = "TESTBED_PLANNER_MODULES"


def planner_registry() -> Registry[PlannerEntry]:
    """Every planner the testbed knows, built fresh (no import-time state).

    Your own planners: name modules with an `entries()` function in the environment variable
    TESTBED_PLANNER_MODULES (comma-separated); worker processes inherit it.
    """
    import importlib
    import os

    from planners import apf, rrtstar

    modules = [apf, rrtstar]
    for name in filter(None, (m.strip() for m in os.environ.get(PLUGIN_ENV, "").split(","))):
        modules.append(importlib.import_module(name))
    registry: Registry[PlannerEntry] = Registry("planner")
    for module in modules:
        for entry in module.entries():
            registry.add(entry.name, entry)
    return registry
