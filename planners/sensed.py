"""Planning on a map the robot discovers: a costmap from the lidar alone, and when to plan on it again.

With `map=sensed` (rrtstar, shortest, apf-guided) a planner is told nothing of the obstacles before
the episode. Every scan marks its hits in a costmap (planners.costmap) and clears the cells its
rays crossed; space never seen is free, as move_base's global costmap takes it by default. The
first plan comes after the first scan. At every control step the planner plans again when
- the rest of its path passes within the footprint's radius of a cell first marked this step
  (`blocked`: checked against this step's new cells only, so it costs little),
- the robot is more than `off_path_m` from the path (`off_path`),
- it has made no `progress_m` along the path in `replan_after_s` (`no_progress`).
Each plan is counted, by reason, and timed. What it follows can be wrong, so the path follower
runs behind the safety layer (`safety=on`, the default) whenever the map is sensed.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from planners.base import Command, Observation, PlanningError, Task
from planners.costmap import Costmap
from planners.geometry import Circle, GrownSet, GrownShape, Shape, nearest_point_index
from planners.movers import on_movers
from planners.pursuit import PathFollower, PathFollowing, PursuitParams
from planners.safety import SafetyLayer, SafetyParams

PLANNED_MAP_MODES = ("known", "sensed")  # what a planner that uses a map can be given (planners.base.MAP_MODES)
REPLAN_REASONS = ("blocked", "off_path", "no_progress")
# A hit this near a mover's disc is the mover's: the disc is the estimate's of this scan, its radius a fit, and a
# mover at 2 m/s goes 0.1 m in a control period.
MOVER_SLACK_M = 0.15


@dataclass(frozen=True)
class MapParams(SafetyParams):
    """A map-using planner's map: `known` (the world's true obstacles, before the episode) or `sensed`."""

    map: str = "known"
    map_cell_m: float = 0.05  # the sensed costmap's cell
    replan_after_s: float = 5.0  # no progress of `progress_m` along the path in this long: plan again
    progress_m: float = 0.3
    off_path_m: float = 1.0  # further than this from the path: plan again
    max_replans: int = 5  # for no progress and leaving the path (a sensed map's blocked path always replans)
    lookahead_time_s: float = 1.0  # pure pursuit: lookahead = speed x this, within 0.4-2.0 m
    # Planning charged to simulated time (0: off, the default; simulated time then stands still while a planner
    # thinks): after each plan during the episode the robot goes on with its last command for this long, plus
    # this much per RRT* iteration the plan ran, before the new plan's command. Deterministic, unlike wall time.
    charge_per_plan_s: float = 0.0
    charge_per_iteration_s: float = 0.0

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.map not in PLANNED_MAP_MODES:
            raise ValueError(f"map must be one of {', '.join(PLANNED_MAP_MODES)}")
        if self.map_cell_m <= 0 or self.replan_after_s <= 0 or self.progress_m <= 0 or self.off_path_m <= 0:
            raise ValueError("map_cell_m, replan_after_s, progress_m and off_path_m must be positive")
        if self.max_replans < 0:
            raise ValueError("max_replans must be non-negative")
        if self.charge_per_plan_s < 0 or self.charge_per_iteration_s < 0:
            raise ValueError("charge_per_plan_s and charge_per_iteration_s must be non-negative")


def static_hits(obs: Observation) -> np.ndarray:
    """Which rays of the scan (R,) hit something the estimate has not seen move: the hits a map marks. A mover's
    ray still clears the space before it; the cells it left behind are cleared by the rays that cross them later."""
    assert obs.rays is not None
    hit = np.asarray(obs.rays.hit, dtype=bool)
    if obs.movers is None:
        return hit
    mark = hit.copy()
    mark[hit] = ~on_movers(obs.rays.ends_m[hit], obs.movers, MOVER_SLACK_M)
    return mark


class SensedMap:
    """The costmap of what the lidar has shown, and the free space a disc has in it.

    Given a prior map (`known`: shapes), it holds only what the prior leaves out: hits within
    `on_known_m` of a known shape are its surface, not news."""

    def __init__(self, task: Task, cell_m: float, known: Sequence[Shape] = (), on_known_m: float = 0.05) -> None:
        radius = task.robot.footprint_radius_m
        self.costmap = Costmap(task.bounds, cell_m, inscribed_m=radius, inflation_m=radius, near_weight=0.0,
                               outside_cost=10.0)
        self.fresh_m = np.zeros((0, 2))  # the points whose cells the last update marked for the first time
        self._known = GrownSet([GrownShape(s, 0.0) for s in known]) if known else None
        self._on_known_m = on_known_m
        self._watched, self._watched_arc_m, self._watched_radius_m = np.zeros((0, 2)), np.zeros(0), radius

    def update(self, obs: Observation) -> None:
        """Mark this step's hits, clear the space its rays crossed; keep the hits in cells that were free.
        Hits on what the estimate has seen move are no part of the map (`static_hits`)."""
        grid = self.costmap
        if self._known is not None:  # a prior map: only the hits it does not explain
            points = obs.rays.ends_m[obs.rays.hit] if obs.rays is not None else obs.static_surface_m()
            points = np.asarray(points, dtype=float).reshape(-1, 2)
            points = points[(self._known.point_clearance(points) > self._on_known_m)
                            & ~on_movers(points, obs.movers, MOVER_SLACK_M)]
            was = grid.occupied_at(points)
            grid.add_points(points)
        elif obs.rays is not None:
            mark = static_hits(obs)
            points = obs.rays.ends_m[mark]
            was = grid.occupied_at(points)
            grid.clear_rays(obs.rays.origin_m, obs.rays.ends_m, obs.rays.hit, mark=mark)
        else:  # a model without rays (the point mass): the estimate's static samples
            points = np.asarray(obs.static_surface_m(), dtype=float).reshape(-1, 2)
            was = grid.occupied_at(points)
            grid.add_points(points)
        self.fresh_m = points[~was]

    def occupied_points(self) -> np.ndarray:
        """The centres of the cells marked as obstacles, (K, 2)."""
        return self.costmap.centre_of(np.argwhere(self.costmap.occupied))

    def as_shapes(self) -> tuple[Shape, ...]:
        """The marked cells as discs covering them: what a prior map gains from the lidar."""
        return tuple(Circle((float(x), float(y)), self.costmap.res * math.sqrt(0.5)) for x, y in self.occupied_points())

    def watch(self, path: np.ndarray, arc_m: np.ndarray, radius_m: float) -> None:
        """Remember the points of a path just planned (its arc length at each) that are free for `radius_m` now,
        in the planner's own terms (the grid's lethal cells): `blocked` tells when one no longer is."""
        lethal, _ = self.costmap.cell_costs(radius_m)
        free = ~self._lethal_at(lethal, path)
        self._watched, self._watched_arc_m, self._watched_radius_m = path[free], arc_m[free], radius_m

    def blocked(self, from_arc_m: float) -> bool:
        """Has this update made a watched point ahead (arc >= from_arc_m) lethal, by more than a cell's slack?
        Checked only where one of the update's new cells comes within the radius of such a point.

        The slack: a path planned at the lethal boundary would otherwise be blocked by every cell of a wall
        seen a little better (measured on barn-tune: a replan at every other step, each a new path to settle
        on); the safety layer keeps the footprint's margin meanwhile."""
        ahead = self._watched[self._watched_arc_m >= from_arc_m]
        if len(self.fresh_m) == 0 or len(ahead) == 0:
            return False
        radius = self._watched_radius_m - self.costmap.res
        d = ahead[:, None, :] - self.fresh_m[None, :, :]
        near = np.any(np.einsum("ijk,ijk->ij", d, d) < radius * radius, axis=1)
        if not near.any():
            return False
        lethal, _ = self.costmap.cell_costs(radius)
        return bool(self._lethal_at(lethal, ahead[near]).any())

    def _lethal_at(self, lethal: np.ndarray, points: np.ndarray) -> np.ndarray:
        cells = np.clip(self.costmap.cell_of(points).reshape(-1, 2), 0, np.array(self.costmap.shape) - 1)
        return lethal[cells[:, 0], cells[:, 1]]

    def free_space(self, radius_m: float, goal_m: np.ndarray) -> GridFreeSpace:
        """The free space for a disc of `radius_m` (the cost-to-go to `goal_m` computed on it)."""
        self.costmap.compute(goal_m, radius_m)
        return GridFreeSpace(self.costmap)


class GridFreeSpace:
    """Free space on the sensed grid: a point is free where its cell is not lethal (and inside the grid);
    a segment where its samples, half a cell apart, all are. planners.freespace.FreeSpace's queries."""

    def __init__(self, costmap: Costmap) -> None:
        self.res = costmap.res
        self._origin = costmap.origin
        self._free = ~costmap.lethal
        self._rows = self._free.tolist()  # plain booleans: scalar look-ups without numpy's per-call cost
        self._x0, self._y0 = float(costmap.origin[0]), float(costmap.origin[1])
        self._nx, self._ny = costmap.shape

    def point_free(self, p: np.ndarray, tolerance_m: float = 0.0) -> bool:
        i, j = math.floor((float(p[0]) - self._x0) / self.res), math.floor((float(p[1]) - self._y0) / self.res)
        return 0 <= i < self._nx and 0 <= j < self._ny and self._rows[i][j]

    def segment_free(self, a: np.ndarray, b: np.ndarray, tolerance_m: float = 0.0) -> bool:
        """As segments_free for one segment, sample by sample (a sampling planner's many motion checks)."""
        ax, ay, bx, by = float(a[0]), float(a[1]), float(b[0]), float(b[1])
        count = int(math.ceil(math.hypot(bx - ax, by - ay) / (0.5 * self.res))) + 1
        rows, x0, y0, res, nx, ny = self._rows, self._x0, self._y0, self.res, self._nx, self._ny
        for k in range(count):
            t = k / (count - 1) if count > 1 else 0.0
            i, j = math.floor((ax + t * (bx - ax) - x0) / res), math.floor((ay + t * (by - ay) - y0) / res)
            if not (0 <= i < nx and 0 <= j < ny and rows[i][j]):
                return False
        return True

    def points_free(self, points: np.ndarray, tolerance_m: float = 0.0) -> np.ndarray:
        cells = np.floor((np.asarray(points, dtype=float).reshape(-1, 2) - self._origin) / self.res).astype(int)
        inside = (cells >= 0).all(axis=1) & (cells[:, 0] < self._nx) & (cells[:, 1] < self._ny)
        out = np.zeros(len(cells), dtype=bool)
        out[inside] = self._free[cells[inside, 0], cells[inside, 1]]
        return out

    def segments_free(self, a: np.ndarray, b: np.ndarray, tolerance_m: float = 0.0) -> np.ndarray:
        a, b = np.asarray(a, dtype=float).reshape(-1, 2), np.asarray(b, dtype=float).reshape(-1, 2)
        length = np.linalg.norm(b - a, axis=1)
        count = int(math.ceil(float(length.max(initial=0.0)) / (0.5 * self.res))) + 1
        t = np.linspace(0.0, 1.0, count)
        samples = a[:, None, :] + t[None, :, None] * (b - a)[:, None, :]
        return np.asarray(self.points_free(samples.reshape(-1, 2)).reshape(len(a), count).all(axis=1))


def grid_path(space: GridFreeSpace, costmap: Costmap, start_m: np.ndarray, goal_m: np.ndarray) -> np.ndarray:
    """The cost-to-go's path from start to goal (cell centres), pulled taut where the segments are free;
    empty where the goal cannot be reached."""
    cells = costmap.path_from(start_m)
    if len(cells) == 0:
        return cells
    path = np.vstack([np.asarray(start_m, dtype=float)[None], cells, np.asarray(goal_m, dtype=float)[None]])
    if not space.segment_free(path[-2], path[-1]):
        path = path[:-1]
    taut = [0]
    while taut[-1] < len(path) - 1:  # the farthest point visible from the last kept one, in one pass
        i, j = taut[-1], taut[-1] + 1
        while j + 1 < len(path) and space.segment_free(path[i], path[j + 1]):
            j += 1
        taut.append(j)
    return path[taut]


def reachable_tier(sensed: SensedMap, tiers: list[Any], start_m: np.ndarray,
                   goal_m: np.ndarray) -> tuple[Any, GridFreeSpace] | None:
    """The first footprint tier (planners.shortest.Footprint) whose grid reaches the goal from the start."""
    for footprint in tiers:
        space = sensed.free_space(footprint.radius_m, goal_m)
        if len(sensed.costmap.path_from(start_m, max_cells=1)):
            return footprint, space
    return None


UNMAPPED_M = 0.1  # a hit this far outside every known shape is not its surface (10 x the lidar's noise)


class UnmappedWatch:
    """Tells when a scan hits something near the robot that a complete known map does not hold: on such a map
    only a mover can be, and until the estimate has seen it move it is one more surface in the scan."""

    def __init__(self, known: Sequence[Shape]) -> None:
        self._known = GrownSet([GrownShape(s, 0.0) for s in known]) if known else None

    def sees(self, obs: Observation, reach_m: float) -> bool:
        """Whether a ray of this scan hit, within `reach_m` of the robot, what no known shape explains (never,
        without rays: the point mass's model gives the known obstacles' own samples)."""
        if obs.rays is None:
            return False
        points = np.asarray(obs.rays.ends_m[obs.rays.hit], dtype=float).reshape(-1, 2)
        offset = points - np.asarray(obs.position_m, dtype=float)
        points = points[np.einsum("ij,ij->i", offset, offset) <= reach_m * reach_m]
        if not len(points):
            return False
        return self._known is None or bool(np.any(self._known.point_clearance(points) > UNMAPPED_M))


def follow_behind(follower: PathFollower, safety: SafetyLayer, obs: Observation, speed_m_s: float) -> Command:
    """The follower's command through the safety layer. Where the layer does not let the follower turn in place
    (it would brake first, the robot still moving faster than `safety_braking_speed_m_s`; or back up or stop,
    the turning footprint meeting a surface: a path on a map with a footprint tier smaller than the turning disc
    can pass where the rectangle cannot turn), the follower's arc, if the layer lets it advance. So on a sensed
    map a moving robot does not stop to turn in place: it turns on its arc, behind the layer.

    Backing up there only brought the robot back to the same place, where the follower turned again (measured
    on barn-tune: 5 of its 17 stuck sensed-map episodes went back and forth so for their last 12 s). The follower
    is asked twice in such a step; its progress along the path is the same both times but where the path comes
    back within 200 points (10 m) of the robot, which the second call may take for progress."""
    command = follower.act(obs, speed_m_s)
    safe = safety.filter(obs, command)
    if command.linear_m_s > 0 or safe.info.get("safety") not in ("braking", "reversing", "stopped"):
        return safe
    arc = follower.act(obs, speed_m_s, rotate=False)
    if arc.linear_m_s <= 0:
        return safe
    driven = safety.filter(obs, arc)
    if driven.linear_m_s <= safety.params.safety_creep_m_s:
        return safe
    return replace(driven, info={**driven.info, "turn_refused": True})


def planning_charge_s(params: MapParams, stats: dict[str, Any]) -> float:
    """The simulated time a plan is charged (MapParams.charge_per_plan_s, charge_per_iteration_s)."""
    return params.charge_per_plan_s + params.charge_per_iteration_s * float(stats.get("iterations") or 0)


@dataclass
class PlanRecord:
    """Each plan of an episode: how many, why, and how long they took (wall time)."""

    plans: int = 0
    failures: int = 0
    grid_paths: int | None = None  # RRT*'s plans only: those that took the grid's path where it found none
    by_reason: dict[str, int] | None = None
    time_s: float = 0.0
    max_time_s: float = 0.0

    def add(self, reason: str, seconds: float, failed: bool, stats: dict[str, Any] | None = None) -> None:
        """One plan; `stats`, where given: the plan's own (which solution it took)."""
        self.by_reason = self.by_reason or dict.fromkeys(REPLAN_REASONS, 0)
        self.plans += 1
        self.failures += failed
        if stats is not None and "solution" in stats:  # (a plan of RRT*'s)
            self.grid_paths = (self.grid_paths or 0) + (stats["solution"] == "grid")
        if reason in self.by_reason:
            self.by_reason[reason] += 1
        self.time_s += seconds
        self.max_time_s = max(self.max_time_s, seconds)

    def budgeted(self) -> int:
        """The replans that `max_replans` limits: for leaving the path and for no progress (a blocked path's
        replans are not limited)."""
        reasons = self.by_reason or {}
        return reasons.get("off_path", 0) + reasons.get("no_progress", 0)

    def stats(self) -> dict[str, Any]:
        reasons = self.by_reason or dict.fromkeys(REPLAN_REASONS, 0)
        return {"plans": self.plans, "replans": max(self.plans - 1, 0), "plan_failures": self.failures,
                **({} if self.grid_paths is None else {"grid_paths": self.grid_paths}),
                **{f"replans_{k}": v for k, v in reasons.items()},
                "replan_time_s": self.time_s, "max_plan_time_s": self.max_time_s}


class Progress:
    """Progress along a path (its arc length reached), to tell when the robot has made none for a while."""

    def __init__(self, time_s: float) -> None:
        self.best_m = 0.0
        self.since_s = time_s

    def update(self, arc_m: float, time_s: float, step_m: float) -> None:
        if arc_m >= self.best_m + step_m:
            self.best_m, self.since_s = arc_m, time_s

    def stalled(self, time_s: float, after_s: float) -> bool:
        return time_s - self.since_s > after_s


class MapPathFollowing(PathFollowing):
    """A global planner that plans a path, on the known map in `reset` or on the sensed one after the first
    scan (and again when due), and follows it; behind the safety layer when the map is sensed, wherever
    something is seen to move, and, on a complete known map, wherever the scan shows what the map does not hold.
    On a complete known map it plans again only where evading movers has taken it off its path.

    Subclasses give `plan_known(task)` and `plan_sensed(task, sensed)`, each returning (path, stats), and
    raising PlanningError where there is none.
    """

    params: MapParams

    def plan_known(self, task: Task) -> tuple[np.ndarray, dict[str, Any]]:
        raise NotImplementedError

    def plan_sensed(self, task: Task, sensed: SensedMap) -> tuple[np.ndarray, dict[str, Any]]:
        raise NotImplementedError

    def reset(self, task: Task) -> None:
        super().reset(task)
        self.sensed: SensedMap | None = None
        self.safety: SafetyLayer | None = None
        self._unmapped = UnmappedWatch(task.known_obstacles or ())
        self._failed_at: np.ndarray | None = None  # where a plan back to a path last failed (complete map)
        self.record = PlanRecord()
        self.progress = Progress(0.0)
        self._radius_m = task.robot.footprint_radius_m
        if self.params.map == "known":
            path, stats = self.plan_known(task)
            self._stats = dict(stats)
            self.follow(path, task, self.params.lookahead_time_s)
            self.record.add("first", float(stats.get("planning_time_s", 0.0)), failed=False)
            if self.params.safety == "on":  # used where the scan shows what the map does not hold (a mover)
                self.safety = SafetyLayer(task.robot, self.params, task.control_period_s, task.bounds)
            if not task.prior_map:
                return  # a map known to be complete: plan once, follow, never look
            self.sensed = SensedMap(task, self.params.map_cell_m, known=task.known_obstacles or ())
            assert self.follower is not None
            self._radius_m = float(stats.get("footprint_radius_m", self._radius_m))
            self.sensed.watch(self.follower.path, self.follower.arc, self._radius_m)
        else:
            self.sensed = SensedMap(task, self.params.map_cell_m)
        if self.params.safety == "on":
            self.safety = SafetyLayer(task.robot, self.params, task.control_period_s, task.bounds)

    def act(self, obs: Observation) -> Command:
        if self.sensed is None:
            hold_s = self._back_to_a_path(obs) if obs.movers is not None else 0.0
            command = super().act(obs)
            if hold_s > 0:
                command = replace(command, info={**command.info, "hold_s": hold_s})
            if self.safety is not None:
                # No map holds a mover: the layer minds them, and, before anything is seen to move, whatever the
                # scan shows within its reach that the map does not explain (a mover not yet classed as one).
                if obs.movers is not None or self._unmapped.sees(obs, self.safety.reach_m):
                    command = self.safety.filter(obs, command)
                    self._speed_m_s = command.linear_m_s
                else:
                    self.safety.note_pose(obs)
            return command
        self.sensed.update(obs)
        reason = self._due(obs)
        hold_s = self._plan_here(obs, reason) if reason is not None else 0.0
        if self.follower is None:  # no path on what has been seen yet: stand and look
            command = Command(np.zeros(2), 0.0, 0.0, {"mode": "no path", "waiting": True})
        elif self.safety is not None:
            command = follow_behind(self.follower, self.safety, obs, self._speed_m_s)
        else:
            command = self.follower.act(obs, self._speed_m_s)
        self._speed_m_s = command.linear_m_s
        if hold_s > 0:
            command = replace(command, info={**command.info, "hold_s": hold_s})
        return command

    def _back_to_a_path(self, obs: Observation) -> float:
        """On a complete known map, among movers: where evading them has taken the robot farther than
        `off_path_m` from its path, a new path on the map from here (at most `max_replans` tries); the
        simulated time it is charged. Followed back, the old path had led into the clutter beside it: robots
        stood stuck there, metres from it. Without movers the robot never leaves the path so far, and a static
        world's episode is what it was."""
        follower, task = self.follower, self.task
        assert follower is not None and task is not None
        if self.record.budgeted() >= self.params.max_replans:
            return 0.0
        if nearest_point_index(follower.path[follower.index:][:80], obs.position_m)[1] <= self.params.off_path_m:
            return 0.0
        if self._failed_at is not None and float(np.linalg.norm(obs.position_m - self._failed_at)) < \
                self.params.progress_m:
            return 0.0  # no path from here a moment ago: tried again once the robot has moved
        started = time.perf_counter()
        try:
            path, stats = self.plan_known(replace(task, start_m=(float(obs.position_m[0]), float(obs.position_m[1]))))
        except PlanningError:  # (the footprint too near something to start from)
            self.record.add("off_path", time.perf_counter() - started, failed=True)
            self._failed_at = np.array(obs.position_m, dtype=float)
            return self.params.charge_per_plan_s
        self._failed_at = None
        self.record.add("off_path", time.perf_counter() - started, failed=False)
        pursuit = replace(PursuitParams(), lookahead_time_s=self.params.lookahead_time_s)
        self.follower = PathFollower(path, task.robot, pursuit, obstacles=task.known_obstacles, under_way=True)
        self.path = self.follower.path
        return planning_charge_s(self.params, stats)

    def _due(self, obs: Observation) -> str | None:
        """Why to plan again now (REPLAN_REASONS, or "first"), or None."""
        if self.follower is None:
            return "first" if self.record.plans == 0 else "no_progress"
        follower = self.follower
        self.progress.update(float(follower.arc[follower.index]), obs.time_s, self.params.progress_m)
        assert self.sensed is not None
        if self.sensed.blocked(float(follower.arc[follower.index])):
            return "blocked"
        if self.record.budgeted() < self.params.max_replans:
            if nearest_point_index(follower.path[follower.index:][:80], obs.position_m)[1] > self.params.off_path_m:
                return "off_path"
            if self.progress.stalled(obs.time_s, self.params.replan_after_s):
                return "no_progress"
        return None

    def _plan_here(self, obs: Observation, reason: str) -> float:
        """Plan from here; the simulated time the plan is charged."""
        assert self.task is not None and self.sensed is not None
        here = replace(self.task, start_m=(float(obs.position_m[0]), float(obs.position_m[1])))
        prior = None
        if self.params.map == "known":  # the prior map and what the lidar has added to it
            prior = (*(here.known_obstacles or ()), *self.sensed.as_shapes())
        started = time.perf_counter()
        try:
            if prior is not None:
                path, stats = self.plan_known(replace(here, known_obstacles=prior))
            else:
                path, stats = self.plan_sensed(here, self.sensed)
        except PlanningError:
            self.record.add(reason, time.perf_counter() - started, failed=True)
            self.progress = Progress(obs.time_s)  # keep what it had; try again after another wait
            return self.params.charge_per_plan_s
        self.record.add(reason, time.perf_counter() - started, failed=False, stats=None if prior is not None else stats)
        self._stats.update({k: v for k, v in stats.items() if k.startswith("footprint")})
        pursuit = replace(PursuitParams(), lookahead_time_s=self.params.lookahead_time_s)
        self.follower = PathFollower(path, self.task.robot, pursuit, obstacles=prior,
                                     surface_points=None if prior is not None else self.sensed.occupied_points(),
                                     under_way=reason != "first")
        self.path = self.follower.path
        self._radius_m = float(stats.get("footprint_radius_m", self._radius_m))
        self.sensed.watch(self.follower.path, self.follower.arc, self._radius_m)
        self.progress = Progress(obs.time_s)
        return planning_charge_s(self.params, stats)

    def stats(self) -> dict[str, Any]:
        out = super().stats()
        if self.sensed is not None or self.record.plans > 1:  # (a complete known map's: only where it replanned)
            out.update(self.record.stats())
        return out
