"""Seeded world generators: random fields of cylinders or boxes, walls with gaps, U-traps, and obstacles
that move across the way (`crossing`; `mixed`: static clutter too) or wander a field through random
waypoints (`wander`, made like DynaBARN's movers).

A kind's `make` draws one candidate world from the numpy Generator it is given; `generate` writes
only candidates that load, fit the robot and have a finite exact shortest path that stays inside
the bounds, so a generated suite never holds an impossible world. World i of a run draws from
`default_rng([seed, i])`: a file depends only on (kind, parameters, robot, seed, i), not on the
count or on the other files, and the same inputs write the same bytes.

Layout, the same for every kind: start (0, 0) facing +x, the goal on the x axis beyond the
obstacles, bounds around everything with BOUNDS_MARGIN_M to spare (walls: the bounds' height is
the walls' length, so the only way through is a gap). No obstacle comes nearer than the robot's
footprint radius + CLEARANCE_M to the start or the goal.
"""

from __future__ import annotations

import math
import os
import tempfile
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np

from planners.geometry import GrownShape, Rectangle, bound_walls, box_distance, in_box_frame, point_segment_distance
from planners.params import ParamError, params_dict, parse_params
from planners.registry import Registry
from planners.shortest import ShortestPath, shortest_path
from testbed.errors import UsageError
from testbed.scenario.motion import Keyframes
from testbed.scenario.obstacles import DEFAULT_OBSTACLE_HEIGHT_M
from testbed.scenario.robots import get_robot
from testbed.scenario.shapes import check_placement, grown_shapes, shapes_at
from testbed.scenario.world import World, load_world
from testbed.scenario.writer import dump_world

CLEARANCE_M = 0.2  # free ring around start and goal beyond the footprint radius: room to turn and to stop
BOUNDS_MARGIN_M = 2.0  # free border around the obstacles, wider than the largest robot's footprint diameter
MAX_ATTEMPTS = 200  # candidates per world before giving up
PLACEMENT_TRIES = 100  # positions drawn per obstacle before the candidate is given up
MAX_COUNT = 10_000
# Obstacle caps that keep the exact shortest path (O(discs^2); a box is 4 discs) under half a second
# (measured: 15 cylinders 0.12 s, 64 0.45 s, 119 1.3 s; 15 boxes 0.15 s, 25 0.4 s, 39 0.93 s).
MAX_CYLINDERS = 64
MAX_BOXES = 24
MAX_WALLS = 8
MAX_TRAPS = 8
MAX_MOVERS = 24
MOVER_CLEAR_S = 3.0  # movers keep off start and goal (footprint + CLEARANCE_M) this long: the start's placement window
OVERSHOOT = 1.25  # a draw holding more than this times the cap (the cap bounds the expected count) is redrawn


class DrawRejected(Exception):
    """Raised by a `make` when this draw cannot be completed (no free place left); generate draws again."""


class ParamsUnsuitable(ValueError):
    """Raised by a `make` when valid parameters cannot work for this robot (a gap too wide for the walls)."""


@dataclass(frozen=True)
class Generator:
    name: str
    description: str
    params_type: type
    make: Callable[[Any, np.random.Generator, float], dict[str, Any]]  # (params, rng, footprint radius) -> data


def _help(text: str) -> Any:
    return {"help": text}


def _in_range(name: str, value: float, lo: float, hi: float) -> None:
    if not lo <= value <= hi:
        raise ValueError(f"{name} must be from {lo:g} to {hi:g}, got {value!r}")


# --- parameters ---------------------------------------------------------------------------------


@dataclass(frozen=True)
class CylinderParams:
    density: float = field(default=0.10, metadata=_help("share of the field's area the cylinders cover (0 to 0.35)"))
    min_radius_m: float = field(default=0.2, metadata=_help("smallest cylinder radius, m"))
    max_radius_m: float = field(default=0.5, metadata=_help("largest cylinder radius, m (radii drawn uniformly)"))
    length_m: float = field(default=10.0, metadata=_help("field length along x, m; the goal is at (length_m, 0)"))
    width_m: float = field(default=6.0, metadata=_help("field width across, m, centred on the start-goal line"))

    def __post_init__(self) -> None:
        _in_range("density", self.density, 0.0, 0.35)
        _in_range("min_radius_m", self.min_radius_m, 0.05, 2.0)
        _in_range("max_radius_m", self.max_radius_m, self.min_radius_m, 2.0)
        _in_range("length_m", self.length_m, 2.0, 40.0)
        _in_range("width_m", self.width_m, 1.0, 40.0)
        if 2 * self.max_radius_m >= min(self.length_m, self.width_m):
            raise ValueError(f"max_radius_m={self.max_radius_m!r}: a cylinder must fit inside the "
                             f"{self.length_m:g} x {self.width_m:g} m field")
        mean_area = math.pi * (self.min_radius_m ** 2 + self.min_radius_m * self.max_radius_m
                               + self.max_radius_m ** 2) / 3
        expected = self.density * self.length_m * self.width_m / mean_area
        if expected > MAX_CYLINDERS:
            raise ValueError(f"density {self.density!r} of a {self.length_m:g} x {self.width_m:g} m field needs about "
                             f"{expected:.0f} cylinders, more than {MAX_CYLINDERS} (the solvability check grows as "
                             "the square); lower density or the field size, or raise the radii")


@dataclass(frozen=True)
class BoxParams:
    density: float = field(default=0.10, metadata=_help("share of the field's area the boxes cover (0 to 0.3)"))
    min_size_m: float = field(default=0.3, metadata=_help("shortest box side, m"))
    max_size_m: float = field(default=1.0, metadata=_help("longest box side, m (each side drawn uniformly)"))
    length_m: float = field(default=10.0, metadata=_help("field length along x, m; the goal is at (length_m, 0)"))
    width_m: float = field(default=6.0, metadata=_help("field width across, m, centred on the start-goal line"))

    def __post_init__(self) -> None:
        _in_range("density", self.density, 0.0, 0.3)
        _in_range("min_size_m", self.min_size_m, 0.05, 3.0)
        _in_range("max_size_m", self.max_size_m, self.min_size_m, 3.0)
        _in_range("length_m", self.length_m, 2.0, 40.0)
        _in_range("width_m", self.width_m, 1.0, 40.0)
        if self.max_size_m * math.sqrt(2) >= min(self.length_m, self.width_m):
            raise ValueError(f"max_size_m={self.max_size_m!r}: a box turned any way must fit inside the "
                             f"{self.length_m:g} x {self.width_m:g} m field")
        mean_area = ((self.min_size_m + self.max_size_m) / 2) ** 2
        expected = self.density * self.length_m * self.width_m / mean_area
        if expected > MAX_BOXES:
            raise ValueError(f"density {self.density!r} of a {self.length_m:g} x {self.width_m:g} m field needs about "
                             f"{expected:.0f} boxes, more than {MAX_BOXES} (the solvability check grows as the "
                             "square); lower density or the field size, or raise the sizes")


@dataclass(frozen=True)
class WallParams:
    walls: int = field(default=3, metadata=_help(f"walls across the way from start to goal (1 to {MAX_WALLS})"))
    gap_margin_m: float = field(default=0.3, metadata=_help(
        "each wall's one gap is the robot's footprint diameter plus this, m"))
    thickness_m: float = field(default=0.2, metadata=_help("wall thickness along x, m"))
    spacing_m: float = field(default=3.0, metadata=_help("distance start-wall, wall-wall and wall-goal along x, m"))
    width_m: float = field(default=6.0, metadata=_help("wall length across, m: also the height of the bounds"))

    def __post_init__(self) -> None:
        _in_range("walls", self.walls, 1, MAX_WALLS)
        _in_range("gap_margin_m", self.gap_margin_m, 0.05, 5.0)
        _in_range("thickness_m", self.thickness_m, 0.05, 1.0)
        _in_range("spacing_m", self.spacing_m, 1.0, 10.0)
        _in_range("width_m", self.width_m, 2.0, 40.0)


@dataclass(frozen=True)
class TrapParams:
    traps: int = field(default=3, metadata=_help(f"U-traps between start and goal (1 to {MAX_TRAPS})"))
    size_m: float = field(default=1.5, metadata=_help("inner width and depth of each U, m"))
    thickness_m: float = field(default=0.15, metadata=_help("wall thickness of the U, m"))
    length_m: float = field(default=12.0, metadata=_help("field length along x, m; the goal is at (length_m, 0)"))
    width_m: float = field(default=6.0, metadata=_help("field width across, m, centred on the start-goal line"))

    def __post_init__(self) -> None:
        _in_range("traps", self.traps, 1, MAX_TRAPS)
        _in_range("size_m", self.size_m, 0.3, 5.0)
        _in_range("thickness_m", self.thickness_m, 0.05, 1.0)
        _in_range("length_m", self.length_m, 2.0, 40.0)
        _in_range("width_m", self.width_m, 2.0, 40.0)
        reach = 2 * _trap_radius(self)
        if reach >= min(self.length_m, self.width_m):
            raise ValueError(f"size_m={self.size_m!r}, thickness_m={self.thickness_m!r}: a trap turned any way "
                             f"({reach:.2f} m across) must fit inside the {self.length_m:g} x {self.width_m:g} m field")


@dataclass(frozen=True)
class CrossingParams:
    movers: int = field(default=8, metadata=_help(f"cylinders moving across the start-goal line (1 to {MAX_MOVERS})"))
    radius_m: float = field(default=0.3, metadata=_help("their radius, m"))
    min_speed_m_s: float = field(default=0.5, metadata=_help("slowest mover, m/s (speeds drawn uniformly)"))
    max_speed_m_s: float = field(default=1.5, metadata=_help("fastest mover, m/s"))
    length_m: float = field(default=12.0, metadata=_help("field length along x, m; the goal is at (length_m, 0)"))
    width_m: float = field(default=8.0, metadata=_help("field width across, m: the movers go from side to side"))

    def __post_init__(self) -> None:
        _check_movers(self)
        _in_range("width_m", self.width_m, 4 * self.radius_m + 1.0, 40.0)


@dataclass(frozen=True)
class MixedParams(CrossingParams):
    movers: int = field(default=5, metadata=_help(f"cylinders moving across the start-goal line (1 to {MAX_MOVERS})"))
    density: float = field(default=0.06, metadata=_help("share of the field's area static cylinders cover (0 to 0.2)"))
    min_radius_m: float = field(default=0.2, metadata=_help("smallest static cylinder radius, m"))
    max_radius_m: float = field(default=0.5, metadata=_help("largest static cylinder radius, m"))

    def __post_init__(self) -> None:
        super().__post_init__()
        _in_range("density", self.density, 0.0, 0.2)
        _in_range("min_radius_m", self.min_radius_m, 0.05, 2.0)
        _in_range("max_radius_m", self.max_radius_m, self.min_radius_m, 2.0)
        CylinderParams(density=self.density, min_radius_m=self.min_radius_m, max_radius_m=self.max_radius_m,
                       length_m=self.length_m, width_m=self.width_m)  # the static field's own checks


@dataclass(frozen=True)
class WanderParams:
    movers: int = field(default=20, metadata=_help(f"cylinders wandering the field (1 to {MAX_MOVERS})"))
    radius_m: float = field(default=0.5, metadata=_help("their radius, m"))
    min_speed_m_s: float = field(default=0.5, metadata=_help("slowest leg, m/s (each leg's speed drawn uniformly)"))
    max_speed_m_s: float = field(default=1.95, metadata=_help("fastest leg, m/s"))
    waypoints: int = field(default=11, metadata=_help("keyframes of a mover's loop, the first at t = 0 (3 to 30)"))
    length_m: float = field(default=20.0, metadata=_help("field length along x, m: it starts 1 m past the start; "
                                                          "the goal is at (length_m, 0)"))
    width_m: float = field(default=20.0, metadata=_help("field width across, m, centred on the start-goal line"))

    def __post_init__(self) -> None:
        _check_movers(self)
        _in_range("waypoints", self.waypoints, 3, 30)
        _in_range("width_m", self.width_m, 4.0, 40.0)


def _check_movers(p: CrossingParams | WanderParams) -> None:
    """The checks the moving kinds share: count, radius, speeds, length."""
    _in_range("movers", p.movers, 1, MAX_MOVERS)
    _in_range("radius_m", p.radius_m, 0.05, 1.0)
    _in_range("min_speed_m_s", p.min_speed_m_s, 0.05, 5.0)
    _in_range("max_speed_m_s", p.max_speed_m_s, p.min_speed_m_s, 5.0)
    _in_range("length_m", p.length_m, 6.0, 40.0)


def _trap_radius(p: TrapParams) -> float:
    """Radius of the circle about the cavity's centre that holds the whole U, at any angle."""
    return (p.size_m / 2 + p.thickness_m) * math.sqrt(2)


# --- shared layout --------------------------------------------------------------------------------


def _world(description: str, length_m: float, bounds: Sequence[float], obstacles: list[dict[str, Any]]) -> dict:
    """World data with the fixed layout; `name` is a placeholder that generate replaces."""
    return {"name": "generated", "description": description, "bounds": [float(b) for b in bounds],
            "start": [0.0, 0.0], "start_yaw": 0.0, "goal": [float(length_m), 0.0], "obstacles": obstacles}


def _field_bounds(length_m: float, width_m: float) -> tuple[float, float, float, float]:
    m = BOUNDS_MARGIN_M
    return (-m, -width_m / 2 - m, length_m + m, width_m / 2 + m)


def _box(x: float, y: float, sx: float, sy: float, yaw: float) -> dict[str, Any]:
    return {"type": "box", "xy": [float(x), float(y)], "size": [float(sx), float(sy)], "yaw": float(yaw),
            "height": DEFAULT_OBSTACLE_HEIGHT_M}


def _first(mask: np.ndarray) -> int:
    """Index of the first True, or DrawRejected when there is none."""
    hits = np.flatnonzero(mask)
    if len(hits) == 0:
        raise DrawRejected
    return int(hits[0])


def _overlaps(corners: np.ndarray, others: np.ndarray) -> np.ndarray:
    """Separating-axis test of one rectangle (4, 2) against many (n, 4, 2): which ones it meets."""
    if len(others) == 0:
        return np.zeros(0, bool)
    edges = np.concatenate([np.repeat((corners[[1, 2]] - corners[[0, 1]])[None], len(others), axis=0),
                            others[:, [1, 2]] - others[:, [0, 1]]], axis=1)  # (n, 4, 2): two edge directions each
    own = np.einsum("nkd,cd->nkc", edges, corners)
    theirs = np.einsum("nkd,ncd->nkc", edges, others)
    apart = (own.max(-1) < theirs.min(-1)) | (theirs.max(-1) < own.min(-1))
    return ~apart.any(-1)


# --- the kinds ------------------------------------------------------------------------------------


def make_cylinders(p: CylinderParams, rng: np.random.Generator, footprint_radius_m: float) -> dict[str, Any]:
    """Non-overlapping cylinders inside the field until they cover `density` of its area."""
    ends = np.array([[0.0, 0.0], [p.length_m, 0.0]])
    keep = footprint_radius_m + CLEARANCE_M
    target = p.density * p.length_m * p.width_m
    centres = np.zeros((0, 2))
    radii = np.zeros(0)
    covered = 0.0
    while covered < target:
        r = float(rng.uniform(p.min_radius_m, p.max_radius_m))
        xy = np.column_stack([rng.uniform(r, p.length_m - r, PLACEMENT_TRIES),
                              rng.uniform(-p.width_m / 2 + r, p.width_m / 2 - r, PLACEMENT_TRIES)])
        clear = np.linalg.norm(xy[:, None] - ends[None], axis=2).min(axis=1) >= r + keep
        apart = (np.linalg.norm(xy[:, None] - centres[None], axis=2) >= r + radii[None]).all(axis=1)
        k = _first(clear & apart)
        centres = np.vstack([centres, xy[k]])
        radii = np.append(radii, r)
        covered += math.pi * r * r
        if len(radii) > OVERSHOOT * MAX_CYLINDERS:
            raise DrawRejected
    obstacles = [{"type": "cylinder", "xy": [float(x), float(y)], "radius": float(r),
                  "height": DEFAULT_OBSTACLE_HEIGHT_M} for (x, y), r in zip(centres, radii)]
    share = covered / (p.length_m * p.width_m)
    description = (f"Generated: {len(obstacles)} cylinders of radius {p.min_radius_m:g}-{p.max_radius_m:g} m covering "
                   f"{share:.1%} of a {p.length_m:g} x {p.width_m:g} m field between start and goal.")
    return _world(description, p.length_m, _field_bounds(p.length_m, p.width_m), obstacles)


def make_boxes(p: BoxParams, rng: np.random.Generator, footprint_radius_m: float) -> dict[str, Any]:
    """Non-overlapping boxes of random sides and yaw inside the field until they cover `density` of it."""
    ends = np.array([[0.0, 0.0], [p.length_m, 0.0]])
    keep = footprint_radius_m + CLEARANCE_M
    target = p.density * p.length_m * p.width_m
    placed: list[np.ndarray] = []
    obstacles: list[dict[str, Any]] = []
    covered = 0.0
    while covered < target:
        size = rng.uniform(p.min_size_m, p.max_size_m, 2)
        yaw = float(rng.uniform(0.0, math.pi))
        half = size / 2
        c, s = abs(math.cos(yaw)), abs(math.sin(yaw))
        reach = np.array([half[0] * c + half[1] * s, half[0] * s + half[1] * c])  # half extents of its AABB
        xy = np.column_stack([rng.uniform(reach[0], p.length_m - reach[0], PLACEMENT_TRIES),
                              rng.uniform(-p.width_m / 2 + reach[1], p.width_m / 2 - reach[1], PLACEMENT_TRIES)])
        local = in_box_frame(ends[None], xy[:, None], yaw)  # start and goal in each candidate's frame
        clear = box_distance(local, half).min(axis=1) >= keep
        others = np.array(placed).reshape(-1, 4, 2)
        for k in np.flatnonzero(clear):
            corners = Rectangle((float(xy[k][0]), float(xy[k][1])), (float(half[0]), float(half[1])), yaw).corners()
            if not _overlaps(corners, others).any():
                break
        else:
            raise DrawRejected
        placed.append(corners)
        obstacles.append(_box(xy[k][0], xy[k][1], size[0], size[1], yaw))
        covered += float(size[0] * size[1])
        if len(placed) > OVERSHOOT * MAX_BOXES:
            raise DrawRejected
    share = covered / (p.length_m * p.width_m)
    description = (f"Generated: {len(obstacles)} boxes, sides {p.min_size_m:g}-{p.max_size_m:g} m at random yaw, "
                   f"covering {share:.1%} of a {p.length_m:g} x {p.width_m:g} m field between start and goal.")
    return _world(description, p.length_m, _field_bounds(p.length_m, p.width_m), obstacles)


MIN_WALL_PIECE_M = 0.3  # a gap never reaches the bounds: the wall keeps at least this much on either side
WALL_OVERHANG_M = 0.05  # walls run this far past the bounds, so no sliver opens there when the file rounds


def wall_gap_m(p: WallParams, footprint_radius_m: float) -> float:
    """Width of every gap: the robot's footprint diameter plus the margin."""
    return 2 * footprint_radius_m + p.gap_margin_m


def make_walls(p: WallParams, rng: np.random.Generator, footprint_radius_m: float) -> dict[str, Any]:
    """Walls across the whole bounds at x = spacing, 2 spacing, ..., each two boxes around one random gap.

    The bounds' height is the walls' length: an episode ends when the robot leaves the bounds, and
    the solvability check fences them, so the only way on is through the gaps.
    """
    gap = wall_gap_m(p, footprint_radius_m)
    half = p.width_m / 2
    room = half - gap / 2 - MIN_WALL_PIECE_M  # how far from the axis a gap's centre may lie
    if room < 0:
        raise ParamsUnsuitable(f"width_m={p.width_m!r} is too narrow for a {gap:.2f} m gap (footprint diameter + "
                         f"gap_margin_m) and {MIN_WALL_PIECE_M} m of wall either side")
    if p.spacing_m - p.thickness_m < 2 * (footprint_radius_m + CLEARANCE_M):
        raise ParamsUnsuitable(f"spacing_m={p.spacing_m!r} leaves less than the footprint diameter + "
                         f"{2 * CLEARANCE_M:g} m between walls (thickness {p.thickness_m:g} m)")
    obstacles = []
    gaps = []
    for k in range(1, p.walls + 1):
        x = k * p.spacing_m
        y = float(rng.uniform(-room, room))
        low, high = y - gap / 2, y + gap / 2
        end = half + WALL_OVERHANG_M
        obstacles.append(_box(x, (-end + low) / 2, p.thickness_m, low + end, 0.0))
        obstacles.append(_box(x, (high + end) / 2, p.thickness_m, end - high, 0.0))
        gaps.append(f"{y:.2f}")
    length = (p.walls + 1) * p.spacing_m
    m = BOUNDS_MARGIN_M
    description = (f"Generated: {p.walls} walls {p.spacing_m:g} m apart across the {p.width_m:g} m bounds, each with "
                   f"one {gap:.2f} m gap, centred at y = {', '.join(gaps)} m.")
    return _world(description, length, (-m, -half, length + m, half), obstacles)


def trap_boxes(x: float, y: float, angle: float, size_m: float, thickness_m: float) -> list[dict[str, Any]]:
    """A U of three boxes around a size_m x size_m cavity centred at (x, y), open toward `angle`."""
    c, s = math.cos(angle), math.sin(angle)
    t = thickness_m
    parts = (((-size_m / 2 - t / 2, 0.0), (t, size_m + 2 * t)),  # the back, opposite the opening
             ((0.0, size_m / 2 + t / 2), (size_m, t)),  # the two sides
             ((0.0, -size_m / 2 - t / 2), (size_m, t)))
    return [_box(x + c * u - s * v, y + s * u + c * v, sx, sy, angle) for (u, v), (sx, sy) in parts]


def make_traps(p: TrapParams, rng: np.random.Generator, footprint_radius_m: float) -> dict[str, Any]:
    """U-traps inside the field at random places and opening angles, far enough apart to pass between."""
    ends = np.array([[0.0, 0.0], [p.length_m, 0.0]])
    reach = _trap_radius(p)
    keep = footprint_radius_m + CLEARANCE_M
    apart_m = 2 * reach + 2 * footprint_radius_m + CLEARANCE_M
    centres = np.zeros((0, 2))
    obstacles: list[dict[str, Any]] = []
    stated = []
    for _ in range(p.traps):
        angle = float(rng.uniform(-math.pi, math.pi))
        xy = np.column_stack([rng.uniform(reach, p.length_m - reach, PLACEMENT_TRIES),
                              rng.uniform(-p.width_m / 2 + reach, p.width_m / 2 - reach, PLACEMENT_TRIES)])
        clear = np.linalg.norm(xy[:, None] - ends[None], axis=2).min(axis=1) >= reach + keep
        apart = (np.linalg.norm(xy[:, None] - centres[None], axis=2) >= apart_m).all(axis=1)
        x, y = (float(v) for v in xy[_first(clear & apart)])
        centres = np.vstack([centres, [x, y]])
        obstacles.extend(trap_boxes(x, y, angle, p.size_m, p.thickness_m))
        stated.append(f"[{x:.3f}, {y:.3f}, {angle:.4f}]")
    description = (f"Generated: {p.traps} U-traps (three boxes each, inner {p.size_m:g} m, walls {p.thickness_m:g} m) "
                   f"in a {p.length_m:g} x {p.width_m:g} m field; cavity centre and opening angle "
                   f"(rad, 0 = +x) of each: {', '.join(stated)}.")
    return _world(description, p.length_m, _field_bounds(p.length_m, p.width_m), obstacles)


def _crossing_movers(p: CrossingParams, rng: np.random.Generator, footprint_radius_m: float,
                     statics: Sequence[tuple[float, float, float]] = ()) -> tuple[list[dict[str, Any]], list[str]]:
    """Cylinders going side to side across the start-goal line and back, each at its own speed and phase.

    A mover's path runs from one side of the field to the other (its two ends at their own x, so it may cross
    at a slant), never within the footprint + CLEARANCE_M of start or goal, nor through a static cylinder
    (`statics`: x, y, radius). It is a closed loop of linear keyframes started at a random point of it.
    """
    r = p.radius_m
    keep = footprint_radius_m + CLEARANCE_M + r
    ends = np.array([[0.0, 0.0], [p.length_m, 0.0]])
    lo_x, hi_x = keep + 0.5, p.length_m - keep - 0.5
    side = p.width_m / 2 - r
    obstacles, stated = [], []
    for _ in range(p.movers):
        for _ in range(PLACEMENT_TRIES):
            xa, xb = (float(v) for v in rng.uniform(lo_x, hi_x, 2))
            speed = float(rng.uniform(p.min_speed_m_s, p.max_speed_m_s))
            phase = float(rng.uniform(0.01, 0.49)) + 0.5 * float(rng.uniform() < 0.5)  # of the loop; never an end
            a, b = np.array([xa, -side]), np.array([xb, side])
            if np.any(point_segment_distance(ends, a[None], b[None]) < keep):
                continue
            if statics and np.any(point_segment_distance(np.array([c[:2] for c in statics]), a[None], b[None])
                                  < np.array([c[2] for c in statics]) + r + 0.05):
                continue
            break
        else:
            raise DrawRejected
        if rng.uniform() < 0.5:
            a, b = b, a  # half of them start on the other side
        leg_s = float(np.linalg.norm(b - a)) / speed
        start = a + 2 * phase * (b - a) if phase < 0.5 else b + (2 * phase - 1) * (a - b)
        loop = [start, b, a, start] if phase < 0.5 else [start, a, b, start]
        times = np.cumsum([0.0, *(float(np.linalg.norm(q - p_)) / speed for p_, q in zip(loop, loop[1:]))])
        times[-1] = 2 * leg_s  # the loop's period, exactly
        keyframes = [[round(float(t), 6), round(float(x), 6), round(float(y), 6)] for t, (x, y) in zip(times, loop)]
        obstacles.append({"type": "cylinder", "radius": float(r), "height": DEFAULT_OBSTACLE_HEIGHT_M,
                          "motion": {"keyframes": keyframes, "interpolation": "linear", "repeat": "loop"}})
        stated.append(f"{speed:.2f}")
    return obstacles, stated


def make_crossing(p: CrossingParams, rng: np.random.Generator, footprint_radius_m: float) -> dict[str, Any]:
    movers, speeds = _crossing_movers(p, rng, footprint_radius_m)
    description = (f"Generated: {p.movers} cylinders of radius {p.radius_m:g} m crossing a {p.length_m:g} x "
                   f"{p.width_m:g} m field from side to side and back at constant speeds (m/s: {', '.join(speeds)}), "
                   "each from a random point of its loop. Movers pass through one another.")
    return _world(description, p.length_m, _field_bounds(p.length_m, p.width_m), movers)


def make_mixed(p: MixedParams, rng: np.random.Generator, footprint_radius_m: float) -> dict[str, Any]:
    field_params = CylinderParams(density=p.density, min_radius_m=p.min_radius_m, max_radius_m=p.max_radius_m,
                                  length_m=p.length_m, width_m=p.width_m)
    statics = make_cylinders(field_params, rng, footprint_radius_m)["obstacles"] if p.density > 0 else []
    circles = [(o["xy"][0], o["xy"][1], o["radius"]) for o in statics]
    movers, speeds = _crossing_movers(p, rng, footprint_radius_m, circles)
    description = (f"Generated: {len(statics)} static cylinders of radius {p.min_radius_m:g}-{p.max_radius_m:g} m "
                   f"({p.density:.0%} of a {p.length_m:g} x {p.width_m:g} m field), and {p.movers} cylinders of "
                   f"radius {p.radius_m:g} m crossing it from side to side and back, never through a static one "
                   f"(m/s: {', '.join(speeds)}).")
    return _world(description, p.length_m, _field_bounds(p.length_m, p.width_m), statics + movers)


WANDER_MIN_LEG_M = 1.0  # a leg between waypoints is at least this long: shorter ones make the spline's speed jump
WANDER_OVERSHOOT_M = 0.5  # the spline may swing this far outside the field (the bounds' margin is wider)


def _wander_field(p: WanderParams) -> tuple[float, float, float, float]:
    """The box the movers' centres are drawn in: from 1 m past the start to 1 m past the goal, as
    DynaBARN's field lies from 1 m past its start to 1 m behind its goal."""
    r = p.radius_m
    return (1.0 + r, -p.width_m / 2 + r, p.length_m + 1.0 - r, p.width_m / 2 - r)


def _wander_mover(p: WanderParams, rng: np.random.Generator, keep: np.ndarray, keep_m: float) -> dict[str, Any]:
    """One mover's loop: random waypoints in the field, each leg at its own speed, on Gazebo's spline; at the
    end of its period it starts again from its first waypoint (a jump, as most of DynaBARN's do). Drawn again
    while its spline leaves the field by more than WANDER_OVERSHOOT_M or it comes within keep_m of a point of
    `keep` (start, goal) in the first MOVER_CLEAR_S."""
    xmin, ymin, xmax, ymax = _wander_field(p)
    for _ in range(PLACEMENT_TRIES):
        points = [rng.uniform((xmin, ymin), (xmax, ymax))]
        while len(points) < p.waypoints:
            q = rng.uniform((xmin, ymin), (xmax, ymax))
            if np.linalg.norm(q - points[-1]) >= WANDER_MIN_LEG_M:
                points.append(q)
        legs = np.linalg.norm(np.diff(points, axis=0), axis=1)
        times = np.concatenate([[0.0], np.cumsum(legs / rng.uniform(p.min_speed_m_s, p.max_speed_m_s, len(legs)))])
        keyframes = [[round(float(t), 6), round(float(x), 6), round(float(y), 6)] for t, (x, y) in zip(times, points)]
        motion = Keyframes(tuple(k[0] for k in keyframes), tuple((k[1], k[2]) for k in keyframes), "spline", "loop")
        path = motion.path_points(motion.period_s)
        o = WANDER_OVERSHOOT_M
        if np.any((path < (xmin - o, ymin - o)) | (path > (xmax + o, ymax + o))):
            continue
        early = np.array([motion.position(float(t)) for t in np.arange(0.0, MOVER_CLEAR_S + 1e-9, 0.05)])
        if np.any(np.linalg.norm(early[:, None] - keep[None], axis=2) < keep_m + 1e-3):
            continue
        return {"type": "cylinder", "radius": float(p.radius_m), "height": DEFAULT_OBSTACLE_HEIGHT_M,
                "motion": {"keyframes": keyframes, "interpolation": "spline", "repeat": "loop"}}
    raise DrawRejected


def make_wander(p: WanderParams, rng: np.random.Generator, footprint_radius_m: float) -> dict[str, Any]:
    keep = np.array([[0.0, 0.0], [p.length_m, 0.0]])
    movers = [_wander_mover(p, rng, keep, footprint_radius_m + CLEARANCE_M + p.radius_m) for _ in range(p.movers)]
    description = (f"Generated: {p.movers} cylinders of radius {p.radius_m:g} m wandering a {p.length_m:g} x "
                   f"{p.width_m:g} m field 1 m past the start, each through {p.waypoints} random waypoints on "
                   f"Gazebo's spline, each leg at a speed drawn from {p.min_speed_m_s:g}-{p.max_speed_m_s:g} m/s, "
                   "starting again from its first waypoint when its loop ends, as DynaBARN's movers do. Movers "
                   "pass through one another.")
    half = p.width_m / 2 + BOUNDS_MARGIN_M
    return _world(description, p.length_m, (-BOUNDS_MARGIN_M, -half, p.length_m + 1.0 + BOUNDS_MARGIN_M, half),
                  movers)


def generator_registry() -> Registry[Generator]:
    """The world kinds by name (a fresh registry: no import-time state)."""
    kinds: Registry[Generator] = Registry("generator")
    kinds.add("cylinders", Generator("cylinders", "a random field of cylinders between start and goal",
                                     CylinderParams, make_cylinders))
    kinds.add("boxes", Generator("boxes", "rotated boxes of mixed sizes between start and goal",
                                 BoxParams, make_boxes))
    kinds.add("walls", Generator("walls", "walls across the way, each with one gap a little wider than the robot",
                                 WallParams, make_walls))
    kinds.add("traps", Generator("traps", "U-traps of three boxes opening at random angles between start and goal",
                                 TrapParams, make_traps))
    kinds.add("crossing", Generator("crossing", "cylinders moving across the start-goal line at seeded speeds and "
                                    "phases", CrossingParams, make_crossing))
    kinds.add("mixed", Generator("mixed", "static cylinders and cylinders moving across the way", MixedParams,
                                 make_mixed))
    kinds.add("wander", Generator("wander", "cylinders wandering a field through random waypoints on a spline, "
                                  "as DynaBARN's do", WanderParams, make_wander))
    return kinds


# --- checking and writing ---------------------------------------------------------------------------


def bounded_shortest_path(world: World, footprint_radius_m: float) -> ShortestPath:
    """The exact shortest path for the footprint that keeps the robot's centre inside the bounds.

    shortest_path ignores bounds, but an episode ends when the robot's centre leaves them: walls just
    outside them (`bound_walls`) keep the path inside and stop it going round a wall's end.
    """
    fence = [GrownShape(wall, footprint_radius_m) for wall in bound_walls(world.bounds, footprint_radius_m)]
    grown = list(grown_shapes(world, footprint_radius_m)) + fence
    return shortest_path(world.start, world.goal, grown)


def _lookup(kind: str) -> Generator:
    try:
        return generator_registry().get(kind)
    except KeyError as exc:
        raise UsageError(str(exc.args[0])) from None


def describe_params(kind: str) -> str:
    """`name=default  meaning` lines of a kind's parameters, for --help."""
    params = fields(_lookup(kind).params_type)
    pairs = [(f"{f.name}={f.default!r}", f.metadata.get("help", "")) for f in params]
    width = max(len(left) for left, _ in pairs)
    return "\n".join(f"{left:<{width}}  {meaning}" for left, meaning in pairs)


def _whole(value: Any) -> bool:
    return isinstance(value, (int, np.integer)) and not isinstance(value, bool)


def _params_text(params: Any) -> str:
    return " ".join(f"{k}={v!r}" for k, v in params_dict(params).items())


def _write_checked(path: Path, text: str, footprint_radius_m: float, robot: str) -> bool:
    """Write `text` to `path` atomically if it is a valid world the robot can solve; False if it cannot."""
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.stem}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(text)
        world = load_world(tmp)
        check_placement(world, footprint_radius_m, robot)
        if world.movers and _mover_near_ends(world, footprint_radius_m + CLEARANCE_M):
            return False
        length = bounded_shortest_path(world, footprint_radius_m).length_m
        if math.isnan(length):
            raise UsageError(f"{path.name}: too many obstacles for the exact solvability check")
        if math.isinf(length):
            return False
        os.replace(tmp, path)
        return True
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def _mover_near_ends(world: World, keep_m: float) -> bool:
    """Whether a mover comes within keep_m of the start or the goal in the first MOVER_CLEAR_S."""
    ends = np.array([world.start, world.goal])
    for t in np.arange(0.0, MOVER_CLEAR_S + 1e-9, 0.05):
        placed = shapes_at(world, float(t))
        for i in world.movers:
            if np.any(GrownShape(placed[i], keep_m).signed_distance(ends) < 0):
                return True
    return False


def _mark_unmapped(obstacles: list[dict[str, Any]], fraction: float, rng: np.random.Generator) -> None:
    count = min(len(obstacles), max(1, round(fraction * len(obstacles))))
    for j in sorted(rng.choice(len(obstacles), size=count, replace=False).tolist()):
        obstacles[j]["in_map"] = False


def generate(kind: str, count: int, seed: int, robot: str, out_dir: Path,
             assignments: Sequence[str] = (), unmapped: float = 0.0) -> list[Path]:
    """Write `count` solvable worlds `{kind}-{seed}-{i:03d}.yaml` into out_dir; their paths in order.

    `unmapped`: this fraction of each world's obstacles (rounded, at least one where the fraction is above 0)
    is marked `in_map: false`, drawn apart from the world itself, so the obstacles are those of the same world
    without it (the name gains `-u` and the percentage)."""
    gen = _lookup(kind)
    if not 0.0 <= unmapped <= 1.0 or not math.isfinite(unmapped):
        raise UsageError(f"--unmapped must be a fraction from 0 to 1, got {unmapped!r}")
    if not _whole(count) or not 1 <= count <= MAX_COUNT:
        raise UsageError(f"count must be a whole number from 1 to {MAX_COUNT}, got {count!r}")
    if not _whole(seed) or seed < 0:
        raise UsageError(f"seed must be a whole number >= 0, got {seed!r}")
    spec = get_robot(robot)
    radius = spec.footprint_radius_m
    try:
        given = [assignments] if isinstance(assignments, str) else list(assignments)
        params = parse_params(gen.params_type, given, kind, owner="generator")
    except ParamError as exc:
        message = str(exc)
        raise UsageError(message if repr(kind) in message else f"generator {kind!r}: {message}") from None
    described = _params_text(params)
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise UsageError(f"output folder {out} is an existing file")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UsageError(f"cannot create the output folder {out}: {exc.strerror}") from None

    paths = []
    for i in range(count):
        name = f"{kind}-{seed}-{i:03d}" + (f"-u{round(100 * unmapped)}" if unmapped > 0 else "")
        header = (f"Generated by testbed.scenario.generators: kind {kind}, seed {seed}, world index {i}, robot "
                  f"{robot} (footprint radius {radius:g} m).\nParameters: {described}\n"
                  f"World i draws from numpy default_rng([seed, i]): the same kind, parameters, robot, seed and "
                  f"index give this file byte for byte.")
        if unmapped > 0:
            header += (f"\nUnmapped: {unmapped:g} of the obstacles are marked in_map: false (in the world, not in "
                       f"the map a planner is given), drawn from default_rng([seed, i, 1]).")
        rng = np.random.default_rng([seed, i])
        path = out / f"{name}.yaml"
        for _ in range(MAX_ATTEMPTS):
            try:
                data = gen.make(params, rng, radius)
            except DrawRejected:
                continue
            except ParamsUnsuitable as exc:
                raise UsageError(f"generator {kind!r} for robot {robot!r}: {exc}") from None
            data["name"] = name
            if unmapped > 0:
                _mark_unmapped(data["obstacles"], unmapped, np.random.default_rng([seed, i, 1]))
            try:
                written = _write_checked(path, dump_world(data, header=header), radius, robot)
            except OSError as exc:
                raise UsageError(f"cannot write {path}: {exc.strerror or exc}") from None
            if written:
                break
        else:
            raise UsageError(f"generator {kind!r} ({described}), robot {robot!r}, seed {seed}: could not make a "
                             f"solvable world in {MAX_ATTEMPTS} attempts (world {i}); lower the density or the "
                             "obstacle count, or widen the field")
        paths.append(path)
    return paths
