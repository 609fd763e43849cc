"""Worlds are plain YAML files, one scenario each, loaded into frozen dataclasses.

Every problem is reported as a WorldError naming the file, the field path
(`obstacles[3].radius`) and what is wrong. Units: metres and radians.
"""

from __future__ import annotations

import hashlib
import math
import re
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from planners.geometry import signed_distance
from testbed.errors import WorldError
from testbed.scenario.checks import Checker, kind_of, read_source, short
from testbed.scenario.motion import AnyMotion, MotionContext, place_motion, read_motion, start_point
from testbed.scenario.obstacles import Obstacle, parse_obstacle

DEFAULT_GOAL_TOLERANCE_M = 0.3
DEFAULT_TIME_LIMIT_S = 120.0
NAME_PATTERN = re.compile(r"[A-Za-z0-9_-]+")


@dataclass(frozen=True)
class Benchmark:
    """Where a world comes from, when it is a published benchmark's (its score needs its reference time)."""

    name: str
    index: int
    optimal_time_s: float  # the benchmark's own reference time (BARN: its A* path at 2 m/s)


@dataclass(frozen=True)
class World:
    name: str
    description: str
    bounds: tuple[float, float, float, float]  # xmin, ymin, xmax, ymax
    start: tuple[float, float]
    start_yaw: float
    goal: tuple[float, float]
    goal_tolerance: float
    time_limit_s: float
    obstacles: tuple[Obstacle, ...]
    source: Path
    content_sha256: str  # of the file and every URDF it names: the identity of the scenario
    benchmark: Benchmark | None = None
    # Obstacles (by index) marked `in_map: false`: in the world, but not in the map a planner is given (a map
    # out of date, as MRPB's partially unknown maps).
    unmapped: frozenset[int] = frozenset()
    # Per obstacle, how it moves (None: it stands still); empty where nothing moves. Movers are never in a map.
    motions: tuple[AnyMotion | None, ...] = ()

    @cached_property
    def movers(self) -> tuple[int, ...]:
        """Indices of the obstacles that move (worked out once a world: the control loop asks at every step)."""
        return tuple(i for i, m in enumerate(self.motions) if m is not None)

    def obstacle_xy(self, index: int, time_s: float) -> tuple[float, float]:
        """Where obstacle `index`'s xy is at `time_s` (its own xy when it stands still)."""
        motion = self.motions[index] if self.motions else None
        return self.obstacles[index].xy if motion is None else motion.position(time_s)

    def inside_bounds(self, x: float, y: float) -> bool:
        xmin, ymin, xmax, ymax = self.bounds
        return xmin <= x <= xmax and ymin <= y <= ymax


# --- YAML with duplicate keys refused -------------------------------------------------


class _StrictLoader(yaml.SafeLoader):
    """SafeLoader that refuses duplicate keys and reads 1e3 as a number (YAML 1.2 floats)."""


def _construct_mapping(loader: _StrictLoader, node: yaml.MappingNode, deep: bool = False) -> dict:
    seen: set = set()
    for key_node, _ in node.value:
        if key_node.tag == "tag:yaml.org,2002:merge":
            continue  # '<<' merge keys are resolved by SafeLoader itself
        if not isinstance(key_node, yaml.ScalarNode):
            raise yaml.constructor.ConstructorError(None, None, "a key must be a plain name", key_node.start_mark)
        key = loader.construct_object(key_node, deep=deep)
        if key in seen:
            raise yaml.constructor.ConstructorError(None, None, f"duplicate key {key!r}", key_node.start_mark)
        seen.add(key)
    return yaml.SafeLoader.construct_mapping(loader, node, deep=deep)


_StrictLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _construct_mapping)
_StrictLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:[0-9][0-9_]*)(?:\.[0-9_]*)?[eE][-+]?[0-9]+$"),
    list("-+0123456789"),
)


def _parse_yaml(source: Path, text: str) -> Any:
    try:
        return yaml.load(text, Loader=_StrictLoader)  # SafeLoader underneath: no arbitrary objects
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        line = f"line {mark.line + 1}, column {mark.column + 1}" if mark else "unknown line"
        problem = exc.problem or exc.context or "malformed YAML"
        raise WorldError(source, "", f"YAML syntax error at {line}: {problem}") from None
    except yaml.YAMLError as exc:
        raise WorldError(source, "", f"YAML error: {' '.join(str(exc).split())}") from None
    except RecursionError:
        raise WorldError(source, "", "YAML is nested too deeply") from None


# --- the world --------------------------------------------------------------------------

_REQUIRED = {"name", "bounds", "start", "goal", "obstacles"}
_OPTIONAL = {"description", "start_yaw", "goal_tolerance", "time_limit_s", "benchmark"}


def load_world(path: Path | str) -> World:
    """Read and validate a world file. Placement against a robot: `check_placement`."""
    source = Path(path)
    data = read_source(source, "world file", "a world file")
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError:
        raise WorldError(source, "", "is not UTF-8 text") from None
    raw = _parse_yaml(source, text)
    c = Checker(source)
    c.mapping(raw, "", _REQUIRED, _OPTIONAL)

    name = c.text(raw["name"], "name")
    if not NAME_PATTERN.fullmatch(name):
        c.fail("name", f"{short(name)} may hold only ASCII letters, digits, '-' and '_'")
    description = c.text(raw.get("description", ""), "description").strip()
    bounds = c.vector(raw["bounds"], "bounds", 4)
    if not (bounds[0] < bounds[2] and bounds[1] < bounds[3]):
        c.fail("bounds", f"must be [xmin, ymin, xmax, ymax] with xmin < xmax and ymin < ymax, got {list(bounds)}")
    start = c.vector(raw["start"], "start", 2)
    goal = c.vector(raw["goal"], "goal", 2)
    for field, point in (("start", start), ("goal", goal)):
        if not (bounds[0] <= point[0] <= bounds[2] and bounds[1] <= point[1] <= bounds[3]):
            c.fail(field, f"{list(point)} lies outside the bounds {list(bounds)}")
    if math.dist(start, goal) == 0:
        c.fail("goal", "is the same point as the start")
    if "start_yaw" in raw:
        start_yaw = c.number(raw["start_yaw"], "start_yaw")
    else:
        start_yaw = math.atan2(goal[1] - start[1], goal[0] - start[0])
    goal_tolerance = c.number(raw.get("goal_tolerance", DEFAULT_GOAL_TOLERANCE_M), "goal_tolerance", positive=True)
    time_limit_s = c.number(raw.get("time_limit_s", DEFAULT_TIME_LIMIT_S), "time_limit_s", positive=True)
    if math.dist(start, goal) <= goal_tolerance:
        c.fail("goal_tolerance", f"{goal_tolerance} m: the start is already within it of the goal")

    if not isinstance(raw["obstacles"], list):
        c.fail("obstacles", f"must be a list (may be empty: []), got {kind_of(raw['obstacles'])}")
    folder = source.parent
    unmapped = set()
    parsed = []
    motions: list[AnyMotion | None] = []
    for i, o in enumerate(raw["obstacles"]):
        if isinstance(o, dict) and "in_map" in o:
            if not isinstance(o["in_map"], bool):
                c.fail(f"obstacles[{i}].in_map", f"must be true or false, got {o['in_map']!r}")
            if not o["in_map"]:
                unmapped.add(i)
            o = {k: v for k, v in o.items() if k != "in_map"}
        motion = None
        if isinstance(o, dict) and "motion" in o:
            motion = read_motion(c, o["motion"], f"obstacles[{i}].motion")
            xy_given = "xy" in o
            o = {k: v for k, v in o.items() if k != "motion"}
            begin = start_point(motion)
            if not xy_given and begin is not None:
                o["xy"] = list(begin)  # a path's obstacle is where its path starts
        parsed.append(parse_obstacle(c, o, f"obstacles[{i}]", folder))
        if motion is not None:
            obstacle = parsed[-1]
            context = MotionContext(bounds=bounds, time_limit_s=time_limit_s,  # type: ignore[arg-type]
                                    xy=obstacle.xy, xy_given=xy_given, shape=_shape_of(c, obstacle, i))
            motion = place_motion(c, motion, f"obstacles[{i}].motion", context)
            covering = _signed_distance(context.shape, start)
            if covering < 0:
                c.fail(f"obstacles[{i}].motion", f"puts the obstacle on the start {list(start)} at t = 0 s")
        motions.append(motion)
    obstacles = tuple(parsed)

    benchmark = None
    if "benchmark" in raw:
        b = c.mapping(raw["benchmark"], "benchmark", {"name", "index", "optimal_time_s"}, set())
        index = c.number(b["index"], "benchmark.index", non_negative=True)
        if index != int(index):
            c.fail("benchmark.index", f"must be a whole number, got {b['index']!r}")
        benchmark = Benchmark(c.text(b["name"], "benchmark.name"), int(index),
                              c.number(b["optimal_time_s"], "benchmark.optimal_time_s", positive=True))

    digest = hashlib.sha256(data)
    for i, o in enumerate(obstacles):
        try:
            digest.update(o.identity_bytes())
        except OSError as exc:
            c.fail(f"obstacles[{i}]", f"cannot be read: {exc.strerror}")
    return World(
        name=name, description=description, bounds=bounds,  # type: ignore[arg-type]
        start=start, start_yaw=start_yaw, goal=goal, goal_tolerance=goal_tolerance,  # type: ignore[arg-type]
        time_limit_s=time_limit_s, obstacles=obstacles, source=source, content_sha256=digest.hexdigest(),
        benchmark=benchmark, unmapped=frozenset(unmapped),
        motions=tuple(motions) if any(m is not None for m in motions) else (),
    )


def _shape_of(c: Checker, obstacle: Obstacle, index: int) -> Any:
    try:
        return obstacle.shape()
    except WorldError as exc:  # a URDF's own problem, told as the world file's field
        c.fail(f"obstacles[{index}].path", f"{exc.source}: {exc.problem}")


def _signed_distance(shape: Any, point: tuple[float, ...]) -> float:
    return float(signed_distance(shape, np.array([point], dtype=float))[0])

