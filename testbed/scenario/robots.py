"""Robot descriptions: what the physics loads and what planners may know of the robot.

Geometry figures here are taken from each robot's URDF (tests/test_robots.py measures
them in PyBullet and checks they agree), so no planner carries its own constants.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from importlib.metadata import entry_points
from importlib.resources import files
from pathlib import Path

from planners.base import RobotLimits
from planners.registry import Registry
from testbed.errors import UsageError

NAME_PATTERN = re.compile(r"[a-z0-9][a-z0-9_-]{0,39}")


@dataclass(frozen=True)
class LidarSpec:
    ray_count: int
    fov_rad: float
    range_m: float
    mount_height_m: float
    noise_std_m: float


@dataclass(frozen=True)
class RobotSpec:
    name: str
    description: str
    urdf: str  # a path inside pybullet_data, an absolute path, or 'package:<file>' for one of ours
    left_wheel_joints: tuple[str, ...]
    right_wheel_joints: tuple[str, ...]
    wheel_radius_m: float
    track_width_m: float  # distance between left and right wheel centres
    footprint_radius_m: float  # circumscribed radius of all collision shapes, about the base
    max_speed_m_s: float
    max_yaw_rate_rad_s: float
    wheel_torque_limit_nm: float
    spawn_height_m: float  # base origin height at which the wheels just touch the ground
    lidar: LidarSpec
    # Friction along each wheel's axle, as a fraction of rolling-direction friction. PyBullet's
    # point contacts otherwise hold a 4-wheel skid-steer base nearly rigid in slow turns (0.5 rad/s
    # commanded gave 0.12 rad/s); at 0.2 it turns at 0.72-0.94 of the command and still holds
    # 0.2 g of lateral grip (at 0.1 the compact skidded out of a 3 m curve at 2 m/s).
    wheel_lateral_friction_ratio: float = 0.2
    half_extents_m: tuple[float, float] | None = None  # footprint rectangle (half length, half width), if known
    max_accel_m_s2: float = 2.0  # the limits a planner plans with (the base itself reaches a command in ~0.1 s)
    max_yaw_accel_rad_s2: float = 6.0
    max_lateral_accel_m_s2: float = 1.5  # measured: the compact holds 0.2 g of lateral grip (see above)

    def limits(self) -> RobotLimits:
        """What a planner is told about the robot."""
        return RobotLimits(self.footprint_radius_m, self.max_speed_m_s, self.max_yaw_rate_rad_s,
                           half_extents_m=self.half_extents_m, max_accel_m_s2=self.max_accel_m_s2,
                           max_yaw_accel_rad_s2=self.max_yaw_accel_rad_s2,
                           max_lateral_accel_m_s2=self.max_lateral_accel_m_s2, track_width_m=self.track_width_m)

    def urdf_path(self) -> str:
        if self.urdf.startswith("package:"):
            return str(files("testbed.urdf") / self.urdf.removeprefix("package:"))
        if Path(self.urdf).is_absolute():
            return self.urdf
        import pybullet_data

        return str(Path(pybullet_data.getDataPath()) / self.urdf)

    @property
    def max_wheel_speed_rad_s(self) -> float:
        return self.max_speed_m_s / self.wheel_radius_m


def _build_robots() -> Registry[RobotSpec]:
    robots: Registry[RobotSpec] = Registry("robot")
    robots.add(
        "husky",
        RobotSpec(
            name="husky",
            description="Clearpath Husky from pybullet_data: 0.99 m x 0.68 m skid-steer, 1.0 m/s",
            urdf="husky/husky.urdf",
            left_wheel_joints=("front_left_wheel", "rear_left_wheel"),
            right_wheel_joints=("front_right_wheel", "rear_right_wheel"),
            wheel_radius_m=0.17775,
            track_width_m=0.5708,
            footprint_radius_m=0.62,
            max_speed_m_s=1.0,
            max_yaw_rate_rad_s=2.0,
            wheel_torque_limit_nm=40.0,
            spawn_height_m=0.15,
            lidar=LidarSpec(ray_count=360, fov_rad=6.283185307179586, range_m=10.0,
                            mount_height_m=0.5, noise_std_m=0.01),
            half_extents_m=(0.495, 0.34),
            max_accel_m_s2=1.5,
            max_yaw_accel_rad_s2=4.0,
        ),
    )
    robots.add(
        "compact",
        RobotSpec(
            name="compact",
            description="Jackal-sized 4-wheel skid-steer base: 0.51 m x 0.43 m, 2.0 m/s (ships with the project)",
            urdf="package:compact.urdf",
            left_wheel_joints=("front_left_wheel", "rear_left_wheel"),
            right_wheel_joints=("front_right_wheel", "rear_right_wheel"),
            wheel_radius_m=0.098,
            track_width_m=0.39,
            footprint_radius_m=0.34,
            max_speed_m_s=2.0,
            max_yaw_rate_rad_s=3.0,
            wheel_torque_limit_nm=12.0,
            spawn_height_m=0.10,
            lidar=LidarSpec(ray_count=720, fov_rad=4.71238898038469, range_m=30.0,
                            mount_height_m=0.35, noise_std_m=0.01),
            half_extents_m=(0.254, 0.215),
            max_accel_m_s2=3.0,
            max_yaw_accel_rad_s2=8.0,
        ),
    )
    return robots


ENTRY_POINT_GROUP = "testbed.robots"


def robot_registry() -> Registry[RobotSpec]:
    """The built-in robots and those of installed plugins (entry-point group `testbed.robots`:
    a callable returning RobotSpec objects; a plugin URDF path is absolute or inside pybullet_data)."""
    robots = _build_robots()
    for ep in entry_points(group=ENTRY_POINT_GROUP):
        try:
            specs = list(ep.load()())
        except Exception as exc:  # noqa: BLE001 - a broken plugin is named, not a traceback
            raise UsageError(f"robot plugin {ep.name} ({ep.value}): {type(exc).__name__}: {exc}") from None
        for spec in specs:
            if not isinstance(spec, RobotSpec) or not NAME_PATTERN.fullmatch(spec.name):
                raise UsageError(f"robot plugin {ep.name} ({ep.value}): gave {spec!r}, not a RobotSpec with a "
                                 "name of a-z, 0-9, '-', '_'")
            if spec.name in robots:
                raise UsageError(f"robot plugin {ep.name} ({ep.value}): robot {spec.name!r} is registered already")
            robots.add(spec.name, spec)
    return robots


def get_robot(name: str) -> RobotSpec:
    try:
        return robot_registry().get(name)
    except KeyError as exc:
        raise UsageError(str(exc.args[0])) from None
