"""Exact shortest paths on a tangent graph, and the `shortest` planner that follows one.

Exact tangent graph (reduced visibility graph) over the obstacles grown by the robot's
footprint radius: nodes are the start, the goal and the points where common tangents touch
the grown boundaries' circular arcs (a grown disc, or the four corner arcs of a grown
rectangle); edges are the tangent segments that meet no grown obstacle and the boundary
arcs between neighbouring tangent points. Dijkstra on that graph gives the optimum.
Approximations: arcs are checked at 1 cm spacing, and the world's bounds are ignored.

The same search decides cheaply and exactly which planning footprint has a path at all
(`choose_footprint`): the circumscribed disc plus a margin where that fits, the disc alone
where only that does. RRT* uses it to pick its geometry before it spends any iterations.
The testbed's metrics call `shortest_path` through testbed.evaluation.shortest_path.
"""

from __future__ import annotations

import heapq
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from planners.base import PlannerEntry, PlanningError, RobotLimits, Task
from planners.freespace import FreeSpace, TreeFreeSpace
from planners.geometry import GrownSet, GrownShape, bound_walls
from planners.sensed import MapParams, MapPathFollowing, SensedMap, grid_path, reachable_tier

TOLERANCE_M = 1e-6
ARC_STEP_M = 0.01
MAX_DISCS = 500  # the graph has O(discs^2) tangents, each checked against every obstacle (~40 s at 500)


@dataclass(frozen=True)
class ShortestPath:
    length_m: float  # inf when the goal cannot be reached
    waypoints: np.ndarray  # (K, 2); arcs sampled for drawing


def _point_tangents(p: np.ndarray, centres: np.ndarray, radii: np.ndarray):
    """Tangent points from p to every disc it lies outside: (disc index, point) arrays."""
    off = p[None] - centres
    d = np.linalg.norm(off, axis=1)
    ok = d > radii
    idx = np.flatnonzero(ok)
    alpha = np.arccos(radii[idx] / d[idx])
    base = np.arctan2(off[idx, 1], off[idx, 0])
    out_idx, out_pts = [], []
    for sign in (1.0, -1.0):
        ang = base + sign * alpha
        out_idx.append(idx)
        out_pts.append(centres[idx] + radii[idx, None] * np.column_stack([np.cos(ang), np.sin(ang)]))
    return np.concatenate(out_idx), np.concatenate(out_pts)


def _bitangents(centres: np.ndarray, radii: np.ndarray):
    """Every common tangent of every pair of discs: (i, j, point on i, point on j)."""
    n = len(radii)
    I, J = np.triu_indices(n, k=1)
    delta = centres[J] - centres[I]
    d = np.linalg.norm(delta, axis=1)
    keep = d > 1e-12
    I, J, delta, d = I[keep], J[keep], delta[keep], d[keep]
    v = delta / d[:, None]
    perp = np.column_stack([-v[:, 1], v[:, 0]])
    parts = []
    for sign in (1.0, -1.0):  # +1: outer tangents, -1: inner tangents
        c = (radii[I] - sign * radii[J]) / d
        ok = c * c <= 1.0
        h = np.sqrt(np.clip(1.0 - c * c, 0.0, None))
        for hs in (1.0, -1.0):
            normal = c[:, None] * v + (hs * h)[:, None] * perp
            pa = centres[I] + radii[I, None] * normal
            pb = centres[J] + sign * radii[J, None] * normal
            parts.append((I[ok], J[ok], pa[ok], pb[ok]))
    return (np.concatenate([p[0] for p in parts]), np.concatenate([p[1] for p in parts]),
            np.concatenate([p[2] for p in parts]), np.concatenate([p[3] for p in parts]))


def shortest_path(start: Sequence[float], goal: Sequence[float], grown: Sequence[GrownShape],
                  goal_radius_m: float = 0.0) -> ShortestPath:
    """Exact shortest path from `start` to the disc of `goal_radius_m` about `goal` (0: the point).

    Length nan (not computed) beyond MAX_DISCS boundary discs, inf where there is no path.
    """
    start_p = np.asarray(start, dtype=float)
    goal_p = np.asarray(goal, dtype=float)
    discs = [d for g in grown for d in g.corner_discs()]
    if len(discs) > MAX_DISCS:
        return ShortestPath(math.nan, np.zeros((0, 2)))
    if math.dist(start, goal) <= goal_radius_m:
        return ShortestPath(0.0, np.array([start_p]))
    space = TreeFreeSpace(grown)
    centres = np.array([d.centre for d in discs], dtype=float).reshape(-1, 2)
    radii = np.array([d.radius for d in discs], dtype=float)

    # Candidate segments: start-goal, start/goal to each disc, disc to disc. Code -1 is the start,
    # -2 the goal point; with a goal disc the goal's tangents only make nodes, the disc is reached radially.
    seg_a, seg_b, disc_a, disc_b = [start_p[None]], [goal_p[None]], [np.array([-1])], [np.array([-2])]
    for endpoint, code in ((start_p, -1), (goal_p, -2)):
        idx, pts = _point_tangents(endpoint, centres, radii)
        seg_a.append(np.repeat(endpoint[None], len(idx), axis=0))
        seg_b.append(pts)
        disc_a.append(np.full(len(idx), code))
        disc_b.append(idx)
    if len(radii) > 1:
        I, J, pa, pb = _bitangents(centres, radii)
        seg_a.append(pa)
        seg_b.append(pb)
        disc_a.append(I)
        disc_b.append(J)
    a, b = np.concatenate(seg_a), np.concatenate(seg_b)
    da, db = np.concatenate(disc_a), np.concatenate(disc_b)
    if goal_radius_m > 0:  # the goal disc is the target: a segment to the goal point counts up to the disc
        a, b, da, db = _clip_to_goal_disc(a, b, da, db, goal_p, goal_radius_m)
    if grown:
        # A tangent point inside another grown obstacle is on no free boundary: drop it before the costly test.
        on_boundary = space.points_free(a, TOLERANCE_M) & space.points_free(b, TOLERANCE_M)
        a, b, da, db = a[on_boundary], b[on_boundary], da[on_boundary], db[on_boundary]
        valid = space.segments_free(a, b, TOLERANCE_M)
        a, b, da, db = a[valid], b[valid], da[valid], db[valid]
    if goal_radius_m > 0 and len(radii):
        # Where a grown boundary crosses the goal circle, an arc along it reaches the disc: nodes there too.
        crossing, crossing_disc = _goal_crossings(centres, radii, goal_p, goal_radius_m)
        free = space.points_free(crossing, TOLERANCE_M) if len(crossing) else np.zeros(0, bool)
        a = np.concatenate([a, crossing[free]])
        b = np.concatenate([b, np.repeat(goal_p[None], int(free.sum()), axis=0)])
        da = np.concatenate([da, crossing_disc[free]])
        db = np.concatenate([db, np.full(int(free.sum()), -2)])

    # Nodes: 0 start, 1 goal, then every endpoint of a valid segment that lies on a disc.
    nodes = [start_p, goal_p]
    node_disc = [-1, -2]
    ends = []
    for pts, ds in ((a, da), (b, db)):
        ids = np.where(ds == -1, 0, np.where(ds == -2, 1, -1))
        on_disc = np.flatnonzero(ds >= 0)
        ids[on_disc] = np.arange(len(nodes), len(nodes) + len(on_disc))
        nodes.extend(pts[on_disc])
        node_disc.extend(ds[on_disc])
        ends.append(ids)
    node_xy = np.array(nodes)
    node_disc_arr = np.array(node_disc)
    lengths = np.linalg.norm(b - a, axis=1)
    edges: list[list[tuple[int, float]]] = [[] for _ in nodes]
    for i, j, w in zip(ends[0].tolist(), ends[1].tolist(), lengths.tolist()):
        if goal_radius_m > 0 and 1 in (i, j):
            continue  # the goal point itself is not the target: the disc is (radial edges below)
        edges[i].append((j, w))
        edges[j].append((i, w))
    radial_end = None
    if goal_radius_m > 0:
        radial_end = _radial_edges(node_xy, goal_p, goal_radius_m, space, edges)

    # Arcs between angularly neighbouring nodes of each disc.
    arcs = _arcs(node_xy, node_disc_arr, centres, radii, space)
    for i, j, length in zip(arcs["i"].tolist(), arcs["j"].tolist(), arcs["length"].tolist()):
        edges[i].append((j, length))
        edges[j].append((i, length))

    dist, prev = _dijkstra(edges, 0, 1)
    if not math.isfinite(dist[1]):
        return ShortestPath(math.inf, np.zeros((0, 2)))
    waypoints = _waypoints(prev, dist, node_xy, arcs, centres, radii)
    if radial_end is not None:
        waypoints[-1] = radial_end[int(prev[1])]
    return ShortestPath(float(dist[1]), waypoints)


def _clip_to_goal_disc(a: np.ndarray, b: np.ndarray, da: np.ndarray, db: np.ndarray, goal: np.ndarray,
                       radius_m: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Segments ending at the goal point end where they enter its disc (what lies inside does not matter)."""
    a, b = a.copy(), b.copy()
    for ends, other in ((b, a), (a, b)):
        at_goal = np.flatnonzero((db if ends is b else da) == -2)
        outside = np.linalg.norm(other[at_goal] - goal, axis=1) > radius_m
        k = at_goal[outside]
        direction = other[k] - goal
        ends[k] = goal + radius_m * direction / np.linalg.norm(direction, axis=1, keepdims=True)
    return a, b, da, db


def _goal_crossings(centres: np.ndarray, radii: np.ndarray, goal: np.ndarray,
                    radius_m: float) -> tuple[np.ndarray, np.ndarray]:
    """The points where each disc's circle crosses the goal circle, and the disc of each."""
    offset = centres - goal
    d = np.linalg.norm(offset, axis=1)
    crosses = (d < radii + radius_m) & (d > np.abs(radii - radius_m)) & (d > 1e-12)
    i = np.flatnonzero(crosses)
    if len(i) == 0:
        return np.zeros((0, 2)), np.zeros(0, dtype=int)
    along = (radius_m**2 - radii[i] ** 2 + d[i] ** 2) / (2 * d[i])  # from the goal towards the disc's centre
    across = np.sqrt(np.maximum(radius_m**2 - along**2, 0.0))
    unit = offset[i] / d[i, None]
    normal = np.column_stack([-unit[:, 1], unit[:, 0]])
    base = goal + along[:, None] * unit
    points = np.vstack([base + across[:, None] * normal, base - across[:, None] * normal])
    return points, np.concatenate([i, i])


def _radial_edges(node_xy: np.ndarray, goal: np.ndarray, radius_m: float, space: FreeSpace,
                  edges: list[list[tuple[int, float]]]) -> dict[int, np.ndarray]:
    """Edges from every node (but the goal point) straight towards the goal to its disc, where free.

    The nearest point of a disc from outside lies on the line to its centre, so a path that ends
    on the disc ends with such a segment. Returns each source node's point on the disc.
    """
    offsets = node_xy - goal
    distance = np.linalg.norm(offsets, axis=1)
    candidates = np.flatnonzero(np.arange(len(node_xy)) != 1)
    outside = distance[candidates] > radius_m
    inside = candidates[~outside]
    candidates = candidates[outside]
    targets = goal + radius_m * offsets[candidates] / distance[candidates, None]
    free = space.segments_free(node_xy[candidates], targets, TOLERANCE_M)
    ends: dict[int, np.ndarray] = {}
    for k, target in zip(candidates[free].tolist(), targets[free]):
        edges[k].append((1, float(distance[k] - radius_m)))
        ends[k] = target
    for k in inside.tolist():  # already on the disc (a tangent point within it): reached
        edges[k].append((1, 0.0))
        ends[k] = node_xy[k]
    return ends


def _arcs(node_xy, node_disc, centres, radii, space: FreeSpace) -> dict[str, np.ndarray]:
    on = np.flatnonzero(node_disc >= 0)
    empty = {k: np.zeros(0, dtype=int if k in "ij" else float) for k in ("i", "j", "disc", "a0", "sweep", "length")}
    if len(on) < 2:
        return empty
    disc = node_disc[on]
    rel = node_xy[on] - centres[disc]
    angle = np.arctan2(rel[:, 1], rel[:, 0])
    order = np.lexsort((angle, disc))
    on, disc, angle = on[order], disc[order], angle[order]
    starts = np.flatnonzero(np.r_[True, disc[1:] != disc[:-1]])
    counts = np.diff(np.r_[starts, len(disc)])
    group = np.repeat(np.arange(len(starts)), counts)
    position = np.arange(len(disc)) - starts[group]
    nxt = starts[group] + (position + 1) % counts[group]
    keep = counts[group] >= 2
    i, j = on[keep], on[nxt[keep]]
    d, a0 = disc[keep], angle[keep]
    sweep = (angle[nxt[keep]] - a0) % (2 * math.pi)
    free = _arcs_free(centres[d], radii[d], a0, sweep, space)
    return {"i": i[free], "j": j[free], "disc": d[free], "a0": a0[free], "sweep": sweep[free],
            "length": (radii[d] * sweep)[free]}


def _arcs_free(centre, radius, a0, sweep, space: FreeSpace) -> np.ndarray:
    """For each arc, whether its points (every 1 cm) stay outside every grown obstacle."""
    if len(a0) == 0:
        return np.zeros(0, bool)
    counts = np.maximum(2, np.ceil(radius * sweep / ARC_STEP_M).astype(int) + 1)
    owner = np.repeat(np.arange(len(a0)), counts)
    offsets = np.arange(counts.sum()) - np.repeat(np.cumsum(counts) - counts, counts)
    angles = a0[owner] + sweep[owner] * offsets / (counts[owner] - 1)
    pts = centre[owner] + radius[owner, None] * np.column_stack([np.cos(angles), np.sin(angles)])
    ok = space.points_free(pts, 1e-4)
    return np.logical_and.reduceat(ok, np.cumsum(counts) - counts)


def _dijkstra(edges, source: int, target: int):
    dist = np.full(len(edges), np.inf)
    prev = np.full(len(edges), -1)
    dist[source] = 0.0
    heap = [(0.0, source)]
    while heap:
        d, u = heapq.heappop(heap)
        if d > dist[u]:
            continue
        if u == target:
            break
        for v, w in edges[u]:
            nd = d + w
            if nd < dist[v] - 1e-12:
                dist[v] = nd
                prev[v] = u
                heapq.heappush(heap, (nd, v))
    return dist, prev


def _waypoints(prev, dist, node_xy, arcs, centres, radii) -> np.ndarray:
    chain = [1]
    while chain[-1] != 0:
        chain.append(int(prev[chain[-1]]))
    chain.reverse()
    arc_of: dict[tuple[int, int], list[int]] = {}
    for k, (i, j) in enumerate(zip(arcs["i"].tolist(), arcs["j"].tolist())):
        arc_of.setdefault((i, j), []).append(k)
        arc_of.setdefault((j, i), []).append(k)
    points = [node_xy[0]]
    for u, v in zip(chain, chain[1:]):
        step = dist[v] - dist[u]
        drawn = False
        for k in arc_of.get((u, v), []):
            if abs(arcs["length"][k] - step) < 1e-9:
                angles = arcs["a0"][k] + np.linspace(0.0, arcs["sweep"][k], max(2, int(arcs["sweep"][k] / 0.1) + 1))
                d = arcs["disc"][k]
                pts = centres[d] + radii[d] * np.column_stack([np.cos(angles), np.sin(angles)])
                points.extend(pts[1:] if arcs["i"][k] == u else pts[::-1][1:])
                drawn = True
                break
        if not drawn:
            points.append(node_xy[v])
    return np.array(points)


# --- the planning footprint, chosen where it has a path ---------------------------------------


@dataclass(frozen=True)
class Footprint:
    """What a path is planned for: its points keep clear of every obstacle by `radius_m`."""

    tier: int  # 1: the circumscribed disc plus the margin; 2: the circumscribed disc alone
    radius_m: float
    label: str  # e.g. "disc 0.390 m": what stats()["footprint"] says


def footprint_tiers(robot: RobotLimits, margin_m: float) -> list[Footprint]:
    """The geometries to try, safest first.

    1. The circumscribed disc plus the margin: the robot fits at any heading with the margin to spare.
    2. The circumscribed disc alone: any heading still fits, and the rectangle, headed along the path,
       keeps (circumscribed radius - half width) beside it (0.125 m for the compact robot); the follower
       slows where that is all there is.
    No BARN world needs a third tier (the rectangle checked exactly): the disc alone has a path in all 300.
    """
    r = robot.footprint_radius_m
    tiers = [Footprint(1, r + margin_m, f"disc {r + margin_m:.3f} m")]
    if margin_m > 0:
        tiers.append(Footprint(2, r, f"disc {r:.3f} m"))
    return tiers


def choose_footprint(task: Task, margin_m: float, goal_radius_m: float = 0.0,
                     within_bounds: bool = False) -> tuple[Footprint, ShortestPath]:
    """The first tier with a path (the exact shortest path decides), and that path.

    `within_bounds`: the path keeps inside the task's bounds (as a sampling planner's does), by walls just
    outside them; otherwise the bounds are ignored, as by the metrics' optimum.
    Beyond MAX_DISCS the search is not run (length nan): the first tier is taken unverified.
    Raises PlanningError where no tier has a path.
    """
    if task.known_obstacles is None:
        raise PlanningError("needs the map (known_obstacles)")
    tried = []
    for footprint in footprint_tiers(task.robot, margin_m):
        walls = bound_walls(task.bounds, footprint.radius_m) if within_bounds else []
        grown = [GrownShape(s, footprint.radius_m) for s in (*task.known_obstacles, *walls)]
        result = shortest_path(task.start_m, task.goal_m, grown, goal_radius_m)
        if not math.isinf(result.length_m):  # a path, or nan: too many discs to know
            return footprint, result
        tried.append(footprint.label)
    raise PlanningError(f"no path exists for the footprint ({', '.join(tried)}: the exact shortest path says so)")


# --- the planner ----------------------------------------------------------------------------


@dataclass(frozen=True)
class ShortestParams(MapParams):
    margin_m: float = 0.05  # tier 1's clearance beyond the circumscribed radius (the same default as rrtstar)
    to_goal_disc: bool = True  # plan to the goal disc (the metrics' optimum); False: to the goal point
    goal_overshoot_m: float = 0.25  # the path goes on this far into the goal disc (straight, where free)

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.margin_m < 0 or self.goal_overshoot_m < 0 or self.lookahead_time_s <= 0:
            raise ValueError("margin_m and goal_overshoot_m must be non-negative, lookahead_time_s positive")


class Shortest(MapPathFollowing):
    """Global reference: the exact shortest path on the true map, followed by the same follower as rrtstar.

    On a sensed map: the shortest path on the costmap's grid (8-connected, pulled taut), the best any
    planner can do knowing only what has been seen: the optimistic lower bound of the sensed-map planners."""

    name = "shortest"
    Params = ShortestParams
    params: ShortestParams
    uses_map = True

    def plan_sensed(self, task: Task, sensed: SensedMap) -> tuple[np.ndarray, dict[str, Any]]:
        start, goal = np.asarray(task.start_m, dtype=float), np.asarray(task.goal_m, dtype=float)
        chosen = reachable_tier(sensed, footprint_tiers(task.robot, self.params.margin_m), start, goal)
        if chosen is None:
            raise PlanningError("no path on the sensed map for any footprint tier")
        footprint, space = chosen
        path = grid_path(space, sensed.costmap, start, goal)
        if len(path) < 2:
            path = np.array([start, goal])
        return path, {"footprint": footprint.label, "footprint_tier": footprint.tier,
                      "footprint_radius_m": footprint.radius_m}

    def plan_known(self, task: Task) -> tuple[np.ndarray, dict[str, Any]]:
        started = time.perf_counter()
        goal_radius = task.goal_tolerance_m if self.params.to_goal_disc else 0.0
        footprint, result = choose_footprint(task, self.params.margin_m, goal_radius)
        if not math.isfinite(result.length_m):
            raise PlanningError(f"the exact shortest path is not computed beyond {MAX_DISCS} boundary discs")
        path = result.waypoints
        if len(path) < 2:  # already at the goal
            path = np.array([task.start_m, task.goal_m], dtype=float)
        path = _overshoot(path, np.asarray(task.goal_m, dtype=float), self.params.goal_overshoot_m,
                          [GrownShape(s, footprint.radius_m) for s in task.known_obstacles or ()])
        return path, {
            "planning_time_s": time.perf_counter() - started,
            "path_cost_m": float(result.length_m),
            "footprint": footprint.label,
            "footprint_tier": footprint.tier,
            "footprint_radius_m": footprint.radius_m,
            "goal_radius_m": goal_radius,
        }


def _overshoot(path: np.ndarray, goal: np.ndarray, distance_m: float, grown: Sequence[GrownShape]) -> np.ndarray:
    """The path, going on straight towards the goal point by up to `distance_m` where that keeps clear."""
    end = path[-1]
    gap = float(np.linalg.norm(goal - end))
    if distance_m <= 0 or gap < 1e-9:
        return path
    target = end + (goal - end) * min(1.0, distance_m / gap)
    if grown and GrownSet(list(grown)).segment_clearance(end[None], target[None])[0] <= 0.0:
        return path
    return np.vstack([path, target[None]])


def entries() -> list[PlannerEntry]:
    return [PlannerEntry("shortest", "the exact shortest path (the metrics' optimum) on the true map, followed by "
                         "the same follower as rrtstar: planning apart from following; map=sensed: the shortest "
                         "path on the lidar's costmap, replanned", ShortestParams, Shortest, True,
                         map_modes=("known", "sensed"))]
