"""Models of the same task behind one small step interface (after Gymnasium).

`PhysicsEnv`: the wheeled robot in PyBullet, sensing with its lidar; the planner sees the
online obstacle estimate only. `TrueMoversEnv`: the same with a perfect tracker (a bound, not a
sensor). `PointMassEnv`: the paper's particle, moved a fixed step along the commanded direction
among the true obstacles grown by the robot's radius.

`reset(seed)` returns `(observation, info)`; `step(command)` returns a `Transition`
`(observation, terminated, truncated, info)`. `terminated` (goal, collision, out of bounds)
is kept apart from `truncated` (time limit); `info["outcome"]` says which. The rules that
are not the world's own (no progress, the wall-clock limit) are wrappers (`wrappers.py`).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import Any, NamedTuple, Protocol

import numpy as np

from planners.arcs import near_points
from planners.base import LOCAL_RADIUS_M, Command, Movers, Observation, Rays, Tracks
from planners.geometry import Circle, GrownSet, GrownShape, Shape, circumradius, nearest_point, signed_distance
from planners.registry import Registry
from testbed.scenario.motion import moved
from testbed.scenario.robots import RobotSpec
from testbed.scenario.shapes import shapes_at, world_shapes
from testbed.scenario.world import World
from testbed.sensing.estimation import ObstacleMap, carried_runs, run_starts
from testbed.sensing.quality import TrackingQuality, estimate_quality
from testbed.sensing.tracking import MoverTracker, Track, clear_seen_free, cluster_centre
from testbed.sim.simulation import CONTROL_DT_S, PHYSICS_DT_S, Contact, LidarScan, Simulation

SEEN_TOLERANCE_M = 0.1  # a hit this close to a true cylinder's surface counts as seeing it
COST_PARTS = ("physics", "scan", "estimate", "metrics")  # physics: stepping with the contact checks
ISOLATED_M = 0.5  # a cylinder counts as isolated (its centre error means something) this far from any other obstacle


class Transition(NamedTuple):
    observation: Observation
    terminated: bool
    truncated: bool
    info: dict[str, Any]  # "outcome": None or why the episode ended; plus what the model offers


def judge(obs: Observation, world: World, *, collided: bool, goal_radius_m: float,
          out_of_time: bool) -> tuple[bool, bool, str | None]:
    """The episode rules, the same in both models: (terminated, truncated, outcome)."""
    x, y = obs.position_m
    if collided:
        return True, False, "collision"
    if not world.inside_bounds(x, y):
        return True, False, "out_of_bounds"
    if math.dist((x, y), world.goal) <= goal_radius_m:
        return True, False, "goal"
    if out_of_time:
        return False, True, "timeout"
    return False, False, None


class Env(Protocol):
    model: str
    world: World
    time_s: float
    collisions: int
    collision_by: str | None  # at the first collision, who moved into whom: "robot" or "obstacle" (Contact.by)
    collision_robot_motion: str | None  # ... and what the robot was doing: still, away or towards (Contact's)
    stuck_window_s: float  # the no-progress rule's window and distance, in this model's terms
    stuck_progress_m: float
    goal_radius_m: float  # the goal is reached within this distance of it
    control_period_s: float  # the time one step takes: how long a planner's command holds

    def reset(self, seed: int | None = None) -> tuple[Observation, dict[str, Any]]: ...
    def step(self, command: Command) -> Transition: ...
    def trajectory(self) -> np.ndarray: ...  # (T, 4): time_s, x, y, yaw
    def min_clearance_m(self) -> float: ...
    def mover_clearances_m(self) -> np.ndarray: ...  # per trajectory row, true clearance to the nearest mover
    def estimation_figures(self) -> dict[str, Any]: ...  # see PhysicsEnv.estimation_figures
    def estimate_ms(self) -> list[float]: ...
    def close(self) -> None: ...


class _Recording:
    """The trajectory rows (time_s, x, y, yaw), the smallest clearance seen so far and, where obstacles move,
    the clearance to the nearest mover at each row."""

    _rows: list[tuple[float, float, float, float]]
    _clearance: float
    _mover_clearances: list[float]

    def trajectory(self) -> np.ndarray:
        return np.array(self._rows)

    def min_clearance_m(self) -> float:
        return self._clearance

    def mover_clearances_m(self) -> np.ndarray:
        return np.array(self._mover_clearances, dtype=float)


class PhysicsEnv(_Recording):
    model = "pybullet"
    stuck_window_s = 15.0
    stuck_progress_m = 0.25

    def __init__(self, world: World, robot: RobotSpec, *, stop_on_collision: bool = True) -> None:
        self.world = world
        self.robot = robot
        self.stop_on_collision = stop_on_collision
        self.goal_radius_m = world.goal_tolerance
        self.substeps = int(round(CONTROL_DT_S / PHYSICS_DT_S))
        self.control_period_s = CONTROL_DT_S
        self.sim: Simulation | None = None
        self._shapes = world_shapes(world)
        moving = set(world.movers)
        circles = _isolated_circles(tuple(s for i, s in enumerate(self._shapes) if i not in moving))
        self._circle_centres = np.array([c.centre for c in circles], dtype=float).reshape(-1, 2)
        self._circle_radii = np.array([c.radius for c in circles], dtype=float)
        self._mover_xy0 = np.array([world.obstacles[i].xy for i in world.movers], dtype=float).reshape(-1, 2)
        self._mover_centres0 = np.array([self._shapes[i].centre for i in world.movers], dtype=float).reshape(-1, 2)
        self._clear(0)

    def _clear(self, seed: int) -> None:
        """The state of an episode that has not moved yet (also when the planner fails before `reset`)."""
        self.rng = np.random.default_rng(seed)
        self.map = ObstacleMap()
        self.tracker = MoverTracker()
        self.tracking = TrackingQuality(self.world.movers, self._shapes)
        self.time_s = 0.0
        self.collisions = 0
        self.collision_by: str | None = None
        self.collision_robot_motion: str | None = None
        self._in_contact = False
        self._rows = []
        self._mover_clearances = []
        self._clearance = math.inf
        self._last_clearance = -math.inf  # unknown: contacts are checked
        self._seen = np.zeros(len(self._circle_radii), dtype=bool)
        self._estimate_ms: list[float] = []
        self.last_hits = np.zeros((0, 2))
        self.cost_s = dict.fromkeys((*COST_PARTS, "setup"), 0.0)  # wall time spent in each part of the loop

    def _start_episode(self, seed: int) -> None:
        started = time.perf_counter()
        if self.sim is not None:
            self.sim.close()
        self._clear(seed)
        self.sim = Simulation(self.world, self.robot)
        self.cost_s["setup"] = time.perf_counter() - started  # building the simulation: once per episode

    def _observe(self) -> tuple[Observation, dict[str, Any]]:
        assert self.sim is not None
        t0 = time.perf_counter()
        pose = self.sim.pose()
        scan = self.sim.scan(self.rng)
        t1 = time.perf_counter()
        points, surface, movers_seen, movers = self._estimate(scan, pose.xy)
        t2 = time.perf_counter()
        estimate_ms = (t2 - t1) * 1e3
        self._estimate_ms.append(estimate_ms)
        self.last_hits = scan.hit_points()
        if self.world.movers:
            self._judge_tracking(movers)
        if len(self.last_hits) and not self._seen.all():  # a circle once seen stays seen: only the others tested
            unseen = np.flatnonzero(~self._seen)
            # ... and only those within reach: a hit is at most the lidar's range from the sensor (1 m to spare).
            reach_m = self.robot.lidar.range_m + SEEN_TOLERANCE_M + 1.0
            unseen = unseen[np.linalg.norm(self._circle_centres[unseen] - pose.xy, axis=1)
                            - self._circle_radii[unseen] < reach_m]
            gap = np.abs(np.linalg.norm(self.last_hits[:, None, :] - self._circle_centres[unseen][None], axis=2)
                         - self._circle_radii[unseen][None])
            self._seen[unseen] = np.any(gap < SEEN_TOLERANCE_M, axis=0)
        self._rows.append((self.time_s, pose.x, pose.y, pose.yaw))
        self._last_clearance, mover_clearance = self.sim.clearances_m()
        if self.world.movers:
            self._mover_clearances.append(mover_clearance)
        self._clearance = min(self._clearance, self._last_clearance)
        t3 = time.perf_counter()
        self.cost_s["scan"] += t1 - t0
        self.cost_s["estimate"] += t2 - t1
        self.cost_s["metrics"] += t3 - t2
        info = {"hits": self.last_hits, "estimate_ms": estimate_ms, "ranges_m": scan.ranges_m}
        return Observation(pose.xy, pose.yaw, self.time_s, points, surface, _rays(scan), self._given_tracks(),
                           movers_seen), info

    def _given_tracks(self) -> Tracks:
        """The tracks the planner is told of: the estimate's."""
        return _tracks(self.tracker.tracks)

    def _estimate(self, scan: LidarScan, position: np.ndarray) -> tuple[np.ndarray, np.ndarray, Movers | None,
                                                                        list[Track]]:
        """The scan into the estimate: the static map, the tracks, and what the planner is given of both."""
        groups, runs = self.map.segment_runs(scan)
        withheld = self._withheld(groups, scan, runs)
        self.map.add_groups(runs, np.array(withheld, dtype=bool))  # a mover's points are its own, not the map's
        movers = self.tracker.movers
        clear_seen_free(self.map, self.tracker, scan)
        points = self.map.nearest_points(position)
        surface = near_points(self.map.surface_points(), position, LOCAL_RADIUS_M)
        given = self._movers_given(groups, withheld, movers, position)
        movers_seen = None
        self._mover_surface = []
        if given is not None:
            stacked, nearest, local, movers_seen = given
            points = np.concatenate([points, nearest])
            surface = np.concatenate([surface, local])
            self._mover_surface = [stacked]
        return points, surface, movers_seen, movers

    def _withheld(self, groups: list[np.ndarray], scan: LidarScan,
                  runs: tuple[np.ndarray, np.ndarray, np.ndarray]) -> list[bool]:
        """Per group of the scan, whether it is kept out of the static map: the tracker's judgement."""
        return self.tracker.update(groups, scan, self.time_s, runs)

    def _movers_given(self, groups: list[np.ndarray], withheld: list[bool], movers: list[Track],
                      position: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, Movers] | None:
        """What the planner is given of the movers (None: nothing): all their points, each one's nearest point, the
        points within LOCAL_RADIUS_M, and their `Movers`. The estimate's: this scan's withheld groups, and the
        moving tracks it did not see, carried on; each with its track's velocity and disc (a group on no track
        yet: its own circle, standing still), and the parts of the groups too wide to be one mover that are a
        mover's (`MoverTracker.parts`)."""
        joined = self.tracker.joined
        parts: list[np.ndarray] = []  # each mover's points as held (a carried one's before it is carried on)
        discs: list[tuple[float, float, float, float, float]] = []  # vx, vy, centre x, centre y, radius per mover
        carried: list[float] = []  # how long each is carried on for (nan: as it was seen)
        for i, (group, held) in enumerate(zip(groups, withheld)):
            if held:
                track = joined.get(i)
                parts.append(group)
                carried.append(math.nan)
                if track is not None:
                    x, y, vx, vy = track.state
                    discs.append((vx, vy, x, y, track.radius_m))
                else:
                    (cx, cy), radius = cluster_centre(group, self.tracker.params.max_extent_m)
                    discs.append((0.0, 0.0, float(cx), float(cy), radius))
        for t, given in self.tracker.parts:  # measured from part of a wider group: that part
            if given:
                x, y, vx, vy = t.state
                parts.append(t.points)
                carried.append(math.nan)
                discs.append((vx, vy, x, y, t.radius_m))
        for t in movers:
            if t.last_time_s < self.time_s:
                ahead = self.time_s - t.last_time_s
                x, y, vx, vy = t.state
                parts.append(t.points)
                carried.append(ahead)
                discs.append((vx, vy, x + vx * ahead, y + vy * ahead, t.radius_m))
        if not parts:
            return None
        velocities = np.array([d[:2] for d in discs], dtype=float)
        stacked, nearest, local, owner = carried_runs(np.concatenate(parts), run_starts([len(m) for m in parts]),
                                                      velocities, np.array(carried), position, LOCAL_RADIUS_M)
        return stacked, nearest, local, Movers(local, velocities[owner], np.array([d[2:4] for d in discs], dtype=float),
                                               velocities, np.array([d[4] for d in discs], dtype=float))

    def reset(self, seed: int | None = None) -> tuple[Observation, dict[str, Any]]:
        """A fresh physics world (the robot placed at the start) and the first scan.

        The seed drives the lidar noise (a numpy Generator); the physics itself is deterministic.
        """
        self._start_episode(0 if seed is None else seed)
        return self._observe()

    def step(self, command: Command) -> Transition:
        assert self.sim is not None
        started = time.perf_counter()
        self.sim.drive(command.linear_m_s, command.angular_rad_s)
        # Far from everything (the clearances measured at this control step), no contact can happen before the next.
        duration_s = self.substeps * self.sim.physics_dt_s
        watch = self.sim.contact_watch(self.substeps)
        contact = self.sim.step(self.substeps, check_contacts=False if watch is None else watch)
        touched = contact is not None
        self.cost_s["physics"] += time.perf_counter() - started
        self.time_s = round(self.time_s + duration_s, 9)
        if contact is not None and not self._in_contact:
            self.collisions += 1
            if self.collision_by is None:
                self.collision_by, self.collision_robot_motion = contact.by, contact.robot_motion
        self._in_contact = touched
        obs, info = self._observe()
        terminated, truncated, outcome = judge(
            obs, self.world, collided=touched and self.stop_on_collision, goal_radius_m=self.goal_radius_m,
            out_of_time=self.time_s >= self.world.time_limit_s - 1e-9)
        info.update(outcome=outcome, touched=touched)
        return Transition(obs, terminated, truncated, info)

    def _judge_tracking(self, movers: list[Track]) -> None:
        world, time_s = self.world, self.time_s

        def velocity_of(i: int) -> tuple[float, float]:
            return world.motions[i].velocity(time_s)  # type: ignore[union-attr]

        # The movers' centres as `shapes_at` places them (each its shape's centre moved with its xy), at once.
        assert self.sim is not None
        now = self.sim.movers_xy(time_s)
        states = np.array([t.state for t in movers], dtype=float).reshape(-1, 4)
        self.tracking.observe(time_s, self._mover_centres0 + (now - self._mover_xy0),
                              lambda: shapes_at(world, time_s, self._shapes), velocity_of, self.last_hits,
                              states[:, :2], states[:, 2:],
                              lambda: np.vstack([self.map.surface_points(), *self._mover_surface]))

    def estimate_ms(self) -> list[float]:
        return list(self._estimate_ms)

    def estimation_figures(self) -> dict[str, Any]:
        """Surface error and coverage of the estimate (testbed.sensing.quality), and `centre_errors_m`:
        per seen isolated true cylinder, the distance from its centre to the centre of its estimate."""
        shapes = shapes_at(self.world, self.time_s, self._shapes)  # where the obstacles are at the end
        figures: dict[str, Any] = estimate_quality(self.map.surface_points(), shapes,
                                                   self.trajectory()[:, 1:3] if self._rows else np.zeros((0, 2)),
                                                   self.robot.lidar.range_m)
        figures["centre_errors_m"] = self._centre_errors_m()
        if self.world.movers:
            figures.update(self.tracking.figures())
        return figures

    def _centre_errors_m(self) -> list[float]:
        errors = []
        for centre, radius, seen in zip(self._circle_centres, self._circle_radii, self._seen):
            if not seen:
                continue
            best = math.inf
            for track in self.map.tracks:
                near_surface = np.abs(np.linalg.norm(track.points - centre, axis=1) - radius) < SEEN_TOLERANCE_M
                if near_surface.any():
                    best = min(best, float(np.linalg.norm(track.centre - centre)))
            if math.isfinite(best):
                errors.append(best)
        return errors

    def camera_image(self, width: int, height: int, view: Any, projection: Any) -> np.ndarray:
        assert self.sim is not None
        return self.sim.camera_image(width, height, view, projection)

    def close(self) -> None:
        if self.sim is not None:
            self.sim.close()
            self.sim = None


def _tracks(tracks: list[Track]) -> Tracks:
    if not tracks:
        return Tracks.empty()
    states = np.array([t.state for t in tracks], dtype=float)  # one array of every x, y, vx, vy
    return Tracks(states[:, :2], states[:, 2:], np.array([t.radius_m for t in tracks]),
                  np.array([t.moving for t in tracks]))


def _rays(scan: LidarScan) -> Rays:
    """The scan in the world frame: each ray's end at its hit, or at the sensor's range."""
    return Rays(np.array([scan.origin.x, scan.origin.y]), scan.ray_ends(), np.isfinite(scan.ranges_m))


TRUE_MOVER_SLACK_M = 0.1  # a scan point this near a mover's true surface is the mover's (the lidar's noise is 0.01)
TRUE_MOVER_SPACING_M = 0.05  # a true mover's surface as points this far apart at most


class TrueMoversEnv(PhysicsEnv):
    """`pybullet` with a perfect tracker: every mover in the world, seen or not, given to the planner where it is,
    with its true velocity, its true surface as points and its bounding circle as its disc; the scan's groups
    that lie on a mover (most of their points within TRUE_MOVER_SLACK_M of its surface) kept out of the static
    map, and nothing else (nothing at all where nothing moves). No sensor could give this: it bounds what better
    tracking would buy (set beside `pybullet` on the same worlds). The tracker runs as in `pybullet`, and its
    latency and velocity figures are the estimate's; the static map is built as above, so its phantom fraction
    is that map's."""

    model = "pybullet-true-movers"

    def __init__(self, world: World, robot: RobotSpec, *, stop_on_collision: bool = True) -> None:
        super().__init__(world, robot, stop_on_collision=stop_on_collision)
        shapes = [self._shapes[i] for i in world.movers]
        outlines = [_surface_points(moved(s, -s.centre[0], -s.centre[1])) for s in shapes]  # about the centre
        self._outline_sizes = np.array([len(o) for o in outlines], dtype=np.int64)
        self._outlines0 = np.concatenate(outlines) if outlines else np.zeros((0, 2))
        self._radii = np.array([circumradius(s) for s in shapes], dtype=float)

    def _clear(self, seed: int) -> None:
        super()._clear(seed)
        self._true_tracks = Tracks.empty()
        self._true_time_s = math.nan
        self._true_shapes: list[Shape] = []

    def _withheld(self, groups: list[np.ndarray], scan: LidarScan,
                  runs: tuple[np.ndarray, np.ndarray, np.ndarray]) -> list[bool]:
        super()._withheld(groups, scan, runs)  # the tracker runs as in `pybullet`, for its figures
        stacked, starts, stops = runs
        if not groups or not self.world.movers:
            return [False] * len(groups)
        shapes = self._true_movers()
        gaps = np.min([np.abs(signed_distance(s, stacked)) for s in shapes], axis=0)
        on = np.add.reduceat((gaps <= TRUE_MOVER_SLACK_M).astype(np.int64), starts)
        return (2 * on > stops - starts).tolist()

    def _movers_given(self, groups: list[np.ndarray], withheld: list[bool], movers: list[Track],
                      position: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, Movers] | None:
        if not self.world.movers:
            return None
        assert self.sim is not None
        shapes = self._true_movers()
        world, time_s = self.world, self.sim.time_s
        velocities = np.array([world.motions[i].velocity(time_s) for i in world.movers],  # type: ignore[union-attr]
                              dtype=np.float64).reshape(-1, 2)
        centres = np.array([s.centre for s in shapes], dtype=float)
        # Each mover's outline about its centre, worked out once, carried to where it is (a mover only translates).
        stacked = self._outlines0 + np.repeat(centres, self._outline_sizes, axis=0)
        owner = np.repeat(np.arange(len(shapes)), self._outline_sizes)
        near = np.linalg.norm(stacked - position, axis=1) <= LOCAL_RADIUS_M
        nearest = np.array([nearest_point(s, position) for s in shapes], dtype=float)
        self._true_tracks = Tracks(centres, velocities, self._radii, np.ones(len(shapes), dtype=bool))
        return stacked, nearest, stacked[near], Movers(stacked[near], velocities[owner[near]], centres, velocities,
                                                       self._radii)

    def _given_tracks(self) -> Tracks:
        """The true movers, each a track classed moving (its disc); none where nothing moves."""
        return self._true_tracks

    def _true_movers(self) -> list[Shape]:
        """The movers' shapes where the physics has them now (worked out once a scan)."""
        assert self.sim is not None
        if self._true_time_s != self.sim.time_s:
            placed = shapes_at(self.world, self.sim.time_s, self._shapes)
            self._true_shapes = [placed[i] for i in self.world.movers]
            self._true_time_s = self.sim.time_s
        return self._true_shapes


def _surface_points(shape: Shape) -> np.ndarray:
    """The shape's boundary as points at most TRUE_MOVER_SPACING_M apart."""
    if isinstance(shape, Circle):
        return shape.outline(TRUE_MOVER_SPACING_M)
    corners = shape.outline()
    edges = []
    for a, b in zip(corners, np.roll(corners, -1, axis=0)):
        count = max(1, int(math.ceil(float(np.linalg.norm(b - a)) / TRUE_MOVER_SPACING_M)))
        edges.append(a + (b - a) * (np.arange(count) / count)[:, None])
    return np.concatenate(edges)


class PointMassEnv(_Recording):
    """The paper's model: X <- X + l F/|F|; goal within one step; known, grown obstacles.

    `kinematics="unicycle"` moves the particle by the command's (v, w) instead, over the time
    one step takes at top speed: for controllers that only give velocities (the Gymnasium env).
    """

    model = "pointmass"
    KINEMATICS = ("direction", "unicycle")

    def __init__(self, world: World, robot: RobotSpec, *, step_m: float = 0.2, max_iterations: int = 200,
                 stuck_window_steps: int = 25, kinematics: str = "direction") -> None:
        if kinematics not in self.KINEMATICS:
            raise ValueError(f"kinematics must be one of {self.KINEMATICS}, got {kinematics!r}")
        self.world = world
        self.robot = robot
        self.step_m = step_m
        self.max_iterations = max_iterations
        self.kinematics = kinematics
        self.goal_radius_m = max(step_m, world.goal_tolerance)  # the paper's particle stops within one step
        self.nominal_speed_m_s = robot.max_speed_m_s
        self.dt_s = step_m / self.nominal_speed_m_s
        self.control_period_s = self.dt_s
        self.stuck_window_s = stuck_window_steps * self.dt_s
        self.stuck_progress_m = step_m
        self._shapes_at_0 = world_shapes(world)
        self._place(0.0)
        self.reset()

    def _place(self, time_s: float) -> None:
        """The true obstacles where they are at `time_s` (once, where nothing moves)."""
        self.shapes = shapes_at(self.world, time_s, self._shapes_at_0)
        self.grown = GrownSet([GrownShape(s, self.robot.footprint_radius_m) for s in self.shapes])
        circles = [s for s in self.shapes if isinstance(s, Circle)]
        self._centres = np.array([c.centre for c in circles], dtype=float).reshape(-1, 2)
        self._radii = np.array([c.radius for c in circles], dtype=float)
        self._others = [s for s in self.shapes if not isinstance(s, Circle)]
        outlines = [s.outline(0.05) for s in self.shapes]
        self._outlines = np.vstack(outlines) if outlines else np.zeros((0, 2))  # the true surfaces, 5 cm apart

    def _clearance_at(self, x: np.ndarray) -> float:
        """Distance from the footprint circle at x to the nearest true obstacle."""
        return float(self.grown.point_clearance(x[None])[0])

    def _mover_clearance_at(self, x: np.ndarray) -> float:
        radius = self.robot.footprint_radius_m
        return min(float(GrownShape(self.shapes[i], radius).signed_distance(x)) for i in self.world.movers)

    def _observe(self) -> Observation:
        """The true obstacles' nearest points (the paper's known obstacles), circles first."""
        offset = self.position[None] - self._centres
        norm = np.maximum(np.linalg.norm(offset, axis=1), 1e-12)
        on_circles = self._centres + self._radii[:, None] * offset / norm[:, None]
        others = [nearest_point(s, self.position) for s in self._others]
        points = np.vstack([on_circles, np.array(others).reshape(-1, 2)])
        surface = near_points(self._outlines, self.position, LOCAL_RADIUS_M)
        return Observation(self.position.copy(), self.yaw, self.time_s, points, surface)

    def reset(self, seed: int | None = None) -> tuple[Observation, dict[str, Any]]:
        """Back to the start; the particle has no noise, so the seed changes nothing."""
        self.position = np.asarray(self.world.start, dtype=float)
        self.yaw = self.world.start_yaw
        self.iterations = 0
        self.time_s = 0.0
        self.collisions = 0
        self.collision_by: str | None = None
        self.collision_robot_motion: str | None = None
        if self.world.movers:
            self._place(0.0)
        self._rows = [(0.0, float(self.position[0]), float(self.position[1]), self.yaw)]
        self._clearance = self._clearance_at(self.position)
        self._mover_clearances = [self._mover_clearance_at(self.position)] if self.world.movers else []
        return self._observe(), {}

    def _move(self, command: Command) -> None:
        if self.kinematics == "unicycle":
            self.yaw = float((self.yaw + command.angular_rad_s * self.dt_s + math.pi) % (2 * math.pi) - math.pi)
            distance = float(np.clip(command.linear_m_s, 0.0, self.nominal_speed_m_s)) * self.dt_s
            self.position = self.position + distance * np.array([math.cos(self.yaw), math.sin(self.yaw)])
            return
        direction = np.asarray(command.direction, dtype=float)
        norm = float(np.linalg.norm(direction))
        if norm > 1e-12:
            self.position = self.position + self.step_m * direction / norm
            self.yaw = math.atan2(direction[1], direction[0])

    def step(self, command: Command) -> Transition:
        previous = self.position
        self._move(command)
        self.iterations += 1
        self.time_s = self.iterations * self.dt_s
        if self.world.movers:
            self._place(self.time_s)
        self._rows.append((self.time_s, float(self.position[0]), float(self.position[1]), self.yaw))
        self._clearance = min(self._clearance, self._clearance_at(self.position))
        if self.world.movers:
            self._mover_clearances.append(self._mover_clearance_at(self.position))
        obs = self._observe()
        collided = float(self.grown.segment_clearance(previous[None], self.position[None])[0]) < 0
        self.collisions += int(collided)
        if collided and self.collision_by is None:
            self.collision_by, self.collision_robot_motion = self._collision_by(previous)
        out_of_time = self.iterations >= self.max_iterations or self.time_s >= self.world.time_limit_s - 1e-9
        terminated, truncated, outcome = judge(obs, self.world, collided=collided,
                                               goal_radius_m=self.goal_radius_m,
                                               out_of_time=out_of_time)
        return Transition(obs, terminated, truncated, {"outcome": outcome, "touched": collided})

    def _collision_by(self, previous: np.ndarray) -> tuple[str, str]:
        """Contact.by and Contact.robot_motion for the particle's step: a static obstacle it met (moving into
        it: it moves only by stepping), else the first mover it met."""
        movers = set(self.world.movers)
        radius = self.robot.footprint_radius_m
        met = [i for i, shape in enumerate(self.shapes)
               if GrownShape(shape, radius).segment_distance(previous, self.position)[0] < 0]
        if not movers or not met or any(i not in movers for i in met):
            return "robot", "towards"
        index = met[0]
        motion = self.world.motions[index]
        shape = self.shapes[index]
        normal = np.asarray(shape.centre, dtype=float) - self.position  # towards the obstacle, even from inside it
        norm = float(np.linalg.norm(normal))
        contact = Contact(obstacle=index, time_s=self.time_s,
                          robot_velocity_m_s=tuple((self.position - previous) / self.dt_s),
                          obstacle_velocity_m_s=motion.velocity(self.time_s) if motion else (0.0, 0.0),
                          normal=tuple(normal / norm) if norm > 1e-12 else (0.0, 0.0),
                          moving_obstacle=motion is not None)
        return contact.by, contact.robot_motion

    def estimate_ms(self) -> list[float]:
        return []

    def estimation_figures(self) -> dict[str, Any]:
        return {}  # the particle knows the true obstacles

    def close(self) -> None:
        pass


def _isolated_circles(shapes: tuple[Shape, ...]) -> list[Circle]:
    """The circles farther than ISOLATED_M from every other obstacle (their centre error means something)."""
    circles = [s for s in shapes if isinstance(s, Circle)]
    if not circles:
        return []
    centres = np.array([c.centre for c in circles], dtype=float)
    radii = np.array([float(c.radius) for c in circles])
    gap = np.linalg.norm(centres[:, None] - centres[None], axis=2) - radii[None] - radii[:, None]
    np.fill_diagonal(gap, np.inf)
    nearest = gap.min(axis=1)
    for s in shapes:
        if not isinstance(s, Circle):
            nearest = np.minimum(nearest, signed_distance(s, centres) - radii)
    return [c for c, g in zip(circles, nearest) if g > ISOLATED_M]


def model_registry() -> Registry[Callable[[World, RobotSpec], Env]]:
    """The models an episode can run in, by name."""
    models: Registry[Callable[[World, RobotSpec], Env]] = Registry("model")
    models.add(PhysicsEnv.model, PhysicsEnv)
    models.add(TrueMoversEnv.model, TrueMoversEnv)
    models.add(PointMassEnv.model, PointMassEnv)
    return models


MODELS = (PhysicsEnv.model, TrueMoversEnv.model, PointMassEnv.model)


def in_pybullet(model: str) -> bool:
    """Whether the model is one of the PyBullet ones: a lidar to sense with, a camera to film with."""
    return model in (PhysicsEnv.model, TrueMoversEnv.model)
