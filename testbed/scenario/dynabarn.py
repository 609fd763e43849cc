"""DynaBARN's 60 worlds (package data) as ordinary world files, with the benchmark's own rules.

`dynabarn:N` resolves, as `barn:N` does, to a world file written once into a content-addressed cache
from the bundled CSVs. Each obstacle moves on its keyframes as Gazebo's `PoseAnimation` plays them:
a spline through them (testbed.scenario.motion.Keyframes, `interpolation: spline`) that loops, an
open one jumping back to its first keyframe when its period ends (`repeat: loop`), on a clock that
starts when the world loads (the episode's t = 0).
"""

from __future__ import annotations

import csv
import gzip
import io
import math
import re
from functools import lru_cache
from importlib.resources import files
from pathlib import Path
from typing import Any

from testbed.scenario.barn import indexed_name
from testbed.scenario.writer import cached_file, dump_world

WORLD_COUNT = 60
CLASSES = ("easy", "medium", "hard")  # worlds 0-19, 20-39, 40-59
START = (11.0, 0.0)
START_YAW_RAD = math.pi  # facing -x, into the arena through its open side
GOAL = (-9.0, 0.0)  # the benchmark's start + (-20, 0)
GOAL_TOLERANCE_M = 1.0
TIME_LIMIT_S = 100.0
# The walls' outer faces are at +-10.25 and x = -10.25; the obstacles' keyframes reach +-10, their splines overshoot
# to -10.94 .. 11.18 (x) and -10.84 .. 10.93 (y), their discs 0.5 beyond; the start is at x = 11.
BOUNDS = (-11.5, -11.5, 12.5, 11.5)
WALLS = (((-10.0, 0.0), (0.5, 20.0)), ((0.0, 10.0), (20.0, 0.5)), ((0.0, -10.0), (20.0, 0.5)))  # centre, size
WALL_HEIGHT_M = 1.0
OBSTACLE_RADIUS_M = 0.5
OBSTACLE_HEIGHT_M = 1.0
# The score's reference time. The benchmark's run.py takes the reference length of these worlds as
# GOAL_POSITION[0] - INIT_POSITION[0] = -31 m (a slip: every success would then score the same);
# the evident intent is the 20 m straight line from start to goal, at 2 m/s as in BARN.
REFERENCE_LENGTH_M = 20.0
REFERENCE_SPEED_M_S = 2.0
OPTIMAL_TIME_S = REFERENCE_LENGTH_M / REFERENCE_SPEED_M_S
REFERENCE_NAME = re.compile(r"dynabarn:(.*)")
ATTRIBUTION = ("DynaBARN world {index} (BARN's moving-obstacle worlds, Nair et al. 2022), from\n"
               "Daffan/the-barn-challenge (its world {challenge}), MIT licence, copyright 2022 Zifan Xu;\n"
               "written by testbed from its worlds.csv and trajectories.csv.")


def _data() -> Any:
    return files("testbed.worlds") / "dynabarn"


@lru_cache(maxsize=1)
def trajectories() -> dict[str, list[tuple[float, float, float]]]:
    """Each obstacle's keyframes, (t, x, y) in time order."""
    text = gzip.decompress((_data() / "trajectories.csv.gz").read_bytes()).decode()
    out: dict[str, list[tuple[int, float, float, float]]] = {}
    for row in csv.DictReader(io.StringIO(text)):
        out.setdefault(row["obstacle"], []).append(
            (int(row["keyframe"]), float(row["time_s"]), float(row["x_m"]), float(row["y_m"])))
    return {name: [(t, x, y) for _, t, x, y in sorted(rows)] for name, rows in out.items()}


@lru_cache(maxsize=1)
def placements() -> dict[int, list[str]]:
    """Each world's obstacles, in the file's order."""
    out: dict[int, list[str]] = {}
    for row in csv.DictReader(io.StringIO((_data() / "worlds.csv").read_text())):
        out.setdefault(int(row["world"]), []).append(row["obstacle"])
    return out


def difficulty(index: int) -> str:
    """The world's class: easy (0-19), medium (20-39), hard (40-59)."""
    return CLASSES[index // 20]


def class_range(level: str) -> tuple[int, int]:
    """The indices of a class's worlds, [lo, hi)."""
    k = CLASSES.index(level)
    return 20 * k, 20 * k + 20


def rules(index: int | None = None) -> dict[str, Any]:
    """The benchmark's rules as world-file keys; with an index, also the score's reference time."""
    data: dict[str, Any] = {"bounds": list(BOUNDS), "start": list(START), "start_yaw": START_YAW_RAD,
                            "goal": list(GOAL), "goal_tolerance": GOAL_TOLERANCE_M, "time_limit_s": TIME_LIMIT_S}
    if index is not None:
        data["benchmark"] = {"name": "dynabarn", "index": index, "optimal_time_s": OPTIMAL_TIME_S}
    return data


def walls() -> list[dict[str, Any]]:
    return [{"type": "box", "xy": list(centre), "size": list(size), "height": WALL_HEIGHT_M} for centre, size in WALLS]


def mover(name: str) -> dict[str, Any]:
    """One obstacle on its keyframes, as Gazebo plays them."""
    keyframes = [[t, x, y] for t, x, y in trajectories()[name]]
    return {"type": "cylinder", "radius": OBSTACLE_RADIUS_M, "height": OBSTACLE_HEIGHT_M,
            "motion": {"keyframes": keyframes, "interpolation": "spline", "repeat": "loop"}}


def world_data(index: int) -> dict[str, Any]:
    names = placements()[index]
    return {"name": f"dynabarn-{index:02d}",
            "description": f"DynaBARN world {index} ({difficulty(index)}): {len(names)} cylinders of radius 0.5 m "
                           "moving on their keyframes inside three walls; the benchmark's start, goal and rules.",
            **rules(index), "obstacles": [*walls(), *(mover(n) for n in names)]}


def parse_index(reference: str) -> int:
    """`dynabarn:N` to N, or a WorldError naming what is wrong."""
    return indexed_name(reference, REFERENCE_NAME, "DynaBARN", "dynabarn", WORLD_COUNT)


def world_file(index: int) -> Path:
    """The world file of DynaBARN world `index`, written once (atomically) into the cache folder."""
    text = dump_world(world_data(index), header=ATTRIBUTION.format(index=index, challenge=300 + index))
    return cached_file("testbed-dynabarn-cache", f"dynabarn-{index:02d}-", ".yaml", text)
