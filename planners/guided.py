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

from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from planners.apf import TangentialApf, TangentialParams
from planners.base import Command, Observation, PlannerEntry, Task
from planners.field import FieldTerms, field_terms
from planners.pursuit import PathFollower, PursuitParams, densify
from planners.rrtstar import PlanningError, RrtStarParams, plan_rrtstar


@dataclass(frozen=True)
class GuidedParams(TangentialParams):
    rho_0_m: float = 0.6  # the path keeps clear of the map already: repel only what comes close
    carrot_m: float = 0.5  # how far along the path, beyond the robot's progress, the attraction points
    replan_after_s: float = 5.0  # no progress of `progress_m` along the path in this long: plan again
    progress_m: float = 0.3
    off_path_m: float = 1.0  # further than this from the path: plan again
    max_replans: int = 5
    iterations: int = 5000  # RRT*'s (see rrtstar); its other settings are rrtstar's defaults
    tight_m: float = 0.2  # the path's footprint clearance below which the path is followed, not the field

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.carrot_m <= 0 or self.replan_after_s <= 0 or self.progress_m <= 0 or self.off_path_m <= 0:
            raise ValueError("carrot_m, replan_after_s, progress_m and off_path_m must be positive")
        if self.tight_m < 0:
            raise ValueError("tight_m must be non-negative")
        if self.max_replans < 0 or self.iterations < 1:
            raise ValueError("max_replans must be non-negative, iterations at least 1")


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

    def reset(self, task: Task) -> None:
        super().reset(task)
        self._stats = {"replans": 0, "replan_failures": 0, "planning_time_s": 0.0, "path_following_steps": 0}
        self._plan(task, 0.0)
        self._stats.update(first_plan=dict(self._last_plan_stats))

    def _plan(self, task: Task, time_s: float) -> None:
        result = plan_rrtstar(task, RrtStarParams(iterations=self.params.iterations))
        self._last_plan_stats = result.stats
        self._stats["planning_time_s"] += float(result.stats.get("planning_time_s", 0.0))
        self.path = densify(result.path)
        self.follower = PathFollower(result.path, task.robot, PursuitParams(), obstacles=task.known_obstacles)
        self._speed_m_s = task.robot.max_speed_m_s
        self._arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(self.path, axis=0), axis=1))])
        self._index = 0
        self._best_arc_m = 0.0
        self._best_time_s = time_s

    def _replan(self, obs: Observation) -> None:
        assert self.task is not None
        self._stats["replans"] += 1
        try:
            self._plan(replace(self.task, start_m=(float(obs.position_m[0]), float(obs.position_m[1]))), obs.time_s)
        except PlanningError:
            self._stats["replan_failures"] += 1  # e.g. the robot stands closer to a wall than the plan's margin
            self._best_time_s = obs.time_s  # keep the old path; try again after another wait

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
        p = self.params
        off_path = self._follow(obs)
        near_end = self._arc[-1] - self._arc[self._index] < p.carrot_m
        if self._stats["replans"] < p.max_replans and not near_end and (
                off_path > p.off_path_m or obs.time_s - self._best_time_s > p.replan_after_s):
            self._replan(obs)
            self._follow(obs)
        assert self.follower is not None
        on_path = self.follower.act(obs, self._speed_m_s)  # keeps the follower's progress, used or not
        clearance = self.follower.clearance_m
        ahead = clearance[self.follower.index:self.follower.index + 20] if clearance is not None else None
        if ahead is not None and len(ahead) and float(ahead.min()) < p.tight_m:
            command, mode = on_path, "path"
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
        out = dict(self._stats)
        first = out.pop("first_plan", {})
        out.update({k: v for k, v in first.items() if k in ("footprint", "iterations", "path_cost_m")})
        return out


def entries() -> list[PlannerEntry]:
    return [PlannerEntry("apf-guided", "the tangential field pulled along an RRT* path by a moving carrot; "
                                       "replans when blocked", GuidedParams, GuidedApf, True)]

