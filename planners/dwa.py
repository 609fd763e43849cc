"""The dynamic window approach (Fox, Burgard and Thrun, 1997) on the lidar estimate, with a navigation function.

Every control step the planner samples the *dynamic window*: the (v, w) the robot can reach from its
last command within one control period under `RobotLimits.max_accel_m_s2` / `max_yaw_accel_rad_s2`,
intersected with the speed and yaw-rate limits (and the base's rim-speed cap, `arcs.rim_limited`).
The observation carries no velocity, so the planner keeps its own last command. Each (v, w) is rolled
out as a constant arc for `horizon_s` (`arcs.rollout`), starting where the robot's measured motion (from
its last two poses) takes it in `latency_s` (the base's lag before a new command takes hold), and the
footprint rectangle's clearance to the estimated surface points (`Observation.surface_points_m`) is
measured at poses along it (`freespace.PointIndex`: exact, a k-d tree and `geometry.footprint_clearance`'s
formula). Where the estimate has seen something move, the arcs are checked against the static surface and
against the movers where their velocities take them by the time the robot is at each pose
(`planners.movers.predicted_gaps`), and movers' points never enter the navigation costmap.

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
  times a cell cost) on a costmap (`planners.costmap.Costmap`, nav_cell_m) of every estimated surface point
  seen so far (the planner keeps its own copy: the observation holds only the points within 6 m). Occupied
  cells and cells whose centre lies closer to an occupied cell than the inscribed radius + margin_m (less
  half a cell's diagonal: a point may lie anywhere in its cell, and a gap the robot fits must stay open) are lethal;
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

from planners import arcs
from planners.base import Command, Observation, Planner, PlannerEntry, RobotLimits, Task, wrap_angle
from planners.costmap import Costmap
from planners.freespace import PointIndex, bounds_clearance
from planners.movers import predicted_gaps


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
        for name in ("horizon_s", "pose_spacing_m", "pose_spacing_rad", "clear_ref_m",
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


# --- the planner ------------------------------------------------------------------------------------


class Dwa(Planner):
    name = "dwa"
    Params = DwaParams
    uses_map = False

    def __init__(self, params: DwaParams) -> None:
        super().__init__(params)
        self.grid: Costmap | None = None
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
        self.grid = Costmap(task.bounds, p.nav_cell_m, limits.inscribed_radius_m, p.inflation_m,
                            p.near_weight, p.outside_cost, p.margin_m)
        self._clear_state()

    # -- the pieces, each usable on its own

    def update_map(self, obs: Observation) -> None:
        """Add the observed surface points to the grid; recompute the navigation function when due."""
        assert self.grid is not None and self.task is not None, "reset() first"
        p = self.params
        self.grid.add_points(obs.static_surface_m())  # movers are no part of the map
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
        window = dynamic_window(self._last, limits, self.task.control_period_s, p.reverse_m_s)
        v, w = sample_window(window, p.v_samples, p.w_samples)
        v = arcs.rim_limited(v, w, limits)
        pose = np.array([obs.position_m[0], obs.position_m[1], obs.yaw_rad], dtype=float)
        start = pose
        if p.latency_s > 0:  # where the robot gets before a new command takes hold
            v_now, w_now = self.measured_velocity(obs)
            start = arcs.rollout(tuple(pose), np.array([v_now]), np.array([w_now]), np.array([p.latency_s]))[0, 0]
        reach_m, turn = float(np.max(np.abs(v))) * p.horizon_s, float(np.max(np.abs(w))) * p.horizon_s
        count = int(np.clip(math.ceil(max(reach_m / p.pose_spacing_m, turn / p.pose_spacing_rad)), 2, 60))
        times = p.horizon_s * np.arange(1, count + 1) / count
        poses = arcs.rollout((float(start[0]), float(start[1]), float(start[2])), v, w, times)  # (K, T, 3)
        points = arcs.near_points(obs.static_surface_m(), start[:2],
                                  reach_m + limits.footprint_radius_m + p.clear_ref_m + 0.1)
        index = PointIndex(points, limits, max(p.clear_ref_m, p.margin_m + p.speed_margin_s * limits.max_speed_m_s))
        here = float(index.clearance(start[None])[0])
        clear = np.minimum(index.clearance(poses), bounds_clearance(poses, self.task.bounds, limits.footprint_radius_m))
        mover_gaps = None
        if obs.movers is not None:  # each arc against where the movers will be when the robot is there
            ahead = times + (p.latency_s if p.latency_s > 0 else 0.0)
            mover_gaps = predicted_gaps(poses, ahead, obs.movers, limits.footprint_radius_m)
            clear = np.minimum(clear, mover_gaps)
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
        if mover_gaps is not None:  # stopping short is no refuge from a mover: the whole arc must keep clear of them
            admissible &= mover_gaps.min(axis=1) >= p.margin_m + p.speed_margin_s * np.abs(v)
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
        """No admissible arc: turn in place toward the navigation function's descent if that keeps clear. With a
        mover about, standing is no refuge: the arc of the window that keeps the most clearance over its horizon
        (to the static surface and to the movers where they will be)."""
        assert self.limits is not None and self.task is not None
        p, limits, dt = self.params, self.limits, self.task.control_period_s
        if obs.movers is not None and len(obs.movers.disc_radii_m):
            best = int(np.argmax(scored["clearance"].min(axis=1)))
            return float(scored["v"][best]), float(scored["w"][best]), "evade"
        v0, w0 = self._last
        dv, dw = limits.max_accel_m_s2 * dt, limits.max_yaw_accel_rad_s2 * dt
        v_cmd = max(0.0, v0 - dv) if v0 >= 0 else min(0.0, v0 + dv)
        target = self.descent_heading(obs.position_m)
        if target is not None:
            error = wrap_angle(target - obs.yaw_rad)
            sense = 1.0 if error >= 0 else -1.0
            pose = (float(obs.position_m[0]), float(obs.position_m[1]), float(obs.yaw_rad))
            spin = arcs.turn_in_place_poses(pose, sense, min(abs(error), math.pi / 2) + 0.05, 12)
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
                         "navigation function on the accumulated estimate (move_base's DWA)", DwaParams, Dwa, False,
                         map_modes=("sensed",))]
