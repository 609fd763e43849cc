"""The dynamic window approach (Fox, Burgard and Thrun, 1997) on the lidar estimate, with a navigation function.

Every control step the planner samples the *dynamic window*: the (v, w) the robot can reach from its
last command within one control period under `RobotLimits.max_accel_m_s2` / `max_yaw_accel_rad_s2`,
intersected with the speed and yaw-rate limits (and the base's rim-speed cap, `arcs.rim_limited`).
The observation carries no velocity, so the planner keeps its own last command. Each (v, w) is rolled
out as a constant arc for `horizon_s` (`arcs.rollout`), starting where the robot's measured motion (from
its last two poses) takes it in `latency_s` (the base's lag before a new command takes hold), and the
footprint rectangle's clearance to the estimated surface points (`Observation.surface_points_m`) is
measured at poses along it (`PointIndex`: exact, a k-d tree and `arcs.footprint_clearance`'s formula).

Admissible velocities (Fox's V_a): an arc is admissible when the robot, braking at the acceleration
limits from (v, w) (v and w slowed in proportion, so it keeps to the arc; it stops where the constant arc
is at half the braking time), stops within the part of the arc known clear: before the first pose whose
clearance drops below margin_m + speed_margin_s |v| (or, where the robot already stands closer, below
`standing_floor`: 5 mm closer than it stands, never below 2 cm); inside the margin only arcs of at most
`inside_speed_m_s` are admissible. Leaving the world's bounds counts as a collision.

Objective (lower is better; every term in metres of navigation-function cost; the defaults in DwaParams):

    J = nav_weight   (1.0)  * N(forward point of the arc's last clear pose)   progress to the goal and heading
      + clear_weight (0.6)  * max(0, 1 - c_min / clear_ref_m (0.3 m))       Fox's "dist": clearance along the arc
      + speed_weight (0.3)  * (1 - v / v_max)                              Fox's "velocity"
      + turn_weight  (0.05) * |w| / w_max                                  a small bias against weaving

- N is the navigation function (move_base's global planner): a Dijkstra cost-to-goal (8-connected, metres
  times a cell cost) on an occupancy grid (nav_cell_m) of every estimated surface point seen so far (the
  planner keeps its own copy: the observation holds only the points within 6 m). Occupied cells and cells
  whose centre lies closer to an occupied cell than the inscribed radius + margin_m (less half a cell's
  diagonal: a point may lie anywhere in its cell, and a gap the robot fits must stay open) are lethal;
  unknown cells are free; a cell's cost rises from 1 to 1 + near_weight as its clearance falls from
  inflation_m to the inscribed radius (move_base's inflation), so the path keeps to the middle of gaps.
  N is recomputed every `replan_steps` control steps once new cells are occupied; lethal and unreachable
  cells take the nearest reachable value plus outside_cost per metre. It is read `forward_point_m` ahead
  of the pose (move_base's forward point), which is what scores the heading.
- The "last clear pose" is the arc's last pose before its clearance drops below the threshold: an arc
  blocked ahead (still admissible, the robot can stop) gets credit only for the part it can drive.
- c_min is the smallest footprint clearance along that part, capped at clear_ref_m.

No admissible arc: rotate in place (while braking) toward the navigation function's descent direction if
the rotating footprint keeps clear, else brake to a stop; Command.info["mode"] says which ("arc", "rotate",
"stop"). A small reverse speed (`reverse_m_s`) is in the window, so a robot boxed in can back out.
Recovery (move_base has its own): a robot that stays within stall_m for stall_s has met a gap on N's path
it cannot pass (N's grid is coarser than the footprint check); the narrowest place of the path within
block_ahead_m is closed in the grid and N recomputed. The top speed defaults to 1.0 m/s: at the compact
robot's 2 m/s the base's lag and slip took it into BARN's obstacles (tuned on barn-tune only).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from scipy import ndimage
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

from planners import arcs
from planners.base import Command, Observation, Planner, PlannerEntry, RobotLimits, Task, wrap_angle
from planners.freespace import PointIndex, bounds_clearance

CONTROL_DT_S = 0.05  # the testbed's control period (20 Hz): one step of the dynamic window
MAX_GRID_CELLS = 120_000  # the navigation grid's cell size grows past nav_cell_m to stay within this


@dataclass(frozen=True)
class DwaParams:
    # --- the window and the arcs
    v_samples: int = 7  # linear speeds sampled across the window (v = 0 is added where it lies inside)
    w_samples: int = 15  # yaw rates sampled across the window (w = 0 is added where it lies inside)
    horizon_s: float = 1.7  # arc length in time (move_base's sim_time)
    pose_spacing_m: float = 0.15  # poses along an arc at most this far apart ...
    pose_spacing_rad: float = 0.25  # ... and this much turn apart
    max_speed_m_s: float = 1.0  # > 0: a top speed below the robot's (0: the robot's own)
    reverse_m_s: float = 0.2  # the window may go this fast backwards (0: forward only)
    control_dt_s: float = CONTROL_DT_S  # the period the window is reached in
    # --- admissibility
    margin_m: float = 0.03  # footprint clearance below this is a collision ...
    speed_margin_s: float = 0.05  # ... plus this times |v| (tracking error grows with speed)
    latency_s: float = 0.1  # the base's lag: each arc starts where the measured motion takes the robot in this time
    noise_allowance_m: float = 0.005  # inside the margin, an arc may come this much closer than where it stands ...
    inside_floor_m: float = 0.02  # ... but not below this (see standing_floor)
    inside_speed_m_s: float = 0.2  # inside the margin, only arcs at most this fast are admissible
    # --- objective weights (see the module docstring); all in metres of navigation-function cost
    nav_weight: float = 1.0
    clear_weight: float = 0.6
    clear_ref_m: float = 0.3  # clearance beyond this earns nothing more
    speed_weight: float = 0.3
    turn_weight: float = 0.05
    forward_point_m: float = 0.3  # the navigation function is read this far ahead of the pose
    # --- the navigation function
    nav_cell_m: float = 0.05
    inflation_m: float = 0.6  # the cell cost rises inside this clearance
    near_weight: float = 3.0  # the cell cost at the inscribed radius is 1 + this
    replan_steps: int = 20  # recompute the navigation function at most this often (control steps)
    outside_cost: float = 3.0  # per metre: lethal or unreachable cells, and outside the grid
    # --- when the robot stalls (stays within stall_m for stall_s: a gap on the path it cannot pass), the
    # narrowest place of the path within block_ahead_m is closed (cells within block_radius_m) and N recomputed
    stall_s: float = 2.5  # 0: never
    stall_m: float = 0.3
    block_ahead_m: float = 2.0
    block_radius_m: float = 0.15

    def __post_init__(self) -> None:
        if self.v_samples < 2 or self.w_samples < 3:
            raise ValueError("v_samples must be at least 2 and w_samples at least 3")
        if self.replan_steps < 1:
            raise ValueError("replan_steps must be at least 1")
        for name in ("horizon_s", "pose_spacing_m", "pose_spacing_rad", "control_dt_s", "clear_ref_m",
                     "nav_cell_m", "inflation_m"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be positive")
        for name in ("max_speed_m_s", "reverse_m_s", "margin_m", "speed_margin_s", "latency_s", "noise_allowance_m",
                     "inside_floor_m", "inside_speed_m_s", "nav_weight",
                     "clear_weight", "speed_weight", "turn_weight", "forward_point_m", "near_weight", "outside_cost",
                     "stall_s", "stall_m", "block_ahead_m", "block_radius_m"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name} must be non-negative")


def standing_floor(here_m: float, params: DwaParams) -> float:
    """The least clearance an arc may come to when the robot already stands at `here_m`, inside the margin.

    `here - noise_allowance_m`, so that the estimate's noise does not freeze the robot, but not below
    `inside_floor_m`, and no lower than `here` once inside that: an allowance taken afresh at every step
    would let the real base (it slips, and lags) creep into a contact at walking pace."""
    return max(here_m - params.noise_allowance_m, min(here_m, params.inside_floor_m))


# --- the dynamic window -----------------------------------------------------------------------------


def dynamic_window(last: tuple[float, float], limits: RobotLimits, dt_s: float,
                   reverse_m_s: float = 0.0) -> tuple[float, float, float, float]:
    """(v_lo, v_hi, w_lo, w_hi): what is reachable from the last command within dt_s, within the limits."""
    v0, w0 = last
    dv, dw = limits.max_accel_m_s2 * dt_s, limits.max_yaw_accel_rad_s2 * dt_s
    v_lo, v_hi = max(-reverse_m_s, v0 - dv), min(limits.max_speed_m_s, v0 + dv)
    w_lo, w_hi = max(-limits.max_yaw_rate_rad_s, w0 - dw), min(limits.max_yaw_rate_rad_s, w0 + dw)
    if v_lo > v_hi:  # the last command lies outside the limits (it cannot, from this planner): come back in
        v_lo = v_hi = float(np.clip(v0, -reverse_m_s, limits.max_speed_m_s))
    if w_lo > w_hi:
        w_lo = w_hi = float(np.clip(w0, -limits.max_yaw_rate_rad_s, limits.max_yaw_rate_rad_s))
    return v_lo, v_hi, w_lo, w_hi


def sample_window(window: tuple[float, float, float, float], v_samples: int,
                  w_samples: int) -> tuple[np.ndarray, np.ndarray]:
    """A grid of (v, w) over the window, flattened; w = 0 and v = 0 are included where they lie inside."""
    v_lo, v_hi, w_lo, w_hi = window
    vs = np.linspace(v_lo, v_hi, v_samples)
    ws = np.linspace(w_lo, w_hi, w_samples)
    if v_lo < 0 < v_hi:
        vs = np.unique(np.append(vs, 0.0))
    if w_lo < 0 < w_hi:
        ws = np.unique(np.append(ws, 0.0))
    v, w = np.meshgrid(vs, ws, indexing="ij")
    return v.ravel(), w.ravel()


def rim_limit(v: np.ndarray, w: np.ndarray, limits: RobotLimits) -> np.ndarray:
    """`arcs.rim_limited`, vectorised: the linear speed the base gives with each turn rate."""
    if limits.track_width_m <= 0:
        return v
    room = np.maximum(0.0, limits.max_speed_m_s - np.abs(w) * limits.track_width_m / 2)
    return np.clip(v, -room, room)


# --- the navigation function ------------------------------------------------------------------------


class NavGrid:
    """A coarse occupancy grid of the estimated surface points and a Dijkstra cost-to-goal on it.

    Cell (i, j) covers [x0 + i res, x0 + (i+1) res) x [y0 + j res, ...). Costs are read with bilinear
    interpolation between cell centres; outside the grid, the nearest edge value plus `outside_cost`
    per metre outside.
    """

    def __init__(self, bounds: tuple[float, float, float, float], cell_m: float, inscribed_m: float,
                 inflation_m: float, near_weight: float, outside_cost: float, margin_m: float = 0.0) -> None:
        xmin, ymin, xmax, ymax = bounds
        area = max(xmax - xmin, 1e-6) * max(ymax - ymin, 1e-6)
        self.res = max(cell_m, math.sqrt(area / MAX_GRID_CELLS))
        self.origin = np.array([xmin, ymin], dtype=float)
        self.shape = (max(1, math.ceil((xmax - xmin) / self.res)), max(1, math.ceil((ymax - ymin) / self.res)))
        self.occupied = np.zeros(self.shape, dtype=bool)
        self.inscribed_m = inscribed_m
        self.margin_m = margin_m
        self.inflation_m = max(inflation_m, inscribed_m + 1e-6)
        self.near_weight = near_weight
        self.outside_cost = outside_cost
        self.cost = np.zeros(self.shape)  # the navigation function, filled everywhere (see compute)
        self.reachable = np.zeros(self.shape, dtype=bool)
        self.blocked = np.zeros(self.shape, dtype=bool)  # cells closed by the planner (a gap it failed to pass)
        self.clearance = np.full(self.shape, np.inf)  # each cell centre's distance to the nearest occupied cell
        self.predecessors = np.full(self.shape[0] * self.shape[1], -9999)
        self.changed = True

    def cell_of(self, xy: np.ndarray) -> np.ndarray:
        return np.floor((np.asarray(xy, dtype=float) - self.origin) / self.res).astype(int)

    def centre_of(self, cells: np.ndarray) -> np.ndarray:
        return self.origin + (np.asarray(cells, dtype=float) + 0.5) * self.res

    def add_points(self, points: np.ndarray) -> int:
        """Mark the cells holding these points occupied; how many cells were newly marked."""
        points = np.asarray(points, dtype=float).reshape(-1, 2)
        if len(points) == 0:
            return 0
        cells = self.cell_of(points)
        inside = (cells[:, 0] >= 0) & (cells[:, 1] >= 0) & (cells[:, 0] < self.shape[0]) & (cells[:, 1] < self.shape[1])
        cells = cells[inside]
        fresh = ~self.occupied[cells[:, 0], cells[:, 1]]
        count = int(np.count_nonzero(fresh))
        if count:
            self.occupied[cells[fresh, 0], cells[fresh, 1]] = True
            self.changed = True
        return count

    def cell_costs(self) -> tuple[np.ndarray, np.ndarray]:
        """(lethal, cost): cells the robot's centre cannot be in, and the cost of crossing each cell."""
        clearance = ndimage.distance_transform_edt(~self.occupied) * self.res if self.occupied.any() else \
            np.full(self.shape, np.inf)
        # A point may lie anywhere in its cell: half a diagonal of slack keeps a gap the robot fits open.
        self.clearance = clearance
        lethal = clearance < self.inscribed_m + self.margin_m - self.res * math.sqrt(0.5)
        lethal |= self.blocked | self.occupied
        depth = np.clip((self.inflation_m - clearance) / (self.inflation_m - self.inscribed_m), 0.0, 1.0)
        return lethal, 1.0 + self.near_weight * depth**2

    def compute(self, goal_m: np.ndarray) -> None:
        """Dijkstra from the goal's cell over the non-lethal cells; lethal and unreachable cells take the
        nearest reachable cell's value plus outside_cost per metre."""
        lethal, cost = self.cell_costs()
        nx, ny = self.shape
        goal = np.clip(self.cell_of(goal_m), 0, [nx - 1, ny - 1])
        lethal[goal[0], goal[1]] = False
        index = np.arange(nx * ny).reshape(nx, ny)
        rows, cols, weights = [], [], []
        for di, dj in ((1, 0), (0, 1), (1, 1), (1, -1)):
            a = (slice(0, nx - di), slice(max(0, -dj), ny - max(0, dj)))
            b = (slice(di, nx), slice(max(0, dj), ny + min(0, dj)))
            ok = ~lethal[a] & ~lethal[b]
            step = self.res * math.hypot(di, dj)
            rows.append(index[a][ok])
            cols.append(index[b][ok])
            weights.append(step * 0.5 * (cost[a][ok] + cost[b][ok]))
        graph = coo_matrix((np.concatenate(weights), (np.concatenate(rows), np.concatenate(cols))),
                           shape=(nx * ny, nx * ny)).tocsr()
        distance, predecessors = dijkstra(graph, directed=False, indices=int(index[goal[0], goal[1]]),
                                          return_predecessors=True)
        distance = distance.reshape(nx, ny)
        reachable = np.isfinite(distance) & ~lethal
        if reachable.any():
            gap, (ii, jj) = ndimage.distance_transform_edt(~reachable, return_indices=True)
            filled = distance[ii, jj] + self.outside_cost * gap * self.res
        else:
            filled = np.zeros(self.shape)
        self.cost = filled
        self.reachable = reachable
        self.predecessors = predecessors
        self.changed = False

    def value(self, xy: np.ndarray) -> np.ndarray:
        """The navigation function at points (..., 2), bilinear between cell centres."""
        xy = np.asarray(xy, dtype=float)
        nx, ny = self.shape
        g = (xy - self.origin) / self.res - 0.5
        gx = np.clip(g[..., 0], 0.0, nx - 1.0)
        gy = np.clip(g[..., 1], 0.0, ny - 1.0)
        outside = np.hypot(g[..., 0] - gx, g[..., 1] - gy) * self.res
        i0 = np.minimum(np.floor(gx).astype(int), max(nx - 2, 0))
        j0 = np.minimum(np.floor(gy).astype(int), max(ny - 2, 0))
        i1, j1 = np.minimum(i0 + 1, nx - 1), np.minimum(j0 + 1, ny - 1)
        fx, fy = gx - i0, gy - j0
        c = self.cost
        top = c[i0, j0] * (1 - fx) + c[i1, j0] * fx
        bottom = c[i0, j1] * (1 - fx) + c[i1, j1] * fx
        return top * (1 - fy) + bottom * fy + self.outside_cost * outside

    def block_narrowest(self, path: np.ndarray, radius_m: float) -> np.ndarray | None:
        """Close the narrowest place of `path` (cell centres): the cells within radius_m of it. Where, or None."""
        if len(path) == 0:
            return None
        cells = np.clip(self.cell_of(path), 0, [self.shape[0] - 1, self.shape[1] - 1])
        narrowest = path[int(np.argmin(self.clearance[cells[:, 0], cells[:, 1]]))]
        span = int(math.ceil(radius_m / self.res))
        centre = self.cell_of(narrowest)
        ii, jj = np.meshgrid(np.arange(centre[0] - span, centre[0] + span + 1),
                             np.arange(centre[1] - span, centre[1] + span + 1), indexing="ij")
        keep = ((ii >= 0) & (jj >= 0) & (ii < self.shape[0]) & (jj < self.shape[1])
                & (np.hypot(ii - centre[0], jj - centre[1]) * self.res <= radius_m))
        self.blocked[ii[keep], jj[keep]] = True
        self.changed = True
        return narrowest

    def path_from(self, xy: np.ndarray, max_cells: int = 5000) -> np.ndarray:
        """The Dijkstra path from the cell holding xy to the goal, as cell centres (K, 2); empty if none."""
        nx, ny = self.shape
        cell = np.clip(self.cell_of(xy), 0, [nx - 1, ny - 1])
        if not self.reachable[cell[0], cell[1]]:  # the robot's centre in a lethal cell: the best one nearby
            lo, hi = np.maximum(cell - 3, 0), np.minimum(cell + 4, [nx, ny])
            near = np.where(self.reachable[lo[0]:hi[0], lo[1]:hi[1]], self.cost[lo[0]:hi[0], lo[1]:hi[1]], np.inf)
            if not np.isfinite(near).any():
                return np.zeros((0, 2))
            cell = lo + np.array(np.unravel_index(int(np.argmin(near)), near.shape))
        node = int(cell[0] * ny + cell[1])
        nodes = [node]
        while len(nodes) < max_cells:
            node = int(self.predecessors[node])
            if node < 0:
                break
            nodes.append(node)
        cells = np.column_stack([np.array(nodes) // ny, np.array(nodes) % ny])
        return self.centre_of(cells)


# --- the planner ------------------------------------------------------------------------------------


class Dwa(Planner):
    name = "dwa"
    Params = DwaParams
    uses_map = False

    def __init__(self, params: DwaParams) -> None:
        super().__init__(params)
        self.grid: NavGrid | None = None
        self.limits: RobotLimits | None = None
        self._clear_state()

    def _clear_state(self) -> None:
        self._last = (0.0, 0.0)  # the last command (the observation has no velocity)
        self._previous: tuple[np.ndarray, float, float] | None = None  # the last pose and its time
        self._steps = 0
        self._since_replan = 0
        self._chosen = np.zeros((0, 2))
        self._path = np.zeros((0, 2))
        self._replan_ms: list[float] = []
        self._modes: dict[str, int] = {}
        self._anchor: tuple[np.ndarray, float] | None = None  # where and when the robot last moved stall_m
        self._blocks: list[np.ndarray] = []

    def reset(self, task: Task) -> None:
        super().reset(task)
        p = self.params
        limits = task.robot
        if p.max_speed_m_s > 0:
            limits = replace(limits, max_speed_m_s=min(p.max_speed_m_s, limits.max_speed_m_s))
        self.limits = limits
        self.grid = NavGrid(task.bounds, p.nav_cell_m, limits.inscribed_radius_m, p.inflation_m,
                            p.near_weight, p.outside_cost, p.margin_m)
        self._clear_state()

    # -- the pieces, each usable on its own

    def update_map(self, obs: Observation) -> None:
        """Add the observed surface points to the grid; recompute the navigation function when due."""
        assert self.grid is not None and self.task is not None, "reset() first"
        p = self.params
        self.grid.add_points(obs.surface_points_m)
        self._since_replan += 1
        position = np.asarray(obs.position_m, dtype=float)
        stalled = False
        if self._anchor is None or float(np.linalg.norm(position - self._anchor[0])) > p.stall_m:
            self._anchor = (position, float(obs.time_s))
        elif p.stall_s > 0 and obs.time_s - self._anchor[1] >= p.stall_s:
            path = self.grid.path_from(position)
            along = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(path, axis=0), axis=1))]) \
                if len(path) else np.zeros(0)
            away = np.linalg.norm(path - position, axis=1) if len(path) else np.zeros(0)
            where = self.grid.block_narrowest(path[(along <= p.block_ahead_m) & (away >= p.block_radius_m + 0.15)],
                                              p.block_radius_m)
            if where is not None:
                self._blocks.append(where)
                stalled = True
            self._anchor = (position, float(obs.time_s))
        if self._steps == 0 or stalled or (self.grid.changed and self._since_replan >= p.replan_steps):
            started = time.perf_counter()
            self.grid.compute(np.asarray(self.task.goal_m, dtype=float))
            self._replan_ms.append((time.perf_counter() - started) * 1e3)
            self._since_replan = 0
            self._path = self.grid.path_from(position)

    def measured_velocity(self, obs: Observation) -> tuple[float, float]:
        """(v, w) from the last two poses; the last command before there are two."""
        if self._previous is None:
            return self._last
        position, yaw, time_s = self._previous
        dt = obs.time_s - time_s
        if dt <= 1e-9:
            return self._last
        mid = yaw + 0.5 * wrap_angle(obs.yaw_rad - yaw)
        step = np.asarray(obs.position_m, dtype=float) - position
        return (float(step[0] * math.cos(mid) + step[1] * math.sin(mid)) / dt, wrap_angle(obs.yaw_rad - yaw) / dt)

    def evaluate(self, obs: Observation) -> dict[str, np.ndarray]:
        """Every sampled (v, w) of the window with its admissibility and cost (lower is better)."""
        assert self.grid is not None and self.task is not None and self.limits is not None, "reset() first"
        p, limits = self.params, self.limits
        window = dynamic_window(self._last, limits, p.control_dt_s, p.reverse_m_s)
        v, w = sample_window(window, p.v_samples, p.w_samples)
        v = rim_limit(v, w, limits)
        pose = np.array([obs.position_m[0], obs.position_m[1], obs.yaw_rad], dtype=float)
        start = pose
        if p.latency_s > 0:  # where the robot gets before a new command takes hold
            v_now, w_now = self.measured_velocity(obs)
            start = arcs.rollout(tuple(pose), np.array([v_now]), np.array([w_now]), np.array([p.latency_s]))[0, 0]
        reach_m, turn = float(np.max(np.abs(v))) * p.horizon_s, float(np.max(np.abs(w))) * p.horizon_s
        count = int(np.clip(math.ceil(max(reach_m / p.pose_spacing_m, turn / p.pose_spacing_rad)), 2, 60))
        times = p.horizon_s * np.arange(1, count + 1) / count
        poses = arcs.rollout((float(start[0]), float(start[1]), float(start[2])), v, w, times)  # (K, T, 3)
        points = arcs.near_points(obs.surface_points_m, start[:2],
                                  reach_m + limits.footprint_radius_m + p.clear_ref_m + 0.1)
        index = PointIndex(points, limits, max(p.clear_ref_m, p.margin_m + p.speed_margin_s * limits.max_speed_m_s))
        here = float(index.clearance(start[None])[0])
        clear = np.minimum(index.clearance(poses), bounds_clearance(poses, self.task.bounds, limits.footprint_radius_m))
        # Below the margin is a collision; where the robot already stands closer, anything closer still
        # (less a little for the estimate's noise, but never below inside_floor_m: see standing_floor).
        threshold = np.minimum(p.margin_m + p.speed_margin_s * np.abs(v), standing_floor(here, p))
        bad = clear < threshold[:, None]
        first_bad = np.where(bad.any(axis=1), bad.argmax(axis=1), len(times))  # index of the first bad pose
        t_clear = np.where(first_bad > 0, times[np.maximum(first_bad - 1, 0)], 0.0)  # the last pose known clear
        # Braking at the limits, v and w in proportion, keeps to the arc and stops where the constant arc is
        # at half the braking time: admissible if that lies within the part known clear.
        t_brake = np.maximum(np.abs(v) / limits.max_accel_m_s2, np.abs(w) / limits.max_yaw_accel_rad_s2)
        admissible = (first_bad == len(times)) | (t_clear >= t_brake / 2)
        if here < p.margin_m:  # already inside the margin: creep out, never drive on at speed
            admissible &= np.abs(v) <= p.inside_speed_m_s + 1e-9
        last_safe = np.maximum(first_bad - 1, 0)
        end = np.where((first_bad == 0)[:, None], start[None, :], poses[np.arange(len(v)), last_safe])  # (K, 3)
        ahead = np.where(v < 0, 0.0, p.forward_point_m)  # a reversing arc is read at its own end
        front = end[:, :2] + ahead[:, None] * np.column_stack([np.cos(end[:, 2]), np.sin(end[:, 2])])
        nav = self.grid.value(front)
        mask = np.arange(len(times))[None, :] <= last_safe[:, None]
        c_min = np.where(first_bad == 0, here, np.where(mask, clear, np.inf).min(axis=1))
        cost = (p.nav_weight * nav
                + p.clear_weight * np.clip(1.0 - c_min / p.clear_ref_m, 0.0, 1.0)
                + p.speed_weight * (1.0 - v / limits.max_speed_m_s)
                + p.turn_weight * np.abs(w) / limits.max_yaw_rate_rad_s)
        return {"v": v, "w": w, "admissible": admissible, "cost": cost, "poses": poses, "clearance": clear,
                "window": np.array(window), "here_clearance": np.array(here), "index": index}

    def _recovery(self, obs: Observation, scored: dict[str, Any]) -> tuple[float, float, str]:
        """No admissible arc: turn in place toward the navigation function's descent if that keeps clear."""
        assert self.limits is not None
        p, limits = self.params, self.limits
        v0, w0 = self._last
        dv, dw = limits.max_accel_m_s2 * p.control_dt_s, limits.max_yaw_accel_rad_s2 * p.control_dt_s
        v_cmd = max(0.0, v0 - dv) if v0 >= 0 else min(0.0, v0 + dv)
        target = self.descent_heading(obs.position_m)
        if target is not None:
            error = wrap_angle(target - obs.yaw_rad)
            sense = 1.0 if error >= 0 else -1.0
            angles = obs.yaw_rad + sense * np.linspace(0.0, min(abs(error), math.pi / 2) + 0.05, 12)[1:]
            spin = np.column_stack([np.full_like(angles, obs.position_m[0]),
                                    np.full_like(angles, obs.position_m[1]), angles])
            here = float(scored["here_clearance"])
            clear = scored["index"].clearance(spin)
            if abs(error) > 0.05 and bool(np.all(clear >= min(p.margin_m, standing_floor(here, p)))):
                want = sense * min(limits.max_yaw_rate_rad_s, math.sqrt(2 * limits.max_yaw_accel_rad_s2 * abs(error)))
                return v_cmd, float(np.clip(want, w0 - dw, w0 + dw)), "rotate"
        return v_cmd, float(np.clip(0.0, w0 - dw, w0 + dw)), "stop"

    def descent_heading(self, xy: np.ndarray) -> float | None:
        """The direction the navigation function falls fastest from xy (None on a flat spot)."""
        assert self.grid is not None
        ring = np.linspace(-math.pi, math.pi, 32, endpoint=False)
        around = np.asarray(xy, dtype=float)[None, :] + 2 * self.grid.res * np.column_stack([np.cos(ring),
                                                                                             np.sin(ring)])
        values = self.grid.value(around)
        best = int(np.argmin(values))
        if values[best] >= float(self.grid.value(np.asarray(xy, dtype=float))) - 1e-9:
            return None
        return float(ring[best])

    def act(self, obs: Observation) -> Command:
        assert self.limits is not None, "reset() first"
        self.update_map(obs)
        scored = self.evaluate(obs)
        admissible = scored["admissible"]
        info: dict[str, Any] = {}
        if admissible.any():
            cost = np.where(admissible, scored["cost"], np.inf)
            best = int(np.argmin(cost))
            v, w, mode = float(scored["v"][best]), float(scored["w"][best]), "arc"
            self._chosen = scored["poses"][best, :, :2]
            info["cost"] = float(cost[best])
        else:
            v, w, mode = self._recovery(obs, scored)
            self._chosen = np.zeros((0, 2))
        v = arcs.rim_limited(v, w, self.limits)
        self._last = (v, w)
        self._previous = (np.array(obs.position_m, dtype=float), float(obs.yaw_rad), float(obs.time_s))
        self._steps += 1
        self._modes[mode] = self._modes.get(mode, 0) + 1
        info.update(mode=mode, admissible=int(np.count_nonzero(admissible)), samples=int(len(admissible)))
        if mode == "stop":
            info["message"] = "no admissible arc and turning in place is not clear: braking"
        # The direction is the heading moved along (never zero: braking is not a vanished field).
        heading = obs.yaw_rad + (math.pi if v < 0 else 0.0)
        return Command(np.array([math.cos(heading), math.sin(heading)]), v, w, info)

    def overlay(self) -> dict[str, np.ndarray]:
        return {"global_path": self._path, "chosen_arc": self._chosen,
                "blocked_gaps": np.array(self._blocks).reshape(-1, 2)}

    def stats(self) -> dict[str, Any]:
        return {"replans": len(self._replan_ms),
                "mean_replan_ms": float(np.mean(self._replan_ms)) if self._replan_ms else 0.0,
                "max_replan_ms": float(np.max(self._replan_ms)) if self._replan_ms else 0.0,
                "modes": dict(self._modes), "blocked_gaps": len(self._blocks)}


def entries() -> list[PlannerEntry]:
    return [PlannerEntry("dwa", "dynamic window approach (Fox et al. 1997) on the lidar estimate, scored by a "
                         "navigation function on the accumulated estimate (move_base's DWA)", DwaParams, Dwa, False)]
