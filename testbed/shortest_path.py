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
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from planners.geometry import Circle, GrownShape, grown_clearance, grown_segment_clearance

TOLERANCE_M = 1e-6


@dataclass(frozen=True)
class ShortestPath:
    length_m: float  # inf when the goal cannot be reached
    waypoints: np.ndarray  # (K, 2); arcs sampled for drawing


def _point_tangents(p: np.ndarray, c: Circle) -> list[np.ndarray]:
    centre = np.asarray(c.centre)
    d = float(np.linalg.norm(p - centre))
    if d <= c.radius:
        return []
    alpha = math.acos(c.radius / d)
    base = math.atan2(p[1] - centre[1], p[0] - centre[0])
    return [centre + c.radius * np.array([math.cos(base + s * alpha), math.sin(base + s * alpha)]) for s in (1, -1)]


def _bitangents(a: Circle, b: Circle) -> list[tuple[np.ndarray, np.ndarray]]:
    ca, cb = np.asarray(a.centre), np.asarray(b.centre)
    delta = cb - ca
    d = float(np.linalg.norm(delta))
    if d < 1e-12:
        return []
    v = delta / d
    perp = np.array([-v[1], v[0]])
    out = []
    for sign in (1.0, -1.0):  # +1: outer tangents, -1: inner tangents
        c = (a.radius - sign * b.radius) / d
        if c * c > 1.0:
            continue
        h = math.sqrt(max(0.0, 1.0 - c * c))
        for hs in (1.0, -1.0):
            normal = c * v + hs * h * perp
            out.append((ca + a.radius * normal, cb + sign * b.radius * normal))
    return out


def shortest_path(start: Sequence[float], goal: Sequence[float], grown: Sequence[GrownShape]) -> ShortestPath:
    start_p = np.asarray(start, dtype=float)
    goal_p = np.asarray(goal, dtype=float)
    discs: list[Circle] = [d for g in grown for d in g.corner_discs()]

    nodes: list[np.ndarray] = [start_p, goal_p]
    on_disc: list[list[int]] = [[] for _ in discs]  # node indices lying on each disc
    seg_a: list[np.ndarray] = []
    seg_b: list[np.ndarray] = []
    seg_nodes: list[tuple[int, int]] = []

    def add_node(p: np.ndarray, disc: int) -> int:
        nodes.append(p)
        on_disc[disc].append(len(nodes) - 1)
        return len(nodes) - 1

    def add_segment(i: int, j: int) -> None:
        seg_a.append(nodes[i])
        seg_b.append(nodes[j])
        seg_nodes.append((i, j))

    add_segment(0, 1)
    for di, disc in enumerate(discs):
        for endpoint in (0, 1):
            for t in _point_tangents(nodes[endpoint], disc):
                add_segment(endpoint, add_node(t, di))
    for di in range(len(discs)):
        for dj in range(di + 1, len(discs)):
            for pa, pb in _bitangents(discs[di], discs[dj]):
                add_segment(add_node(pa, di), add_node(pb, dj))

    edges: list[list[tuple[int, float]]] = [[] for _ in nodes]
    if seg_a:
        a, b = np.array(seg_a), np.array(seg_b)
        ok = grown_segment_clearance(grown, a, b) >= -TOLERANCE_M if grown else np.ones(len(a), bool)
        lengths = np.linalg.norm(b - a, axis=1)
        for (i, j), good, length in zip(seg_nodes, ok, lengths):
            if good:
                edges[i].append((j, float(length)))
                edges[j].append((i, float(length)))

    arcs: dict[tuple[int, int], tuple[int, float, float, float]] = {}  # (i, j) -> disc, angle_i, sweep, length
    candidates: list[tuple[int, int, int, float, float]] = []
    for di, members in enumerate(on_disc):
        if len(members) < 2:
            continue
        centre = np.asarray(discs[di].centre)
        angles = np.array([math.atan2(nodes[m][1] - centre[1], nodes[m][0] - centre[0]) for m in members])
        order = np.argsort(angles)
        for k in range(len(order)):
            nxt = order[(k + 1) % len(order)]
            sweep = float((angles[nxt] - angles[order[k]]) % (2 * math.pi))
            candidates.append((members[order[k]], members[nxt], di, float(angles[order[k]]), sweep))
    for (i, j, di, a0, sweep), free in zip(candidates, _arcs_free(candidates, discs, grown)):
        if free:
            length = discs[di].radius * sweep
            edges[i].append((j, length))
            edges[j].append((i, length))
            arcs[(i, j)] = (di, a0, sweep, length)

    dist = np.full(len(nodes), np.inf)
    prev = np.full(len(nodes), -1)
    dist[0] = 0.0
    heap = [(0.0, 0)]
    while heap:
        d, u = heapq.heappop(heap)
        if d > dist[u]:
            continue
        if u == 1:
            break
        for v, w in edges[u]:
            nd = d + w
            if nd < dist[v] - 1e-12:
                dist[v] = nd
                prev[v] = u
                heapq.heappush(heap, (nd, v))
    if not math.isfinite(dist[1]):
        return ShortestPath(math.inf, np.zeros((0, 2)))
    chain = [1]
    while chain[-1] != 0:
        chain.append(int(prev[chain[-1]]))
    chain.reverse()
    points = [nodes[0]]
    for u, v in zip(chain, chain[1:]):
        arc = _arc_between(u, v, arcs, discs, nodes, dist)
        points.extend(arc if arc is not None else [nodes[v]])
    return ShortestPath(float(dist[1]), np.array(points))


def _arcs_free(candidates, discs: Sequence[Circle], grown: Sequence[GrownShape]) -> np.ndarray:
    """For each candidate arc, whether its points (every 1 cm) stay outside every grown obstacle."""
    if not candidates:
        return np.zeros(0, bool)
    radius = np.array([discs[c[2]].radius for c in candidates])
    centre = np.array([discs[c[2]].centre for c in candidates])
    a0 = np.array([c[3] for c in candidates])
    sweep = np.array([c[4] for c in candidates])
    counts = np.maximum(2, np.ceil(radius * sweep / 0.01).astype(int) + 1)
    owner = np.repeat(np.arange(len(candidates)), counts)
    offsets = np.arange(counts.sum()) - np.repeat(np.cumsum(counts) - counts, counts)
    angles = a0[owner] + sweep[owner] * offsets / (counts[owner] - 1)
    pts = centre[owner] + radius[owner, None] * np.column_stack([np.cos(angles), np.sin(angles)])
    ok = grown_clearance(grown, pts) >= -1e-4
    return np.logical_and.reduceat(ok, np.cumsum(counts) - counts)


def _arc_between(u, v, arcs, discs, nodes, dist):
    """Sampled points of the arc edge u->v, or None if u-v is a straight edge."""
    for (i, j), (di, a0, sweep, length) in arcs.items():
        if {i, j} == {u, v} and abs(dist[v] - dist[u] - length) < 1e-9:
            centre = np.asarray(discs[di].centre)
            angles = a0 + np.linspace(0.0, sweep, max(2, int(sweep / 0.1) + 1))
            pts = centre + discs[di].radius * np.column_stack([np.cos(angles), np.sin(angles)])
            return list(pts if i == u else pts[::-1])[1:]
    return None
