"""`apf-guided`: the paper's tangential field, pulled along a global RRT* path by a moving carrot.

The hybrid keeps what each half is good at: RRT* on the map knows which way round the maze
goes (completeness), the field reacts to what the lidar sees (reactivity). The carrot is the
point `carrot_m` further along the path than the robot's progress; attraction pulls towards it,
the estimate's obstacles repel (turned tangent, as in the paper), and the safety layer sets the
speed. Where the path's own clearance (the footprint rectangle, heading along the path, against
the map) falls below `tight_m` within the next metre, the field gives way to rrtstar's path follower:
in BARN's gaps, a few centimetres wider than the robot, the repulsion from both sides only pushes
the robot off the one line that fits (measured on barn-tune: see the README). When the robot makes
no progress along the path for `replan_after_s`, or strays more than `off_path_m` from it, RRT*
plans again from where it stands (at most `max_replans` times).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from planners.apf import TangentialApf, TangentialParams
from planners.base import Command, Observation, PlannerEntry, Task
from planners.field import FieldTerms, field_terms
from planners.pursuit import PathFollower, PursuitParams, densify
from planners.rrtstar import PlanningError, RrtStarParams, plan_rrtstar, plan_rrtstar_sensed
from planners.sensed import MapParams, PlanRecord, SensedMap, UnmappedWatch, follow_behind, planning_charge_s


@dataclass(frozen=True)
class GuidedParams(MapParams, TangentialParams):
    rho_0_m: float = 0.6  # the path keeps clear of the map already: repel only what comes close
    carrot_m: float = 0.5  # how far along the path, beyond the robot's progress, the attraction points
    iterations: int = 5000  # RRT*'s (see rrtstar); its other settings are rrtstar's defaults
    tight_m: float = 0.2  # the path's footprint clearance below which the path is followed, not the field

    def __post_init__(self) -> None:
        super().__post_init__()  # the map's checks, then the field's, then the safety layer's
        if self.carrot_m <= 0:
            raise ValueError("carrot_m must be positive")
        if self.tight_m < 0:
            raise ValueError("tight_m must be non-negative")
        if self.iterations < 1:
            raise ValueError("iterations must be at least 1")


class GuidedApf(TangentialApf):
    name = "apf-guided"
    Params = GuidedParams
    uses_map = True

    def __init__(self, params: GuidedParams) -> None:
        super().__init__(params)
        self.path = np.zeros((0, 2))
        self._arc = np.zeros(0)
        self._index = 0
        self._carrot = np.zeros(2)
        self._best_arc_m = 0.0
        self._best_time_s = 0.0
        self._stats: dict[str, Any] = {}
        self.follower: PathFollower | None = None
        self._speed_m_s = 0.0
        self._hold_s = 0.0  # the simulated time this step's planning is charged (MapParams.charge_*)

    def reset(self, task: Task) -> None:
        super().reset(task)
        self._stats = {"planning_time_s": 0.0, "path_following_steps": 0}
        self.sensed = None
        if self.params.map == "sensed":
            self.sensed = SensedMap(task, self.params.map_cell_m)
        elif task.prior_map:  # a map out of date: watch for what it leaves out
            self.sensed = SensedMap(task, self.params.map_cell_m, known=task.known_obstacles or ())
        self._unmapped = UnmappedWatch(task.known_obstacles or ())
        self.record = PlanRecord()
        self.path = np.zeros((0, 2))
        self.follower = None
        if self.params.map == "known":
            self._plan(task, 0.0)
            self._stats.update(first_plan=dict(self._last_plan_stats))
            self.record.add("first", float(self._last_plan_stats.get("planning_time_s", 0.0)), failed=False)

    def _plan(self, task: Task, time_s: float) -> None:
        rrtstar = RrtStarParams(iterations=self.params.iterations)
        if self.params.map == "sensed":
            assert self.sensed is not None
            result = plan_rrtstar_sensed(task, rrtstar, self.sensed)
        else:
            if self.sensed is not None:  # the prior map and what the lidar has added to it
                task = replace(task, known_obstacles=(*(task.known_obstacles or ()), *self.sensed.as_shapes()))
            result = plan_rrtstar(task, rrtstar)
        self._last_plan_stats = result.stats
        self._stats["planning_time_s"] += float(result.stats.get("planning_time_s", 0.0))
        self.path = densify(result.path)
        pursuit = replace(PursuitParams(), lookahead_time_s=self.params.lookahead_time_s)
        surface = self.sensed.occupied_points() if self.params.map == "sensed" and self.sensed is not None else None
        self.follower = PathFollower(result.path, task.robot, pursuit, obstacles=task.known_obstacles,
                                     surface_points=surface, under_way=self.follower is not None)
        self._speed_m_s = task.robot.max_speed_m_s
        self._arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(self.path, axis=0), axis=1))])
        self._index = 0
        self._best_arc_m = 0.0
        self._best_time_s = time_s
        if self.sensed is not None:
            radius = float(result.stats.get("footprint_radius_m") or task.robot.footprint_radius_m)
            self.sensed.watch(self.path, self._arc, radius)

    def _replan(self, obs: Observation, reason: str = "no_progress") -> None:
        """Plan from where the robot stands (the first plan too, on a sensed map); the simulated time it is
        charged is held for the command of this step."""
        assert self.task is not None
        first = self.follower is None
        started = time.perf_counter()
        try:
            self._plan(replace(self.task, start_m=(float(obs.position_m[0]), float(obs.position_m[1]))), obs.time_s)
            failed = False
            self._hold_s += planning_charge_s(self.params, self._last_plan_stats)
        except PlanningError:
            # e.g. the robot stands closer to a wall than the plan's margin (counted by the record)
            self._best_time_s = obs.time_s  # keep the old path; try again after another wait
            failed = True
            self._hold_s += self.params.charge_per_plan_s
        self.record.add("first" if first else reason, time.perf_counter() - started, failed,
                        None if failed or self.params.map != "sensed" else self._last_plan_stats)
        if first and not failed:
            self._stats.update(first_plan=dict(self._last_plan_stats))

    def _follow(self, obs: Observation) -> float:
        """Advance the progress along the path; the distance from the path."""
        window = slice(self._index, min(len(self.path), self._index + 80))
        d = np.linalg.norm(self.path[window] - obs.position_m, axis=1)
        self._index += int(np.argmin(d))
        if self._arc[self._index] >= self._best_arc_m + self.params.progress_m:
            self._best_arc_m = float(self._arc[self._index])
            self._best_time_s = obs.time_s
        k = int(np.searchsorted(self._arc, self._arc[self._index] + self.params.carrot_m))
        self._carrot = self.path[min(k, len(self.path) - 1)]
        return float(np.min(d))

    def act(self, obs: Observation) -> Command:
        self._hold_s = 0.0
        command = self._act(obs)
        if self._hold_s > 0:
            command = replace(command, info={**command.info, "hold_s": self._hold_s})
        return command

    def _act(self, obs: Observation) -> Command:
        p = self.params
        if self.sensed is not None:
            assert self.task is not None
            self.sensed.update(obs)
            if self.follower is None:
                self._replan(obs, "first")
                if self.follower is None:  # nothing to follow on what has been seen yet: stand and look
                    return Command(np.zeros(2), 0.0, 0.0, {"mode": "no path", "waiting": True})
            elif self.sensed.blocked(float(self._arc[self._index])):
                self._replan(obs, "blocked")
        off_path = self._follow(obs)
        near_end = self._arc[-1] - self._arc[self._index] < p.carrot_m
        if self.record.budgeted() < p.max_replans and not near_end and (
                off_path > p.off_path_m or obs.time_s - self._best_time_s > p.replan_after_s):
            self._replan(obs, "off_path" if off_path > p.off_path_m else "no_progress")
            self._follow(obs)
        assert self.follower is not None
        on_path = self.follower.act(obs, self._speed_m_s)  # keeps the follower's progress, used or not
        clearance = self.follower.clearance_m
        ahead = clearance[self.follower.index:self.follower.index + 20] if clearance is not None else None
        if ahead is not None and len(ahead) and float(ahead.min()) < p.tight_m:
            command, mode = on_path, "path"
            # A path on a map that can be wrong, or among movers no map holds: behind the safety layer.
            if self.sensed is not None and self._safety is not None:
                command = follow_behind(self.follower, self._safety, obs, self._speed_m_s)
            elif self._safety is not None and (obs.movers is not None
                                               or self._unmapped.sees(obs, self._safety.reach_m)):
                command = self._safety.filter(obs, command)
            self._stats["path_following_steps"] += 1
            self._last_field = None  # no field drives this step: none is drawn
        else:
            command, mode = super().act(obs), "field"
        self._speed_m_s = command.linear_m_s
        info = dict(command.info)
        info.update(carrot=self._carrot.copy(), mode=mode)
        return Command(command.direction, command.linear_m_s, command.angular_rad_s, info)

    def terms(self, position: np.ndarray, points: np.ndarray) -> FieldTerms:
        assert self.task is not None, "reset() first"
        p = self.params
        return field_terms(position, self._carrot, points, k=p.k, eta=p.eta, rho_0_m=p.rho_0_m, n=p.n,
                           robot_radius_m=self.task.robot.footprint_radius_m, min_rho_m=p.min_rho_m)

    def overlay(self) -> dict[str, np.ndarray]:
        drawn = super().overlay()
        if len(self.path):
            drawn.update(global_path=self.path, carrot=self._carrot[None, :].copy())
        return drawn

    def stats(self) -> dict[str, Any]:
        out: dict[str, Any] = {"replans": max(self.record.plans - 1, 0), "replan_failures": self.record.failures,
                               **self._stats}
        first = out.pop("first_plan", {})
        out.update({k: v for k, v in first.items() if k in ("footprint", "iterations", "path_cost_m")})
        if self.sensed is not None:
            out.update(self.record.stats())
        return out


def entries() -> list[PlannerEntry]:
    return [PlannerEntry("apf-guided", "the tangential field pulled along an RRT* path by a moving carrot; "
                                       "replans when blocked; map=sensed: the path on the lidar's costmap",
                         GuidedParams, GuidedApf, True, map_modes=("known", "sensed"))]

