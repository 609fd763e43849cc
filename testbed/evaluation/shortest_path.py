"""The shortest collision-free path for a disc robot: the baseline of `length_ratio`.

Exact tangent graph (reduced visibility graph) over the obstacles grown by the robot's
footprint radius: nodes are the start, the goal and the points where common tangents touch
the grown boundaries' circular arcs (a grown disc, or the four corner arcs of a grown
rectangle); edges are the tangent segments that meet no grown obstacle and the boundary
arcs between neighbouring tangent points. Dijkstra on that graph gives the optimum.
Approximations: arcs are checked at 1 cm spacing, and the world's bounds are ignored.
"""

from __future__ import annotations

import heapq
import math
from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from planners.geometry import GrownSet, GrownShape
from testbed.scenario.shapes import grown_shapes
from testbed.scenario.world import World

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


def shortest_path(start: Sequence[float], goal: Sequence[float], grown: Sequence[GrownShape]) -> ShortestPath:
    """Exact shortest path; length nan (not computed) beyond MAX_DISCS boundary discs."""
    start_p = np.asarray(start, dtype=float)
    goal_p = np.asarray(goal, dtype=float)
    obstacles = GrownSet(grown)
    discs = [d for g in grown for d in g.corner_discs()]
    if len(discs) > MAX_DISCS:
        return ShortestPath(math.nan, np.zeros((0, 2)))
    centres = np.array([d.centre for d in discs], dtype=float).reshape(-1, 2)
    radii = np.array([d.radius for d in discs], dtype=float)

    # Candidate segments: start-goal, start/goal to each disc, disc to disc.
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
    if grown:
        valid = obstacles.segment_clearance(a, b) >= -TOLERANCE_M
        a, b, da, db = a[valid], b[valid], da[valid], db[valid]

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
        edges[i].append((j, w))
        edges[j].append((i, w))

    # Arcs between angularly neighbouring nodes of each disc.
    arcs = _arcs(node_xy, node_disc_arr, centres, radii, obstacles)
    for i, j, length in zip(arcs["i"].tolist(), arcs["j"].tolist(), arcs["length"].tolist()):
        edges[i].append((j, length))
        edges[j].append((i, length))

    dist, prev = _dijkstra(edges, 0, 1)
    if not math.isfinite(dist[1]):
        return ShortestPath(math.inf, np.zeros((0, 2)))
    return ShortestPath(float(dist[1]), _waypoints(prev, dist, node_xy, arcs, centres, radii))


def _arcs(node_xy, node_disc, centres, radii, obstacles: GrownSet) -> dict[str, np.ndarray]:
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
    free = _arcs_free(centres[d], radii[d], a0, sweep, obstacles)
    return {"i": i[free], "j": j[free], "disc": d[free], "a0": a0[free], "sweep": sweep[free],
            "length": (radii[d] * sweep)[free]}


def _arcs_free(centre, radius, a0, sweep, obstacles: GrownSet) -> np.ndarray:
    """For each arc, whether its points (every 1 cm) stay outside every grown obstacle."""
    if len(a0) == 0:
        return np.zeros(0, bool)
    counts = np.maximum(2, np.ceil(radius * sweep / ARC_STEP_M).astype(int) + 1)
    owner = np.repeat(np.arange(len(a0)), counts)
    offsets = np.arange(counts.sum()) - np.repeat(np.cumsum(counts) - counts, counts)
    angles = a0[owner] + sweep[owner] * offsets / (counts[owner] - 1)
    pts = centre[owner] + radius[owner, None] * np.column_stack([np.cos(angles), np.sin(angles)])
    ok = obstacles.point_clearance(pts) >= -1e-4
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


@lru_cache(maxsize=128)
def _optimal(world: World, radius_m: float) -> ShortestPath:
    return shortest_path(world.start, world.goal, grown_shapes(world, radius_m))


def optimal_path(world: World, footprint_radius_m: float) -> ShortestPath:
    """Cached per world (its content hash is part of it) and footprint radius."""
    return _optimal(world, footprint_radius_m)
