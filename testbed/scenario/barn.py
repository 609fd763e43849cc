"""BARN's 300 worlds (package data) as ordinary world files, with the benchmark's own rules.

`barn:N` resolves to a world file written once into a content-addressed cache from the bundled
CSV, so a BARN world is loaded, hashed, stored and shipped to workers like any other world file.
"""

from __future__ import annotations

import csv
import gzip
import io
import re
from functools import lru_cache
from importlib.resources import files
from pathlib import Path
from typing import Any

from testbed.errors import WorldError
from testbed.scenario.writer import cached_file, dump_world

WORLD_COUNT = 300
START = (-2.25, 3.0)
START_YAW_RAD = 1.57  # the benchmark's own value (its run.py), facing +y
GOAL = (-2.25, 13.0)
GOAL_TOLERANCE_M = 1.0
TIME_LIMIT_S = 100.0
BOUNDS = (-7.0, -1.0, 2.5, 15.0)  # BARN has none; these hold every world with room around it
REFERENCE_SPEED_M_S = 2.0
TEST_SPLIT = tuple(range(0, WORLD_COUNT, 6))  # the challenge's 50 test worlds
TUNE_SPLIT = tuple(i for i in range(WORLD_COUNT) if i % 6 in (1, 2))  # the only BARN worlds to tune on
REFERENCE_NAME = re.compile(r"barn:(.*)")
ATTRIBUTION = ("BARN world {index} (Benchmark for Autonomous Robot Navigation), from Daffan/the-barn-challenge,\n"
               "MIT licence, copyright 2022 Zifan Xu; written by testbed from its obstacles.csv.")


def _data() -> Any:
    return files("testbed.worlds") / "barn"


@lru_cache(maxsize=1)
def _obstacles() -> dict[int, list[tuple[float, float, float, float]]]:
    text = gzip.decompress((_data() / "obstacles.csv.gz").read_bytes()).decode()
    out: dict[int, list[tuple[float, float, float, float]]] = {}
    for row in csv.DictReader(io.StringIO(text)):
        out.setdefault(int(row["world"]), []).append(
            (float(row["x"]), float(row["y"]), float(row["radius"]), float(row["height"])))
    return out


@lru_cache(maxsize=1)
def reference_times() -> dict[int, float]:
    """The benchmark's optimal time per world: its A* reference path length at 2 m/s."""
    text = (_data() / "reference.csv").read_text()
    return {int(r["world"]): float(r["optimal_time_s"]) for r in csv.DictReader(io.StringIO(text))}


def rules(index: int | None = None) -> dict[str, Any]:
    """The benchmark's rules as world-file keys; with an index, also the benchmark's reference time."""
    data: dict[str, Any] = {"bounds": list(BOUNDS), "start": list(START), "start_yaw": START_YAW_RAD,
                            "goal": list(GOAL), "goal_tolerance": GOAL_TOLERANCE_M, "time_limit_s": TIME_LIMIT_S}
    if index is not None and index in reference_times():
        data["benchmark"] = {"name": "barn", "index": index, "optimal_time_s": reference_times()[index]}
    return data


def world_data(index: int) -> dict[str, Any]:
    obstacles = [{"type": "cylinder", "xy": [x, y], "radius": r, "height": h} for x, y, r, h in _obstacles()[index]]
    return {"name": f"barn-{index:03d}",
            "description": f"BARN world {index}: {len(obstacles)} cylinders; the benchmark's start, goal and rules.",
            **rules(index), "obstacles": obstacles}


def parse_index(reference: str) -> int:
    """`barn:N` to N, or a WorldError naming what is wrong."""
    return indexed_name(reference, REFERENCE_NAME, "BARN", "barn", WORLD_COUNT)


def indexed_name(reference: str, pattern: re.Pattern[str], label: str, prefix: str, count: int) -> int:
    """A benchmark's `prefix:N` world name to N (0 <= N < count), or a WorldError naming what is wrong."""
    match = pattern.fullmatch(reference)
    if not match:
        raise WorldError(reference, "", f"not a {label} world name (expected {prefix}:N)")
    text = match.group(1).strip()
    if not (text.isascii() and text.isdigit()):
        raise WorldError(reference, "", f"the {label} world index must be a whole number from 0 to {count - 1}, "
                                        f"got {text!r}")
    index = int(text)
    if not 0 <= index < count:
        raise WorldError(reference, "", f"{label} has worlds 0 to {count - 1}, got {index}")
    return index


def world_file(index: int) -> Path:
    """The world file of BARN world `index`, written once (atomically) into the cache folder."""
    text = dump_world(world_data(index), header=ATTRIBUTION.format(index=index))
    return cached_file("testbed-barn-cache", f"barn-{index:03d}-", ".yaml", text)
