"""OMPL's (informed) RRT* in the plane, planned once on the true map, followed by regulated pure pursuit.

Geometry in tiers (planners.shortest.footprint_tiers): the circumscribed disc plus `margin_m`
where that has a path, else the disc alone; the exact shortest path decides which before RRT*
runs, so RRT* never spends its iterations where no path exists. State validity: a point
outside every obstacle grown by the tier's radius, inside the world's bounds. Motions are
checked exactly, as segments against the grown obstacles (a custom OMPL MotionValidator), so
there is no checking resolution to miss a thin obstacle.
Effort: at least `iterations`, then on until the first exact solution, up to `max_iterations`.
On a sensed map (planners.sensed) the grid already holds a path where RRT* is asked for one, so RRT* goes
on only up to `sensed_max_iterations`, and where it has found none by then (a passage too narrow for its
samples: 200,000 iterations, 43 s, had been spent at each control step of a blocked path on DynaBARN), the
robot follows the grid's own path, pulled taut, each of its segments checked as RRT*'s motions are.
Reproducible: the seed is set with `ompl.util.RNG.setSeed` before the planner exists and the
planner stops on iteration counts; a time budget is available but is not reproducible.
The follower (planners.pursuit) slows and shortens its lookahead where the footprint's
clearance along the path is small.
"""

from __future__ import annotations

import gc
import math
import time
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from planners.base import PlannerEntry, PlanningError, Task
from planners.freespace import ClearanceGrid
from planners.geometry import GrownSet, GrownShape
from planners.sensed import GridFreeSpace, MapParams, MapPathFollowing, SensedMap, grid_path, reachable_tier
from planners.shortest import Footprint, choose_footprint, footprint_tiers

__all__ = ["PlanResult", "PlanningError", "RrtStar", "RrtStarParams", "plan_rrtstar", "plan_rrtstar_sensed"]


@dataclass(frozen=True)
class RrtStarParams(MapParams):
    iterations: int = 5000  # at least this many (reproducible)
    max_iterations: int = 200000  # past `iterations` only until the first exact solution, up to this cap
    sensed_max_iterations: int = 20000  # the cap on a sensed map, where the grid's path is there to take instead
    informed: bool = True  # informed sampling once a solution exists (OMPL's InformedRRTstar)
    time_budget_s: float = 0.0  # > 0: stop on wall time instead; the result is marked not reproducible
    range_m: float = 1.0  # longest edge (tuned on barn-tune); 0 lets OMPL choose (a fifth of the space's extent)
    goal_bias: float = 0.05
    margin_m: float = 0.05  # tier 1: clearance beyond the circumscribed radius (tier 2 plans without it)
    goal_tolerance_m: float = 0.05  # how near the goal the tree must reach
    verbose: bool = False  # OMPL's own log (stderr)

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.iterations < 1 or self.max_iterations < self.iterations or self.sensed_max_iterations < 1:
            raise ValueError("iterations and sensed_max_iterations must be at least 1, max_iterations at least "
                             "iterations")
        if self.time_budget_s < 0 or self.range_m < 0 or self.margin_m < 0 or self.goal_tolerance_m <= 0:
            raise ValueError("time_budget_s, range_m and margin_m must be non-negative, goal_tolerance_m positive")
        if not 0.0 <= self.goal_bias <= 1.0:
            raise ValueError("goal_bias must lie in [0, 1]")
        if self.lookahead_time_s <= 0:
            raise ValueError("lookahead_time_s must be positive")


@dataclass(frozen=True)
class PlanResult:
    path: np.ndarray  # (K, 2)
    stats: dict[str, Any]


def plan_rrtstar(task: Task, params: RrtStarParams) -> PlanResult:
    """Plan on the known map with OMPL; every OMPL object is released before returning (no leaks at exit)."""
    if task.known_obstacles is None:
        raise PlanningError("rrtstar needs the map (known_obstacles)")
    footprint, optimum = choose_footprint(task, params.margin_m, within_bounds=True)
    grown = GrownSet([GrownShape(s, footprint.radius_m) for s in task.known_obstacles])
    try:
        return _exact(_plan(task, params, ClearanceGrid.within_budget(grown, task.bounds), footprint,
                            optimum.length_m, params.max_iterations))
    finally:
        gc.collect()  # the validator and the space information refer to each other


def plan_rrtstar_sensed(task: Task, params: RrtStarParams, sensed: SensedMap) -> PlanResult:
    """Plan on the sensed map's grid, for the first footprint tier that reaches the goal on it; where RRT* finds
    no path within `sensed_max_iterations`, the grid's own (module docstring)."""
    start, goal = np.asarray(task.start_m, dtype=float), np.asarray(task.goal_m, dtype=float)
    chosen = reachable_tier(sensed, footprint_tiers(task.robot, params.margin_m), start, goal)
    if chosen is None:
        raise PlanningError("no path on the sensed map for any footprint tier")
    footprint, space = chosen
    lead = np.zeros((0, 2))
    if not space.point_free(start):  # nearer an obstacle than the tier allows: plan from the nearest free cell
        lead, start = start[None], sensed.costmap.path_from(start, max_cells=1)[0]
        task = replace(task, start_m=(float(start[0]), float(start[1])))
    cap = max(params.iterations, min(params.max_iterations, params.sensed_max_iterations))
    try:
        result = _plan(task, params, space, footprint, math.nan, cap)
    finally:
        gc.collect()
    if result.stats["solution"] != "exact":  # (start: where RRT* started, past the lead)
        path = grid_path(space, sensed.costmap, start, goal)
        if (len(path) < 2 or float(np.linalg.norm(path[-1] - goal)) > params.goal_tolerance_m
                or not all(space.segment_free(a, b) for a, b in zip(path[:-1], path[1:]))):
            _exact(result)  # (raises: no path of either kind to the goal)
        result = PlanResult(path, {**result.stats, "solution": "grid",
                                   "path_cost_m": float(np.sum(np.linalg.norm(np.diff(path, axis=0), axis=1)))})
    return PlanResult(np.vstack([lead, result.path]), result.stats)


def _plan(task: Task, params: RrtStarParams, free_space: ClearanceGrid | GridFreeSpace, footprint: Footprint,
          optimum_m: float, max_iterations: int) -> PlanResult:
    """RRT* up to `max_iterations`: the exact solution's path, or an empty one (`stats["solution"]` says which)."""
    import ompl.base as ob
    import ompl.geometric as og
    import ompl.util as ou

    if params.verbose:
        ou.setLogLevel(ou.LOG_INFO)
    else:
        ou.setLogLevel(ou.LOG_NONE)
    ou.RNG.setSeed(int(task.seed) + 1)  # before any planner or sampler of this episode exists; OMPL wants > 0
    xmin, ymin, xmax, ymax = task.bounds

    space = ob.RealVectorStateSpace(2)
    bounds = ob.RealVectorBounds(2)
    bounds.setLow(0, xmin)
    bounds.setLow(1, ymin)
    bounds.setHigh(0, xmax)
    bounds.setHigh(1, ymax)
    space.setBounds(bounds)
    si = ob.SpaceInformation(space)

    def valid(state: Any) -> bool:
        return free_space.point_free(np.array([state[0], state[1]]))

    class SegmentValidator(ob.MotionValidator):
        """Exact: the segment between two states keeps clear of every grown obstacle."""

        def checkMotion(self, s1: Any, s2: Any, *last_valid: Any) -> bool:  # noqa: N802 (OMPL's name)
            return free_space.segment_free(np.array([s1[0], s1[1]]), np.array([s2[0], s2[1]]))

    si.setStateValidityChecker(valid)
    validator = SegmentValidator(si)
    si.setMotionValidator(validator)
    si.setup()
    start, goal = space.allocState(), space.allocState()
    start[0], start[1] = task.start_m
    goal[0], goal[1] = task.goal_m
    for name, state in (("start", start), ("goal", goal)):
        if not valid(state):
            raise PlanningError(f"the {name} is inside an obstacle grown by the footprint ({footprint.label})")
    pdef = ob.ProblemDefinition(si)
    pdef.setStartAndGoalStates(start, goal, params.goal_tolerance_m)
    pdef.setOptimizationObjective(ob.PathLengthOptimizationObjective(si))
    planner = og.InformedRRTstar(si) if params.informed else og.RRTstar(si)
    planner.setProblemDefinition(pdef)
    if params.range_m > 0:
        planner.setRange(params.range_m)
    planner.setGoalBias(params.goal_bias)
    planner.setup()

    first: dict[str, float] = {}
    started = time.perf_counter()

    def done() -> bool:
        if not first and math.isfinite(planner.bestCost().value()):
            first["iteration"] = planner.numIterations()
            first["time_s"] = time.perf_counter() - started
        if params.time_budget_s > 0:
            return time.perf_counter() - started >= params.time_budget_s
        count = planner.numIterations()
        return count >= max_iterations or (count >= params.iterations and bool(first))

    status = planner.solve(ob.PlannerTerminationCondition(done))
    planning_time_s = time.perf_counter() - started
    exact = bool(pdef.hasExactSolution())
    approximate = bool(pdef.hasApproximateSolution()) and not exact
    path = np.zeros((0, 2))
    cost = math.inf
    if exact:
        solution = pdef.getSolutionPath()
        path = np.array([[solution.getState(i)[0], solution.getState(i)[1]] for i in range(solution.getStateCount())])
        cost = float(solution.length())
    data = ob.PlannerData(si)
    planner.getPlannerData(data)
    stats = {
        "planning_time_s": planning_time_s,
        "iterations": int(planner.numIterations()),
        "first_solution_iteration": first.get("iteration"),
        "first_solution_time_s": first.get("time_s"),
        "path_cost_m": cost if exact else None,
        "tree_states": int(data.numVertices()),
        "solution": "exact" if exact else ("approximate" if approximate else "none"),
        "status": str(status),
        "reproducible": params.time_budget_s <= 0,
        "range_m": float(planner.getRange()),
        "goal_bias": float(planner.getGoalBias()),
        "informed": bool(params.informed),
        **_footprint_stats(footprint, optimum_m),
    }
    return PlanResult(path, stats)


def _exact(result: PlanResult) -> PlanResult:
    stats = result.stats
    if stats["solution"] != "exact":
        raise PlanningError(f"RRT* found no exact solution in {stats['iterations']} iterations "
                            f"({stats['solution']} solution only; footprint {stats['footprint']})")
    return result


def _footprint_stats(footprint: Footprint, optimum_m: float) -> dict[str, Any]:
    return {"footprint": footprint.label, "footprint_tier": footprint.tier, "footprint_radius_m": footprint.radius_m,
            "footprint_optimum_m": optimum_m if math.isfinite(optimum_m) else None}


class RrtStar(MapPathFollowing):
    """Global: on the true map, plans once in `reset` and then only follows; it never replans. On a sensed
    map, plans after the first scan and again when due (planners.sensed)."""

    name = "rrtstar"
    Params = RrtStarParams
    params: RrtStarParams
    uses_map = True

    def plan_known(self, task: Task) -> tuple[np.ndarray, dict[str, Any]]:
        plan = plan_rrtstar(task, self.params)
        return plan.path, plan.stats

    def plan_sensed(self, task: Task, sensed: SensedMap) -> tuple[np.ndarray, dict[str, Any]]:
        plan = plan_rrtstar_sensed(task, self.params, sensed)
        return plan.path, plan.stats


def entries() -> list[PlannerEntry]:
    return [PlannerEntry("rrtstar", "OMPL informed RRT* on the true map for the robot's footprint, planned once, "
                         "followed by regulated pure pursuit that slows where the path is tight; map=sensed: on "
                         "the lidar's costmap, replanned", RrtStarParams, RrtStar, True,
                         map_modes=("known", "sensed"))]
