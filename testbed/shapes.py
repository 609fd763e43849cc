"""The world's obstacles as planar shapes: for placement checks, baselines and the particle model.

A `urdf` obstacle is represented by the ground-plane box of its collision AABB, measured
in PyBullet at yaw 0 and then turned by its yaw: an over-approximation for non-box URDFs.
"""

from __future__ import annotations

import math
from functools import lru_cache
from pathlib import Path

import numpy as np

from planners.geometry import Circle, GrownShape, Rectangle, Shape
from testbed.bullet import direct_client, quiet_native_output
from testbed.errors import WorldError
from testbed.world import BoxObstacle, CylinderObstacle, Obstacle, UrdfObstacle, World


@lru_cache(maxsize=64)
def urdf_footprint(path: Path) -> tuple[tuple[float, float], tuple[float, float]]:
    """(centre offset, half extents) of a URDF's collision AABB in the plane, at the origin."""
    client = direct_client()
    try:
        with quiet_native_output():
            try:
                body = client.loadURDF(str(path), useFixedBase=True)
            except Exception:
                body = -1
            if body < 0:
                raise WorldError(path, "", "PyBullet cannot load this URDF file")
            lows, highs = [], []
            for link in range(-1, client.getNumJoints(body)):
                if client.getCollisionShapeData(body, link):
                    lo, hi = client.getAABB(body, link)
                    lows.append(lo)
                    highs.append(hi)
    finally:
        client.disconnect()
    if not lows:
        raise WorldError(path, "", "this URDF has no collision shape")
    lo = np.min(np.array(lows), axis=0)
    hi = np.max(np.array(highs), axis=0)
    centre = (float((lo[0] + hi[0]) / 2), float((lo[1] + hi[1]) / 2))
    half = (float((hi[0] - lo[0]) / 2), float((hi[1] - lo[1]) / 2))
    return centre, half


def obstacle_shape(obstacle: Obstacle) -> Shape:
    if isinstance(obstacle, CylinderObstacle):
        return Circle(obstacle.xy, obstacle.radius)
    if isinstance(obstacle, BoxObstacle):
        return Rectangle(obstacle.xy, (obstacle.size[0] / 2, obstacle.size[1] / 2), obstacle.yaw)
    if isinstance(obstacle, UrdfObstacle):
        (cx, cy), half = urdf_footprint(obstacle.path)
        c, s = math.cos(obstacle.yaw), math.sin(obstacle.yaw)
        centre = (obstacle.xy[0] + c * cx - s * cy, obstacle.xy[1] + s * cx + c * cy)
        return Rectangle(centre, half, obstacle.yaw)
    raise TypeError(f"unknown obstacle {obstacle!r}")


def world_shapes(world: World) -> tuple[Shape, ...]:
    shapes = []
    for i, obstacle in enumerate(world.obstacles):
        try:
            shapes.append(obstacle_shape(obstacle))
        except WorldError as exc:  # a URDF's own problem, told as the world file's field
            raise WorldError(world.source, f"obstacles[{i}].path", f"{exc.source}: {exc.problem}") from None
    return tuple(shapes)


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
