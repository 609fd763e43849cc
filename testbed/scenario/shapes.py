"""A world's obstacles as planar shapes: for placement checks, the optimum and the point-mass model."""

from __future__ import annotations

import numpy as np

from planners.geometry import GrownShape, Shape
from testbed.errors import WorldError
from testbed.scenario.world import World


def world_shapes(world: World) -> tuple[Shape, ...]:
    shapes = []
    for i, obstacle in enumerate(world.obstacles):
        try:
            shapes.append(obstacle.shape())
        except WorldError as exc:  # a URDF's own problem, told as the world file's field
            raise WorldError(world.source, f"obstacles[{i}].path", f"{exc.source}: {exc.problem}") from None
    return tuple(shapes)


def mapped_shapes(world: World) -> tuple[Shape, ...]:
    """The shapes of the obstacles in the world's map: what a planner with map=known is given."""
    return tuple(s for i, s in enumerate(world_shapes(world)) if i not in world.unmapped)


def grown_shapes(world: World, margin_m: float) -> tuple[GrownShape, ...]:
    return tuple(GrownShape(s, margin_m) for s in world_shapes(world))


def check_placement(world: World, footprint_radius_m: float, robot_name: str) -> None:
    """Start and goal must lie outside every obstacle grown by the robot's footprint radius."""
    shapes = world_shapes(world)
    for field, point in (("start", world.start), ("goal", world.goal)):
        for i, shape in enumerate(shapes):
            distance = float(GrownShape(shape, footprint_radius_m).signed_distance(np.array(point)))
            if distance < 0:
                raise WorldError(
                    world.source, field,
                    f"{list(point)} is inside obstacles[{i}] grown by the {robot_name} robot's footprint "
                    f"radius {footprint_radius_m} m (by {-distance:.3f} m)",
                )
