"""A world's obstacles as planar shapes: for placement checks, the optimum and the point-mass model.

Where obstacles move, `world_shapes` is every obstacle where it is at t = 0 and `shapes_at` where it is at
any time; the optimum, the map a planner is given and a world's solvability are the static part's.
"""

from __future__ import annotations

import numpy as np

from planners.geometry import GrownShape, Shape
from testbed.errors import WorldError
from testbed.scenario.motion import moved
from testbed.scenario.world import World


def world_shapes(world: World) -> tuple[Shape, ...]:
    shapes = []
    for i, obstacle in enumerate(world.obstacles):
        try:
            shapes.append(obstacle.shape())
        except WorldError as exc:  # a URDF's own problem, told as the world file's field
            raise WorldError(world.source, f"obstacles[{i}].path", f"{exc.source}: {exc.problem}") from None
    return tuple(shapes)


def shapes_at(world: World, time_s: float, shapes: tuple[Shape, ...] | None = None) -> tuple[Shape, ...]:
    """Every obstacle's shape where it is at `time_s` (`shapes`: `world_shapes(world)`, when the caller has them)."""
    shapes = world_shapes(world) if shapes is None else shapes
    if not world.motions:
        return shapes
    placed = list(shapes)
    for i in world.movers:
        (x0, y0), (x, y) = world.obstacles[i].xy, world.obstacle_xy(i, time_s)
        placed[i] = moved(shapes[i], x - x0, y - y0)
    return tuple(placed)


def static_shapes(world: World) -> tuple[Shape, ...]:
    """The shapes of the obstacles that stand still."""
    moving = set(world.movers)
    return tuple(s for i, s in enumerate(world_shapes(world)) if i not in moving)


def mapped_shapes(world: World) -> tuple[Shape, ...]:
    """The shapes of the obstacles in the world's map: what a planner with map=known is given (never a mover)."""
    moving = set(world.movers)
    return tuple(s for i, s in enumerate(world_shapes(world)) if i not in world.unmapped and i not in moving)


def grown_shapes(world: World, margin_m: float) -> tuple[GrownShape, ...]:
    """The static obstacles grown by a margin: what the optimum and a world's solvability are computed on."""
    return tuple(GrownShape(s, margin_m) for s in static_shapes(world))


PLACEMENT_WINDOW_S = 3.0  # a mover must keep off the start this long: the robot is still there
PLACEMENT_STEP_S = 0.05


def check_placement(world: World, footprint_radius_m: float, robot_name: str) -> None:
    """Start and goal must lie outside every static obstacle grown by the robot's footprint radius, and the
    start outside every mover so grown for the first PLACEMENT_WINDOW_S of the episode."""
    shapes = world_shapes(world)
    moving = set(world.movers)
    for field, point in (("start", world.start), ("goal", world.goal)):
        for i, shape in enumerate(shapes):
            if i in moving:
                continue
            distance = float(GrownShape(shape, footprint_radius_m).signed_distance(np.array(point)))
            if distance < 0:
                raise WorldError(
                    world.source, field,
                    f"{list(point)} is inside obstacles[{i}] grown by the {robot_name} robot's footprint "
                    f"radius {footprint_radius_m} m (by {-distance:.3f} m)",
                )
    movers = sorted(moving)
    if not movers:
        return
    times_s = np.arange(round(PLACEMENT_WINDOW_S / PLACEMENT_STEP_S) + 1) * PLACEMENT_STEP_S
    start = np.array(world.start, dtype=float)
    # Each mover's shape where it stands at each instant, against the start: the start moved the other way
    # against the shape where it stands at t = 0, every instant at once.
    distances = np.empty((len(times_s), len(movers)))
    for k, i in enumerate(movers):
        x0, y0 = world.obstacles[i].xy
        displaced = np.array([world.obstacle_xy(i, float(t)) for t in times_s], dtype=float) - (x0, y0)
        distances[:, k] = GrownShape(shapes[i], footprint_radius_m).signed_distance(start - displaced)
    onto = np.argwhere(distances < 0)  # (instant, mover) pairs in time order, movers in order at each instant
    if len(onto):
        step, k = onto[0]
        time_s, i, distance = float(times_s[step]), movers[k], float(distances[step, k])
        raise WorldError(
            world.source, f"obstacles[{i}].motion",
            f"comes onto the start {list(world.start)} at t = {time_s:.2f} s (within {robot_name}'s "
            f"footprint radius {footprint_radius_m} m, by {-distance:.3f} m): a mover must keep off the "
            f"start for the first {PLACEMENT_WINDOW_S:g} s",
        )
