"""OMPL's (informed) RRT* in the plane, planned once on the true map, followed by regulated pure pursuit.

Geometry in tiers (planners.shortest.footprint_tiers): the circumscribed disc plus `margin_m`
where that has a path, else the disc alone; the exact shortest path decides which before RRT*
runs, so RRT* never spends its iterations where no path exists. State validity: a point
outside every obstacle grown by the tier's radius, inside the world's bounds. Motions are
checked exactly, as segments against the grown obstacles (a custom OMPL MotionValidator), so
there is no checking resolution to miss a thin obstacle.
Effort: at least `iterations`, then on until the first exact solution, up to `max_iterations`.
Reproducible: the seed is set with `ompl.util.RNG.setSeed` before the planner exists and the
planner stops on iteration counts; a time budget is available but is not reproducible.
The follower (planners.pursuit) slows and shortens its lookahead where the footprint's
clearance along the path is small.
"""

from __future__ import annotations

import gc
import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from planners.base import PlannerEntry, Task
from planners.freespace import ClearanceGrid
from planners.geometry import GrownSet, GrownShape
from planners.pursuit import PathFollowing
from planners.shortest import Footprint, PlanningError, choose_footprint

__all__ = ["PlanResult", "PlanningError", "RrtStar", "RrtStarParams", "plan_rrtstar"]


@dataclass(frozen=True)
class RrtStarParams:
    iterations: int = 5000  # at least this many (reproducible)
    max_iterations: int = 200000  # past `iterations` only until the first exact solution, up to this cap
    informed: bool = True  # informed sampling once a solution exists (OMPL's InformedRRTstar)
    time_budget_s: float = 0.0  # > 0: stop on wall time instead; the result is marked not reproducible
    range_m: float = 1.0  # longest edge (tuned on barn-tune); 0 lets OMPL choose (a fifth of the space's extent)
    goal_bias: float = 0.05
    margin_m: float = 0.05  # tier 1: clearance beyond the circumscribed radius (tier 2 plans without it)
    goal_tolerance_m: float = 0.05  # how near the goal the tree must reach
    lookahead_time_s: float = 1.0  # pure pursuit: lookahead = speed x this, within 0.4-2.0 m
    verbose: bool = False  # OMPL's own log (stderr)

    def __post_init__(self) -> None:
        if self.iterations < 1 or self.max_iterations < self.iterations:
            raise ValueError("iterations must be at least 1, max_iterations at least iterations")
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
    """Plan with OMPL; every OMPL object is released before returning (no leaks at exit)."""
    try:
        return _plan(task, params)
    finally:
        gc.collect()  # the validator and the space information refer to each other


def _plan(task: Task, params: RrtStarParams) -> PlanResult:
    import ompl.base as ob
    import ompl.geometric as og
    import ompl.util as ou

    if task.known_obstacles is None:
        raise PlanningError("rrtstar needs the map (known_obstacles)")
    if params.verbose:
        ou.setLogLevel(ou.LOG_INFO)
    else:
        ou.setLogLevel(ou.LOG_NONE)
    ou.RNG.setSeed(int(task.seed) + 1)  # before any planner or sampler of this episode exists; OMPL wants > 0

    footprint, optimum = choose_footprint(task, params.margin_m, within_bounds=True)
    clearance_m = footprint.radius_m
    grown = GrownSet([GrownShape(s, clearance_m) for s in task.known_obstacles])
    free_space = ClearanceGrid.within_budget(grown, task.bounds)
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
        return count >= params.max_iterations or (count >= params.iterations and bool(first))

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
        **_footprint_stats(footprint, optimum.length_m),
    }
    if not exact:
        raise PlanningError(
            f"RRT* found no exact solution in {stats['iterations']} iterations "
            f"({stats['solution']} solution only; footprint {footprint.label})")
    return PlanResult(path, stats)


def _footprint_stats(footprint: Footprint, optimum_m: float) -> dict[str, Any]:
    return {"footprint": footprint.label, "footprint_tier": footprint.tier, "footprint_radius_m": footprint.radius_m,
            "footprint_optimum_m": optimum_m if math.isfinite(optimum_m) else None}


class RrtStar(PathFollowing):
    """Global: plans once from the true map in `reset`, then only follows; it never replans."""

    name = "rrtstar"
    Params = RrtStarParams
    uses_map = True

    def reset(self, task: Task) -> None:
        super().reset(task)
        plan = plan_rrtstar(task, self.params)
        self._stats = dict(plan.stats)
        self.follow(plan.path, task, self.params.lookahead_time_s)


def entries() -> list[PlannerEntry]:
    return [PlannerEntry("rrtstar", "OMPL informed RRT* on the true map for the robot's footprint, planned once, "
                         "followed by regulated pure pursuit that slows where the path is tight",
                         RrtStarParams, RrtStar, True)]
