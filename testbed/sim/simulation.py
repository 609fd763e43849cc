"""The physics of one simulation, owned by one object: a private PyBullet DIRECT client.

The robot is placed once, by `loadURDF` at the start pose, and from then on moves only
because its wheel-joint motors (velocity control, torque-limited) push it over the ground.
Physics step: 1/240 s. Control (sensing + planner) runs at 20 Hz, every 12 physics steps.

Obstacles with a `motion` are kinematic: before every physics step each is put where its motion says it
is at that step's end (`resetBasePositionAndOrientation`; nothing pushes them), so the lidar, the contact
checks and the camera see them where they are at that instant. The episode's clock (`time_s`) starts at 0
when the simulation is built (the robot's settling onto its suspension happens before, movers at t = 0).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from functools import cached_property, lru_cache
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from planners.compiled import compiled
from testbed.errors import WorldError
from testbed.scenario.obstacles import Obstacle
from testbed.scenario.robots import RobotSpec
from testbed.scenario.world import World
from testbed.sim.bullet import direct_client, quiet_native_output
from testbed.sim.raycast import PlanarRayCaster

PHYSICS_DT_S = 1.0 / 240.0
CONTROL_DT_S = 1.0 / 20.0
GRAVITY_M_S2 = 9.81
CLEARANCE_QUERY_M = 2.0  # closest-point queries are exact up to this distance
MOVER_CHUNK_STEPS = 240  # physics steps of movers' positions worked out at once (a second at 240 Hz)
STANDING_STILL_M_S = 0.05  # a robot slower than this at a contact is standing still: never at fault
CONTACT_SLACK_M = 0.05  # the contact checks' bounds of reach count this much more than the speeds give


@dataclass(frozen=True)
class ContactWatch:
    """Where the contact queries of the next `steps` physics steps are made (`Simulation.contact_watch`): from
    its `first_step` (0-based) on, between the robot and `body` only, or all obstacles (None). Valid for those
    steps only: `Simulation.step` refuses it for any other count."""

    steps: int
    first_step: int = 0
    body: int | None = None


@dataclass(frozen=True)
class Contact:
    """The first touch of robot and obstacle in a step, with what each was doing (planar, world frame)."""

    obstacle: int  # index in the world's obstacles
    time_s: float
    robot_velocity_m_s: tuple[float, float]
    obstacle_velocity_m_s: tuple[float, float]  # (0, 0) for an obstacle that stands still
    normal: tuple[float, float]  # unit, from the robot towards the obstacle
    moving_obstacle: bool

    @property
    def by(self) -> str:
        """Who moved into whom: "robot" or "obstacle". A static obstacle never moves into anything; a robot
        standing still (under STANDING_STILL_M_S) never does; otherwise the one closing the gap faster along
        the contact normal (the robot on a tie), so a robot backing away from a mover is not at fault."""
        if not self.moving_obstacle:
            return "robot"
        if self._robot_still:
            return "obstacle"
        nx, ny = self.normal
        obstacle_closing = -(self.obstacle_velocity_m_s[0] * nx + self.obstacle_velocity_m_s[1] * ny)
        return "robot" if self._robot_closing_m_s >= obstacle_closing else "obstacle"

    @property
    def robot_motion(self) -> str:
        """What the robot was doing: "still" (under STANDING_STILL_M_S), "away" (its velocity opened the gap
        along the contact normal: backing or turning away), else "towards". A mover that hits a robot standing
        still or moving away is told apart from one that a robot failed to keep clear of."""
        if self._robot_still:
            return "still"
        return "away" if self._robot_closing_m_s < 0 else "towards"

    @property
    def _robot_still(self) -> bool:
        return math.hypot(*self.robot_velocity_m_s) < STANDING_STILL_M_S

    @property
    def _robot_closing_m_s(self) -> float:
        """The robot's speed towards the obstacle along the contact normal (negative: moving away)."""
        nx, ny = self.normal
        return self.robot_velocity_m_s[0] * nx + self.robot_velocity_m_s[1] * ny


@dataclass(frozen=True)
class Pose2D:
    x: float
    y: float
    yaw: float

    @property
    def xy(self) -> np.ndarray:
        return np.array([self.x, self.y])


@dataclass(frozen=True)
class LidarScan:
    """One sweep: angles in the robot frame, ranges (inf where nothing was hit), sensor pose."""

    origin: Pose2D
    angles_rad: np.ndarray
    ranges_m: np.ndarray
    max_range_m: float
    # The cosines and sines of the rays' world-frame angles, where the caster has them already (else computed).
    cast_directions: tuple[np.ndarray, np.ndarray] | None = field(default=None, repr=False, compare=False)

    @cached_property
    def directions(self) -> tuple[np.ndarray, np.ndarray]:
        """The cosine and sine of each ray's world-frame angle (computed once a scan)."""
        if self.cast_directions is not None:
            return self.cast_directions
        world_angles = self.angles_rad + self.origin.yaw
        return np.cos(world_angles), np.sin(world_angles)

    def hit_points(self) -> np.ndarray:
        """World-frame (x, y) of every ray that hit something, (M, 2): computed once a scan, one array for every
        caller (the segments are views of it), never to be written."""
        return self._hit_points

    @cached_property
    def spacing_rad(self) -> float:
        """The mean angle between neighbouring rays (0 for a single ray): np.mean(np.diff(angles)), without their
        wrappers' cost."""
        angles = self.angles_rad
        return float(np.add.reduce(angles[1:] - angles[:-1]) / (len(angles) - 1)) if len(angles) > 1 else 0.0

    @cached_property
    def full_circle(self) -> bool:
        """Do the rays go all the way round (no edge to the field of view)?"""
        angles = self.angles_rad
        return len(angles) > 1 and bool(abs(angles[-1] - angles[0] + self.spacing_rad - 2 * np.pi) < 1e-6)

    @cached_property
    def reach_m(self) -> np.ndarray:
        """How far each ray went: its range, or the maximum range where it hit nothing (computed once a scan)."""
        return np.where(np.isfinite(self.ranges_m), self.ranges_m, self.max_range_m)

    def ray_ends(self) -> np.ndarray:
        """World-frame (x, y) of each ray's end (R, 2): its hit, or where it reaches the maximum range; computed
        once a scan, never to be written."""
        return self._ray_ends

    @cached_property
    def _ray_ends(self) -> np.ndarray:
        cos_rays, sin_rays = self.directions
        ends = _kernels().ray_ends(self.reach_m, cos_rays, sin_rays, self.origin.x, self.origin.y)
        ends.flags.writeable = False  # one array for every caller
        return ends

    @cached_property
    def _hit_points(self) -> np.ndarray:
        # The ends of the rays that hit: a hit's end is its range along its ray, the same floats.
        return self._ray_ends[np.isfinite(self.ranges_m)]


def _ray_ends_loop(reach: np.ndarray, cos_rays: np.ndarray, sin_rays: np.ndarray, x: float, y: float) -> np.ndarray:
    """(x + r cos, y + r sin) of each ray's reach r: what numpy's `origin + reach[:, None] * np.column_stack(
    (cos, sin))` gave, without its arrays (`tests/test_sensing.py` holds it to that expression)."""
    out = np.empty((len(reach), 2))
    for i in range(len(reach)):
        out[i, 0], out[i, 1] = x + reach[i] * cos_rays[i], y + reach[i] * sin_rays[i]
    return out


def _cut_ranges(ranges: np.ndarray, range_m: float) -> int:
    """Every range beyond `range_m` to inf (`ranges[ranges > range_m] = np.inf`, in place); how many are left
    finite."""
    hits = 0
    for i in range(len(ranges)):
        if ranges[i] > range_m:
            ranges[i] = np.inf
        elif np.isfinite(ranges[i]):
            hits += 1
    return hits


def _add_noise(ranges: np.ndarray, noise: np.ndarray, range_m: float) -> None:
    """The finite ranges, in order, each plus its row of `noise` and clipped to [0, range_m], in place: numpy's
    `ranges[hit] = np.clip(ranges[hit] + noise, 0.0, range_m)` (its clip: max with 0, then min with the range)."""
    j = 0
    for i in range(len(ranges)):
        if np.isfinite(ranges[i]):
            noisy = ranges[i] + noise[j]
            noisy = noisy if noisy > 0.0 else 0.0
            ranges[i] = noisy if noisy < range_m else range_m
            j += 1


def _clearance_plan(centres: np.ndarray, radii: np.ndarray, x: float, y: float, footprint_m: float,
                    moving: np.ndarray, query_m: float) -> tuple[np.ndarray, np.ndarray, float, np.ndarray, float]:
    """`Simulation._bounding_gaps` and `_clearance_to`'s first part, for the movers and the static obstacles at
    once: the gaps; per part (the movers, then the others), its obstacles with a gap under `query_m` (the ones to
    query), least gap first (a stable insertion sort: equal gaps in the obstacles' order), and the least gap among
    the part's others (inf if none)."""
    n = len(radii)
    gaps = np.empty(n)
    for k in range(n):
        dx, dy = centres[k, 0] - x, centres[k, 1] - y
        gaps[k] = np.sqrt(dx * dx + dy * dy) - radii[k] - footprint_m
    near = np.empty((2, n), dtype=np.int64)
    counts = np.zeros(2, dtype=np.int64)
    bounds = np.full(2, np.inf)
    for k in range(n):
        part = 0 if moving[k] else 1
        if gaps[k] < query_m:
            j = counts[part]
            while j > 0 and gaps[near[part, j - 1]] > gaps[k]:
                near[part, j] = near[part, j - 1]
                j -= 1
            near[part, j] = k
            counts[part] += 1
        elif gaps[k] < bounds[part]:
            bounds[part] = gaps[k]
    return gaps, near[0, :counts[0]], bounds[0], near[1, :counts[1]], bounds[1]


class _Kernels(NamedTuple):
    ray_ends: Callable[..., np.ndarray]
    cut: Callable[..., int]
    add_noise: Callable[..., None]
    clearance: Callable[..., tuple[np.ndarray, np.ndarray, float, np.ndarray, float]]


@lru_cache(maxsize=1)
def _kernels() -> _Kernels:
    """The loops of this module compiled by numba (cached on disk beside it), on first use: not at import."""
    return _Kernels(compiled(_ray_ends_loop), compiled(_cut_ranges), compiled(_add_noise),
                    compiled(_clearance_plan))


def load_kernels() -> None:
    """Compile the scan's loops, or load them compiled from the disk cache, now rather than at the first scan."""
    kernels = _kernels()
    kernels.ray_ends(np.ones(2), np.ones(2), np.zeros(2), 0.0, 0.0)
    ranges = np.array([1.0, np.inf, 3.0])
    kernels.cut(ranges, 2.0)
    kernels.add_noise(ranges, np.zeros(1), 2.0)
    kernels.clearance(np.zeros((2, 2)), np.ones(2), 0.0, 0.0, 0.5, np.array([True, False]), CLEARANCE_QUERY_M)


class Simulation:
    """A world with a wheeled robot in it. Queried through `pose()`, `scan()`, `clearances_m()`."""

    def __init__(self, world: World, robot: RobotSpec, *, physics_dt_s: float = PHYSICS_DT_S,
                 engine_rays_only: bool = False) -> None:
        """`engine_rays_only`: every lidar ray cast by Bullet (for checking the closed-form casts)."""
        self.world = world
        self.robot = robot
        self.engine_rays_only = engine_rays_only
        self.physics_dt_s = physics_dt_s
        self._client: Any = direct_client()
        try:
            with quiet_native_output():
                self._build()
        except BaseException:
            self.close()
            raise

    # --- construction -------------------------------------------------------------------

    def _build(self) -> None:
        import pybullet_data

        c = self._client
        c.setGravity(0, 0, -GRAVITY_M_S2)
        c.setTimeStep(self.physics_dt_s)
        c.setPhysicsEngineParameter(deterministicOverlappingPairs=1)
        self._plane = c.loadURDF(str(Path(pybullet_data.getDataPath()) / "plane.urdf"))
        self._obstacle_ids: list[int] = []
        self._obstacle_centres: list[tuple[float, float]] = []
        self._obstacle_radii: list[float] = []  # bounding radius in the plane, for query culling
        for i, obstacle in enumerate(self.world.obstacles):
            self._obstacle_ids.append(self._load_obstacle(i, obstacle))
            lo, hi = c.getAABB(self._obstacle_ids[-1])
            self._obstacle_centres.append(((lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2))
            self._obstacle_radii.append(math.hypot(hi[0] - lo[0], hi[1] - lo[1]) / 2)
        self._obstacle_set = frozenset(self._obstacle_ids)
        self._obstacle_index = {body: i for i, body in enumerate(self._obstacle_ids)}
        self._centres = np.array(self._obstacle_centres).reshape(-1, 2)
        self._radii = np.array(self._obstacle_radii)
        # Vertical prisms taller than the lidar are cast in closed form; the engine casts only if something else is.
        mount = self.robot.lidar.mount_height_m
        heights = [o.prism_height_m() for o in self.world.obstacles]
        planar = [not self.engine_rays_only and h is not None and h > mount for h in heights]
        moving = set(self.world.movers)
        self._planar_rays = PlanarRayCaster([o.shape() for i, o in enumerate(self.world.obstacles)
                                             if planar[i] and i not in moving])
        self._engine_rays = self.engine_rays_only or any(h is None for h in heights)
        # Movers: their bodies, their shapes at t = 0 (for the closed-form rays) and their AABB centres' offsets.
        self._movers = tuple(self.world.movers)
        self._mover_prisms = tuple(i for i in self._movers if planar[i])
        # The movers' prisms as cast at t = 0, moved to where they are at each scan (`_mover_offsets`).
        self._mover_caster = PlanarRayCaster([self.world.obstacles[i].shape() for i in self._mover_prisms])
        self._mover_prism_xy = np.array([self.world.obstacles[i].xy for i in self._mover_prisms]).reshape(-1, 2)
        self._placed_xy: np.ndarray | None = None  # each mover's xy as placed at this step, in self._movers' order
        self._prism_rows = np.array([self._movers.index(i) for i in self._mover_prisms], dtype=np.int64)
        # The motions whose position jumps before the world's time limit (and a second more): a mover that does
        # not jump in (0, T] does not in any window within it.
        self._jump_horizon_s = self.world.time_limit_s + 1.0
        self._jumping = [m for m in self.world.motions if m is not None and m.jumps_between(0.0, self._jump_horizon_s)]
        self._mover_speed_m_s = max((m.max_speed_m_s() for m in self.world.motions if m is not None), default=0.0)
        self._mover_motions = [m for m in self.world.motions if m is not None]  # in self._movers' order
        self._mover_placements = [(self._obstacle_ids[i], c.getQuaternionFromEuler([0, 0, self.world.obstacles[i].yaw]))
                                  for i in self._movers]
        self._mover_rows = np.array(self._movers, dtype=np.int64)
        self._mover_offset_rows = (self._centres[self._mover_rows]  # AABB centre less xy, per mover
                                   - np.array([self.world.obstacles[i].xy for i in self._movers]).reshape(-1, 2))
        self._reset_base = c.resetBasePositionAndOrientation  # movers only: the robot is placed once, by loadURDF
        self._closest_points = c.getClosestPoints  # looked up once (BulletClient's lookup costs per call)
        self._step_simulation, self._contact_points = c.stepSimulation, c.getContactPoints
        self._base_velocity, self._motor_control = c.getBaseVelocity, c.setJointMotorControl2
        self._base_pose, self._euler = c.getBasePositionAndOrientation, c.getEulerFromQuaternion
        self._mover_mask = np.isin(np.arange(len(self._obstacle_ids)), self._mover_rows)
        self._physics_steps = 0  # since the episode's clock started
        # (physics step, static clearance, movers' clearance, each obstacle's bounding-circle gap), from clearances_m
        self._measured: tuple[int, float, float, np.ndarray] | None = None
        # The movers' xy (and AABB centres) at physics steps _chunk_first_step onwards: (steps, movers, 2).
        self._chunk_first_step = 0
        self._chunk_xy = self._chunk_centres = np.empty((0, len(self._movers), 2))
        self._pose: tuple[int, Pose2D] | None = None  # (physics step, the robot's pose then)

        r = self.robot
        lidar = r.lidar
        if lidar.fov_rad >= 2 * math.pi - 1e-9:
            self._scan_angles = np.linspace(-math.pi, math.pi, lidar.ray_count, endpoint=False)
        else:
            self._scan_angles = np.linspace(-lidar.fov_rad / 2, lidar.fov_rad / 2, lidar.ray_count)
        # (every scan's angles in the robot frame: one array, shared by the scans, never written)
        start = [self.world.start[0], self.world.start[1], r.spawn_height_m]
        orientation = c.getQuaternionFromEuler([0, 0, self.world.start_yaw])
        self._robot_id = c.loadURDF(r.urdf_path(), start, orientation, flags=c.URDF_USE_IMPLICIT_CYLINDER)
        joints = {c.getJointInfo(self._robot_id, j)[1].decode(): j for j in range(c.getNumJoints(self._robot_id))}
        missing = [n for n in (*r.left_wheel_joints, *r.right_wheel_joints) if n not in joints]
        if missing:
            raise RuntimeError(f"robot {r.name}: URDF has no joints {missing}")
        self._left = [joints[n] for n in r.left_wheel_joints]
        self._right = [joints[n] for n in r.right_wheel_joints]
        for j in (*self._left, *self._right):
            c.changeDynamics(self._robot_id, j, anisotropicFriction=[1.0, r.wheel_lateral_friction_ratio, 1.0])
        for j in range(c.getNumJoints(self._robot_id)):  # free the default joint motors
            c.setJointMotorControl2(self._robot_id, j, c.VELOCITY_CONTROL, targetVelocity=0, force=0)
        self.set_wheel_speeds(0.0, 0.0)
        for _ in range(int(0.25 / self.physics_dt_s)):  # settle onto the suspension, wheels held still
            c.stepSimulation()


    def _load_obstacle(self, index: int, obstacle: Obstacle) -> int:
        c = self._client
        orientation = c.getQuaternionFromEuler([0, 0, obstacle.yaw])
        position = [obstacle.xy[0], obstacle.xy[1], 0.0]
        path = obstacle.urdf_path()
        try:
            body = c.loadURDF(str(path), position, orientation, useFixedBase=True,
                              flags=c.URDF_USE_IMPLICIT_CYLINDER)
        except Exception:
            body = -1
        if body < 0:
            raise WorldError(self.world.source, f"obstacles[{index}].path", f"PyBullet cannot load {path}")
        return body

    def close(self) -> None:
        if self._client is not None:
            try:
                self._client.disconnect()
            finally:
                self._client = None

    def __enter__(self) -> Simulation:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # --- actuation ----------------------------------------------------------------------

    def set_wheel_speeds(self, left_rad_s: float, right_rad_s: float) -> None:
        """Velocity targets for the wheel motors, clipped to the robot's limit."""
        control, velocity_mode = self._motor_control, self._client.VELOCITY_CONTROL
        limit, torque_nm = self.robot.max_wheel_speed_rad_s, self.robot.wheel_torque_limit_nm
        for joints, speed in ((self._left, left_rad_s), (self._right, right_rad_s)):
            target = float(min(max(speed, -limit), limit))  # np.clip's on a finite float, signed zeros too
            for j in joints:
                control(self._robot_id, j, velocity_mode, targetVelocity=target, force=torque_nm)

    def drive(self, linear_m_s: float, angular_rad_s: float) -> None:
        """Unicycle command to differential wheel speeds (skid-steer slip is left to physics)."""
        if not (math.isfinite(linear_m_s) and math.isfinite(angular_rad_s)):
            raise ValueError(f"non-finite drive command ({linear_m_s}, {angular_rad_s}): not sent to the engine")
        r = self.robot
        # np.clip's floats (a finite command, signed zeros too), without its cost at every control step.
        v = float(min(max(linear_m_s, -r.max_speed_m_s), r.max_speed_m_s))
        w = float(min(max(angular_rad_s, -r.max_yaw_rate_rad_s), r.max_yaw_rate_rad_s))
        half_track = r.track_width_m / 2
        # Where a wheel would pass its limit, give up forward speed and keep the turn rate.
        rim_limit = r.max_speed_m_s
        if abs(v) + abs(w) * half_track > rim_limit:
            v = math.copysign(max(0.0, rim_limit - abs(w) * half_track), v)
        self.set_wheel_speeds((v - w * half_track) / r.wheel_radius_m, (v + w * half_track) / r.wheel_radius_m)

    @property
    def time_s(self) -> float:
        """The episode's clock: physics steps since the simulation was built (movers' time)."""
        return self._physics_steps * self.physics_dt_s

    def _place_movers(self) -> None:
        """Each mover to where its motion has it at this physics step's time: from positions worked out
        MOVER_CHUNK_STEPS steps ahead at a time, over all the steps at once (the same values as one at a time)."""
        row = self._physics_steps - self._chunk_first_step
        if not 0 <= row < len(self._chunk_xy):
            times_s = np.arange(self._physics_steps, self._physics_steps + MOVER_CHUNK_STEPS) * self.physics_dt_s
            self._chunk_xy = np.stack([m.positions(times_s) for m in self._mover_motions], axis=1)
            self._chunk_centres = self._chunk_xy + self._mover_offset_rows
            self._chunk_first_step, row = self._physics_steps, 0
        reset = self._reset_base  # the client's method looked up once: BulletClient's lookup costs per call
        for (body, orientation), (x, y) in zip(self._mover_placements, self._chunk_xy[row].tolist()):
            reset(body, (x, y, 0.0), orientation)
        self._placed_xy = self._chunk_xy[row]
        self._centres[self._mover_rows] = self._chunk_centres[row]

    def step(self, n_steps: int, check_contacts: bool | ContactWatch = True) -> Contact | None:
        """Advance the physics (movers first, to where they are at each step's end); the first contact
        between robot and an obstacle in these steps, or None.

        `check_contacts=False` skips the contact queries: for a caller that knows the robot cannot reach
        an obstacle within these steps. A `ContactWatch` for these steps (`contact_watch`, which counts each
        mover's speed and a looping mover's restart) makes them only where a contact could be: from its first
        step on, and with the one obstacle that could be touched only, where there is one.
        """
        first_step, among = 0, {}  # from which step, and for which pair (all: none given), the queries are made
        if isinstance(check_contacts, ContactWatch):
            if check_contacts.steps != n_steps:
                raise ValueError(f"a contact watch for {check_contacts.steps} physics steps used for {n_steps}")
            first_step = check_contacts.first_step
            among = {} if check_contacts.body is None else {"bodyB": check_contacts.body}
        contact = None
        obstacles = self._obstacle_set if check_contacts is not False else frozenset()
        step_simulation, robot = self._step_simulation, self._robot_id
        for k in range(n_steps):
            self._physics_steps += 1
            if self._movers:
                self._place_movers()
            checking = contact is None and bool(obstacles) and k >= first_step
            # Among movers, the robot's velocity before the solver's contact impulse: who moved into whom.
            before = self._base_velocity(robot)[0] if self._movers and checking else None
            step_simulation()
            if checking:
                # Bullet also reports points up to ~2 cm apart (its contact margin): only touching counts. (The
                # points of one pair come in the order they have among all the robot's.)
                for p in self._contact_points(bodyA=robot, **among):
                    if p[2] in obstacles and p[8] <= 0.0:
                        contact = self._contact(self._obstacle_index[p[2]], p[7], before)
                        break
        return contact

    def _contact(self, index: int, normal_on_obstacle: Any, before: Any) -> Contact:
        motion = self.world.motions[index] if self.world.motions else None
        linear = before if before is not None else self._client.getBaseVelocity(self._robot_id)[0]
        nx, ny = -float(normal_on_obstacle[0]), -float(normal_on_obstacle[1])  # Bullet's normal points at the robot
        norm = math.hypot(nx, ny)
        return Contact(obstacle=index, time_s=self.time_s, robot_velocity_m_s=(float(linear[0]), float(linear[1])),
                       obstacle_velocity_m_s=motion.velocity(self.time_s) if motion else (0.0, 0.0),
                       normal=(nx / norm, ny / norm) if norm > 1e-12 else (0.0, 0.0),
                       moving_obstacle=motion is not None)

    def contact_free_m(self, duration_s: float) -> float:
        """A clearance beyond which the robot cannot touch anything within `duration_s`: twice the farthest
        any point of it can travel at top speed and yaw rate, plus the farthest the fastest mover can, plus
        CONTACT_SLACK_M (a bound on the relative speed: a fast mover meets a robot that stands still)."""
        r = self.robot
        robot_reach = self._robot_reach_m_s(r.max_speed_m_s, r.max_yaw_rate_rad_s) * duration_s
        return robot_reach + 2.0 * self._mover_speed_m_s * duration_s + CONTACT_SLACK_M

    def _robot_reach_m_s(self, speed_m_s: float, yaw_rate_rad_s: float) -> float:
        """Twice the farthest any point of the robot can travel in a second at these rates."""
        return 2.0 * (speed_m_s + yaw_rate_rad_s * self.robot.footprint_radius_m)

    def contacts_possible(self, duration_s: float) -> bool:
        """Whether the robot could touch an obstacle within `duration_s` (`contact_watch` says where)."""
        return self.contact_watch(max(1, math.ceil(duration_s / self.physics_dt_s - 1e-9))) is not None

    def _robot_rates(self) -> tuple[float, float]:
        """The robot's top speed and yaw rate, or its speed and yaw rate now where greater (a mover's knock)."""
        r = self.robot
        linear, angular = self._base_velocity(self._robot_id)
        return max(r.max_speed_m_s, math.hypot(linear[0], linear[1])), max(r.max_yaw_rate_rad_s, abs(angular[2]))

    def contact_watch(self, n_steps: int) -> ContactWatch | None:
        """Where the contact queries of the next `n_steps` physics steps could find a contact, from the clearances
        measured at this physics step (`clearances_m`; without them, everywhere): None where nowhere; else from
        the first step at whose end the robot could have reached an obstacle, with the one obstacle it could reach
        where only one is in reach.

        Each obstacle's clearance is bounded below by its bounding circle's gap and by the least clearance of its
        kind (the static ones', the movers'). A static obstacle is in reach within twice the farthest any point of
        the robot can travel (at its top speed and yaw rate, or at its speed now where that is the greater: a
        mover's knock) plus CONTACT_SLACK_M, a mover within that plus twice the farthest it can go at its own top
        speed over the window, and any mover where a looping path restarts: everywhere then. Tighter than
        `contact_free_m`'s one bound for all (DynaBARN's splines reach 77 m/s for an instant, one segment of one
        loop), and as safe: the contact queries it skips could find nothing."""
        duration_s = n_steps * self.physics_dt_s
        measured = self._measured
        if measured is None or measured[0] != self._physics_steps or self.mover_jumps(duration_s):
            return ContactWatch(n_steps)
        _, static_m, movers_m, gaps = measured
        robot_rate = self._robot_reach_m_s(*self._robot_rates())
        fastest_rate = robot_rate + 2.0 * self._mover_speed_m_s
        if min(static_m, movers_m) > fastest_rate * duration_s + CONTACT_SLACK_M:
            return None  # (one bound for all: the fastest mover's, anywhere)
        mover = self._mover_mask
        least_m = np.maximum(gaps, np.where(mover, movers_m, static_m))
        # Those in reach at the fastest mover's speed (a static obstacle's own bound); each mover then at its own
        # top speed over the window.
        in_reach = least_m <= np.where(mover, fastest_rate, robot_rate) * duration_s + CONTACT_SLACK_M
        t0, t1 = self.time_s, self.time_s + duration_s + 1e-9  # (the last step's time, however it rounds)
        earliest_s, reachable = math.inf, []
        motions = self.world.motions
        for k in np.flatnonzero(in_reach).tolist():
            rate = robot_rate
            if motions and (motion := motions[k]) is not None:
                rate += 2.0 * motion.max_speed_between(t0, t1)
                if least_m[k] > rate * duration_s + CONTACT_SLACK_M:
                    continue
            reachable.append(k)
            earliest_s = min(earliest_s, (float(least_m[k]) - CONTACT_SLACK_M) / rate if rate > 0 else 0.0)
        if not reachable:
            return None
        # At the end of step k the robot has moved (k + 1) physics steps (a hair's slack for the rounding).
        first = max(0, min(n_steps, math.floor(earliest_s / self.physics_dt_s - 1e-6)))
        return ContactWatch(n_steps, first, self._obstacle_ids[reachable[0]] if len(reachable) == 1 else None)

    def mover_jumps(self, duration_s: float) -> bool:
        """Whether a mover's position jumps in the next `duration_s` (a looping path restarting): no speed
        bounds where it lands."""
        t0, t1 = self.time_s, self.time_s + duration_s
        if t1 <= self._jump_horizon_s:  # within the time limit only the motions that jump there can
            return any(m.jumps_between(t0, t1) for m in self._jumping)
        return any(m.jumps_between(t0, t1) for m in (self.world.motions[i] for i in self._movers) if m is not None)

    # --- queries ------------------------------------------------------------------------

    def pose(self) -> Pose2D:
        """The robot's pose now: asked of the engine once per physics step (only a step moves the robot)."""
        if self._pose is None or self._pose[0] != self._physics_steps:
            position, orientation = self._base_pose(self._robot_id)
            yaw = self._euler(orientation)[2]
            self._pose = (self._physics_steps, Pose2D(float(position[0]), float(position[1]), float(yaw)))
        return self._pose[1]

    def height_m(self) -> float:
        return float(self._client.getBasePositionAndOrientation(self._robot_id)[0][2])

    def scan(self, rng: np.random.Generator) -> LidarScan:
        """Cast the lidar's rays from its mount; the robot's own body is never reported as a hit."""
        lidar = self.robot.lidar
        pose = self.pose()
        angles = self._scan_angles
        world_angles = angles + pose.yaw
        ranges = np.full(len(angles), np.inf)
        cos_rays, sin_rays = np.cos(world_angles), np.sin(world_angles)
        if self._engine_rays:
            starts = np.column_stack([np.full_like(angles, pose.x), np.full_like(angles, pose.y),
                                      np.full_like(angles, lidar.mount_height_m)])
            ends = starts + np.column_stack([cos_rays, sin_rays, np.zeros_like(angles)]) * lidar.range_m
            results = []
            for chunk in range(0, len(angles), 16000):  # rayTestBatch takes at most 16383 rays a call
                batch = slice(chunk, chunk + 16000)
                results.extend(self._client.rayTestBatch(starts[batch].tolist(), ends[batch].tolist()))
            body = np.fromiter((hit[0] for hit in results), dtype=np.int64, count=len(results))
            fraction = np.fromiter((hit[2] for hit in results), dtype=float, count=len(results))
            valid = (body >= 0) & (body != self._robot_id)
            ranges[valid] = fraction[valid] * lidar.range_m
        # The prisms' rays lower the engine's (at most the range) into the same array; beyond the range, none.
        if len(self._planar_rays):
            self._planar_rays.lower(ranges, pose.xy, world_angles, cos_rays, sin_rays, lidar.range_m)
        if self._mover_prisms:  # where each is at this instant
            self._mover_caster.lower_translated(ranges, pose.xy, world_angles, cos_rays, sin_rays, lidar.range_m,
                                                self._mover_offsets())
        kernels = _kernels()
        hits = kernels.cut(ranges, float(lidar.range_m))  # beyond the range: inf
        if lidar.noise_std_m > 0:
            kernels.add_noise(ranges, rng.normal(0.0, lidar.noise_std_m, size=hits), float(lidar.range_m))
        return LidarScan(origin=pose, angles_rad=angles, ranges_m=ranges, max_range_m=lidar.range_m,
                         cast_directions=(cos_rays, sin_rays))

    def movers_xy(self, time_s: float) -> np.ndarray:
        """Each mover's xy at `time_s` (M, 2; the world's movers' order), as `World.obstacle_xy` gives it: where
        `_place_movers` put them if that was for this instant (the same values), else from their motions. Not
        to be written."""
        if self._placed_xy is not None and time_s == self.time_s:
            return self._placed_xy
        return np.array([self.world.obstacle_xy(i, time_s) for i in self._movers], dtype=float).reshape(-1, 2)

    def _mover_offsets(self) -> np.ndarray:
        """How far each mover's prism is from where it was cast at t = 0: as placed at this step (every physics
        step places them), or, before the first step, where their motions say."""
        if self._placed_xy is not None:
            now = self._placed_xy[self._prism_rows]
        else:
            now = np.array([self.world.obstacle_xy(i, self.time_s) for i in self._mover_prisms]).reshape(-1, 2)
        return now - self._mover_prism_xy

    def clearance_m(self) -> float:
        """True distance from the robot's collision shapes to the nearest obstacle.

        Exact below CLEARANCE_QUERY_M; beyond that a lower bound from bounding circles. Each obstacle asked on
        its own, as `clearances_m` (the loop's, in one pass) is tested against.
        """
        return self._clearance_to(self._bounding_gaps(), range(len(self._obstacle_ids)))

    def mover_clearance_m(self) -> float:
        """As `clearance_m`, to the nearest mover only (inf where nothing moves)."""
        return self._clearance_to(self._bounding_gaps(), self._movers)

    def clearances_m(self) -> tuple[float, float]:
        """`clearance_m()` and `mover_clearance_m()` at once, each obstacle queried once: the least over all
        obstacles is the lesser of the least over the static ones and the least over the movers (each part's
        bound skips only obstacles no nearer than what it has found), so the two are those methods' values.
        The bounding gaps and each part's obstacles to query, nearest first, come from one compiled pass."""
        pose = self.pose()
        gaps, movers_near, movers_bound, static_near, static_bound = _kernels().clearance(
            self._centres, self._radii, pose.x, pose.y, self.robot.footprint_radius_m, self._mover_mask,
            CLEARANCE_QUERY_M)
        gaps_list: list[float] = gaps.tolist()
        movers = self._exact_clearance(gaps_list, movers_near.tolist(), movers_bound)
        static = self._exact_clearance(gaps_list, static_near.tolist(), static_bound)
        self._measured = (self._physics_steps, static, movers, gaps)  # for the contact checks (`contact_watch`)
        return min(static, movers), movers

    def _bounding_gaps(self) -> list[float]:
        """Per obstacle, the gap between the robot's footprint circle and the obstacle's bounding circle: a
        lower bound of their distance (one array expression for all: each row's value is its own)."""
        pose = self.pose()
        offsets = self._centres - (pose.x, pose.y)
        distances = np.sqrt(np.add.reduce(offsets * offsets, axis=1))  # np.linalg.norm(offsets, axis=1)'s own steps
        gaps: list[float] = (distances - self._radii - self.robot.footprint_radius_m).tolist()
        return gaps

    def _clearance_to(self, gaps: list[float], among: Sequence[int]) -> float:
        """The clearance to the nearest of the obstacles `among`, the nearest bounding circles asked first."""
        best = math.inf  # the least gap not worth an exact query (a lower bound there)
        near = []
        for k in among:
            if gaps[k] < CLEARANCE_QUERY_M:
                near.append(k)
            elif gaps[k] < best:
                best = gaps[k]
        near.sort(key=gaps.__getitem__)  # stable: equal gaps in the obstacles' order
        return self._exact_clearance(gaps, near, best)

    def _exact_clearance(self, gaps: list[float], near: list[int], best: float) -> float:
        """The exact part of a clearance (`_clearance_to`'s and `clearances_m`'s): `best` (a lower bound of the
        others' clearance) lowered by the closest-point queries of the obstacles `near`, nearest bounding circle
        first, until no farther one can be nearer.

        Each query asks up to CLEARANCE_QUERY_M, not only up to the least found so far: Bullet's penetration
        depth for a pair can move in the tenth decimal with the threshold (found on a deep contact)."""
        closest_points, robot, ids = self._closest_points, self._robot_id, self._obstacle_ids
        for k in near:
            if gaps[k] >= best:
                break  # the bounding-circle gap is a lower bound: no farther obstacle can be nearer
            points = closest_points(robot, ids[k], CLEARANCE_QUERY_M)
            best = min(best, min((p[8] for p in points), default=CLEARANCE_QUERY_M))
        return best  # negative: penetration

    def camera_image(self, width: int, height: int, view: Any, projection: Any) -> np.ndarray:
        """Offscreen RGB frame (H, W, 3) from the TinyRenderer: no GPU or display needed."""
        c = self._client
        _, _, rgba, _, _ = c.getCameraImage(width, height, view, projection, renderer=c.ER_TINY_RENDERER)
        return np.reshape(np.asarray(rgba, dtype=np.uint8), (height, width, 4))[:, :, :3]

    def collision_footprint(self) -> dict[str, float]:
        """Measured geometry of the robot as loaded: for checking the robot description."""
        c = self._client
        pose = self.pose()
        corners = []
        for link in range(-1, c.getNumJoints(self._robot_id)):
            if c.getCollisionShapeData(self._robot_id, link):
                lo, hi = c.getAABB(self._robot_id, link)
                corners += [(lo[0], lo[1]), (lo[0], hi[1]), (hi[0], lo[1]), (hi[0], hi[1])]
        pts = np.array(corners) - pose.xy
        return {"footprint_radius_m": float(np.max(np.linalg.norm(pts, axis=1)))}

    def wheel_speeds_rad_s(self) -> tuple[float, float]:
        c = self._client
        left = np.mean([c.getJointState(self._robot_id, j)[1] for j in self._left])
        right = np.mean([c.getJointState(self._robot_id, j)[1] for j in self._right])
        return float(left), float(right)
