"""A safety layer for reactive planners: the method chooses the direction, this layer the speed.

The paper gives a direction of motion, not a speed, so the layer changes only how fast (and,
when the way ahead is blocked, whether to turn in place) - never where the method points:
1. Proximity (as regulated pure pursuit does): the speed is capped in proportion to the
   footprint's clearance to the sensed surfaces, from full speed at `slow_clearance_m` down
   to `min_speed_m_s` at the margin.
2. The commanded arc is rolled out `horizon_s` ahead (same curvature) against the sensed
   surfaces; the speed is cut to what stops the robot, at its deceleration limit and after one
   control period, before the footprint comes within `margin_m` of a surface.
3. Turns are held to the base's lateral grip (v x w <= max_lateral_accel_m_s2, with v the
   larger of the commanded and the measured speed): a skid-steer base that turns harder slides
   on along its old heading instead (measured: from 1.5 m/s, a hard turn still carried the compact
   0.3 m on, where braking straight stops it in 0.09 m).
4. If it cannot advance at all: brake straight while the base still moves; then turn in place
   towards the method's direction if the turning footprint stays clear; else back up straight
   for room if that is clear; else turn the other way; else stop.
5. Already inside the margin (the base's real motion is not the model's arc: a skid-steer base
   slips, and does not turn about its origin), only a move that gains `recover_gain_m` of
   clearance over its horizon is taken, in the order of 4, and on the way it may come no closer
   than `inside_floor_m` (a rectangle beside a wall cannot turn away without swinging a corner
   towards it), nor closer at all once it is inside that; else it stops. A move that merely
   kept the clearance would let the real base creep closer, a little at every step, into a
   contact (`tests/test_safety.py` holds the case).
6. Movers (where the estimate has seen something move): 1-5 run against the static surface, and the
   command they give is then checked against the movers where their velocities take them over the
   horizon (each a disc, the robot its circumscribed disc: `planners.movers`). If that comes within
   the margin, standing still is no refuge: the layer takes, of the method's command, stopping,
   backing straight (at `reverse_m_s` or half the top speed), turning in place either way, the
   forward arcs at half the top speed turning left or right (at half or all of the escape turn
   rate) and at the top speed straight or turning (at half the escape rate: a mover from behind is
   outrun, not waited for) and the method's own at half and a quarter of its speed, the one whose first
   predicted conflict with a mover (a gap under the margin, which grows by `mover_spread_m_s` for every
   second ahead: a mover's predicted place is off by its velocity's error times the time) comes latest over
   `mover_horizon_s`; of those with none, the least change (the method's way at half, then a quarter of its
   speed: yielding to a mover that crosses ahead; then standing still), else the one that keeps the largest
   predicted clearance (it had backed away at speed from a mover that would pass ahead); while staying
   clear of the static surface over the horizon (no closer than the margin, or than it already is) and
   inside the world's bounds; the method's own command wherever it does as well. Of options whose first
   conflict comes equally soon, the one whose gap is the larger at that instant (where a mover is upon the
   robot whatever it does, every option conflicts at once: the one that closes on it the slowest, not the
   method's command on to the goal, which had driven into it). State "evading". Having evaded at the last
   control step, the layer gives the method its command back only once that keeps the margin over the whole
   of `mover_horizon_s`, not only the static horizon: between the two it had gone back and forth each step,
   the method's command taking back what the evasion had gained. (Over the short horizon alone, backing
   slowly from a mover that comes on faster looked best until the moment it was hit.) With
   `safety_unconfirmed=on`, the tracks not yet classed moving but estimated at least
   `safety_unconfirmed_speed_m_s` fast count as movers in 6 too (off by default). With
   `safety_blind_backing=on` (off by default), a way out backing faster than `safety_reverse_m_s` meets a
   conflict in 6 from the first pose where the rear of the footprint leaves the space a scan of the last
   `safety_seen_free_s` saw free (`planners.seen`): a lidar that does not see behind had backed the robot at
   speed into a mover come from behind. With `safety_evasion_proximity=on` (off by default), the way out 6 chose
   is then held to 1's cap for the static surface's clearance where the robot stands, backing too (1 holds the
   method's command forward only): a way out at the top speed beside a wall, its static check passed along the
   model's arc, had slid the real base into the margin, too fast to stop there. (The choice is made at the way
   out's own speed; its predicted gaps are the faster option's.)
The measured speed comes from successive poses (the observation has no velocity).
With `safety=off` (the parameter every reactive planner has) the method's command is used raw,
as the paper reproduction does.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from planners.arcs import depth_inside, near_points, rim_limited, rollout, turn_in_place_poses
from planners.base import Command, Movers, Observation, RobotLimits, wrap_angle
from planners.compiled import compiled
from planners.geometry import first_pose_within, footprint_clearance, pose_clearance
from planners.movers import predicted_gaps
from planners.seen import RecentFreeSpace

SAFETY_MODES = ("on", "off")


@dataclass(frozen=True)
class SafetyParams:
    """The safety layer's settings; every potential-field planner's parameters include them (`--param
    safety_margin_m=0.08`), so each number that changes its behaviour can be set and is recorded."""

    safety: str = "on"  # "on": the safety layer sets the speed; "off": the raw method
    safety_margin_m: float = 0.05  # the footprint keeps at least this far from every sensed surface
    safety_slow_clearance_m: float = 0.6  # proximity regulation: full speed beyond this clearance
    safety_min_speed_m_s: float = 0.15  # the proximity cap never goes below this (the arc check still may)
    safety_horizon_s: float = 1.0  # how far ahead the commanded arc is checked
    safety_mover_horizon_s: float = 2.0  # how far ahead the ways out are compared, against the movers
    # The margin to a mover grows by this much per second ahead: its predicted place is off by the error of its
    # estimated velocity times the time (the tracker's is 0.3 m/s on the tuning worlds).
    safety_mover_spread_m_s: float = 0.3
    # "on": among movers, a track not yet classed moving but estimated at least this fast is taken as a mover too
    # (a cylinder coming head on was classed only 0.5 m off); "off", the default: no gain on held-out generated worlds.
    safety_unconfirmed: str = "off"
    safety_unconfirmed_speed_m_s: float = 0.5
    # "on": among movers, a way out that backs faster than safety_reverse_m_s meets a conflict where the rear of
    # the footprint leaves the space a scan of the last safety_seen_free_s saw free (a lidar that does not see
    # behind had backed the robot at speed into a mover come from behind); "off", the default: no gain on
    # held-out generated worlds.
    safety_blind_backing: str = "off"
    safety_seen_free_s: float = 1.0
    # "on": rule 6's way out is held to rule 1's proximity cap (its speed in proportion to the static surface's
    # clearance where the robot stands), backing too; "off", the default: on, the robot's own collisions fall on the
    # generated worlds (11 to 2 tuning, 11 to 1 held out), but movers' hits rise more and held out it loses goals.
    safety_evasion_proximity: str = "off"
    safety_samples: int = 20  # poses along the arc
    safety_turn_check_rad: float = 0.6  # a turn in place must stay clear over this much rotation
    safety_reverse_m_s: float = 0.2  # backing-up speed when neither going on nor turning is possible
    safety_recover_gain_m: float = 0.005  # inside the margin, a move must gain this much clearance in its horizon
    safety_inside_floor_m: float = 0.02  # ... and come no closer than this on the way
    safety_braking_speed_m_s: float = 0.15  # measured faster, a blocked robot brakes before it turns or backs
    safety_creep_m_s: float = 0.02  # a forward speed at most this counts as not advancing
    safety_escape_turn_rate_rad_s: float = 1.5  # the rate of a turn in place the layer chooses (within the robot's)

    def __post_init__(self) -> None:
        if self.safety not in SAFETY_MODES:
            raise ValueError(f"safety must be one of {', '.join(SAFETY_MODES)}")
        for name in ("safety_unconfirmed", "safety_blind_backing", "safety_evasion_proximity"):
            if getattr(self, name) not in SAFETY_MODES:
                raise ValueError(f"{name} must be one of {', '.join(SAFETY_MODES)}")
        if self.safety_margin_m < 0 or self.safety_slow_clearance_m <= self.safety_margin_m:
            raise ValueError("safety_margin_m must be non-negative and below safety_slow_clearance_m")
        if self.safety_horizon_s <= 0 or self.safety_samples < 2 or self.safety_turn_check_rad <= 0:
            raise ValueError("safety_horizon_s and safety_turn_check_rad must be positive, safety_samples at least 2")
        if self.safety_mover_horizon_s < self.safety_horizon_s:
            raise ValueError("safety_mover_horizon_s must be at least safety_horizon_s")
        if self.safety_recover_gain_m < 0 or not 0 <= self.safety_inside_floor_m <= self.safety_margin_m:
            raise ValueError("safety_recover_gain_m must be non-negative, safety_inside_floor_m within "
                             "[0, safety_margin_m]")
        for name in ("safety_mover_spread_m_s", "safety_unconfirmed_speed_m_s", "safety_seen_free_s",
                     "safety_min_speed_m_s", "safety_reverse_m_s", "safety_braking_speed_m_s", "safety_creep_m_s",
                     "safety_escape_turn_rate_rad_s"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name} must be non-negative")


class SafetyLayer:
    """Filters a planner's commands; one per episode (it keeps the last pose to measure speed)."""

    def __init__(self, limits: RobotLimits, params: SafetyParams = SafetyParams(), period_s: float = 0.05,
                 bounds: tuple[float, float, float, float] | None = None) -> None:
        self.limits = limits
        self.params = params
        self.period_s = period_s  # the control period: the reaction delay a stop must allow for (Task's)
        self.bounds = bounds  # the world's (Task's): an evasion that would take the footprint out of them is not taken
        self._last: tuple[float, float, float] | None = None  # time, position (x, y)
        self._speed_m_s = 0.0  # the speed measured at the last pose (a second command of the same step reuses it)
        self._evasion = (-math.inf, False, False)  # a step's time; whether the step before it, and it, ended evading
        # What depends only on the parameters, made once: the times along the static check's arcs (t > 0) ...
        p = params
        self._times_s = np.linspace(0.0, p.safety_horizon_s, p.safety_samples + 1)[1:]
        # ... and along the movers' (over t > 0: at t = 0 every option stands where the robot does, and would tie
        # them all), how many of those the static check's horizon holds (a prefix), their margins to a mover ...
        samples = int(round(p.safety_samples * p.safety_mover_horizon_s / p.safety_horizon_s))
        self._mover_times_s = np.linspace(0.0, p.safety_mover_horizon_s, samples + 1)[1:]
        self._near_count = int(np.count_nonzero(self._mover_times_s <= p.safety_horizon_s + 1e-9))
        self._mover_margins_m = p.safety_margin_m + p.safety_mover_spread_m_s * self._mover_times_s
        # ... and rule 6's ways out but the method's own (the first and the last two, set at each step).
        turn = min(limits.max_yaw_rate_rad_s, p.safety_escape_turn_rate_rad_s)
        half, top = 0.5 * limits.max_speed_m_s, limits.max_speed_m_s
        options = np.array([(0.0, 0.0), (0.0, 0.0), (-p.safety_reverse_m_s, 0.0), (-half, 0.0), (0.0, turn),
                            (0.0, -turn), (half, turn / 2), (half, -turn / 2), (half, turn), (half, -turn), (top, 0.0),
                            (top, turn / 2), (top, -turn / 2), (0.0, 0.0), (0.0, 0.0)])
        self._options = options
        self._never_unseen = np.full(len(options), len(self._mover_times_s), dtype=np.int64)  # `_first_unseen`'s none
        self._never_leaves = np.zeros(len(options), dtype=np.bool_)
        on = p.safety_blind_backing == "on"
        self._free = RecentFreeSpace(p.safety_seen_free_s, p.safety_margin_m) if on else None  # what was seen free

    @property
    def reach_m(self) -> float:
        """How far from the robot a surface can matter to the layer: the arc's length at top speed over the
        horizon, the footprint and the proximity regulation's reach beyond it."""
        p, limits = self.params, self.limits
        return limits.max_speed_m_s * p.safety_horizon_s + limits.footprint_radius_m + p.safety_slow_clearance_m

    def note_pose(self, obs: Observation) -> None:
        """A step not filtered (nothing to mind): its pose kept, so the next filtered step measures its speed."""
        self._last = (obs.time_s, float(obs.position_m[0]), float(obs.position_m[1]))
        if self._free is not None:
            self._free.add(obs.time_s, obs.rays)

    def measured_speed_m_s(self, obs: Observation) -> float:
        """Forward speed from the last pose to this one (0 on the first call; a second call at the same pose
        and time, for another command of the same step, gives the first call's)."""
        x, y = float(obs.position_m[0]), float(obs.position_m[1])
        last, self._last = self._last, (obs.time_s, x, y)
        if last is not None and obs.time_s == last[0] and x == last[1] and y == last[2]:
            return self._speed_m_s
        if last is None or obs.time_s <= last[0]:
            self._speed_m_s = 0.0
            return 0.0
        dt = obs.time_s - last[0]
        self._speed_m_s = float((x - last[1]) / dt * math.cos(obs.yaw_rad) + (y - last[2]) / dt * math.sin(obs.yaw_rad))
        return self._speed_m_s

    def filter(self, obs: Observation, command: Command) -> Command:
        if self._free is not None:
            self._free.add(obs.time_s, obs.rays)
        movers = obs.movers if obs.movers is not None and len(obs.movers.disc_radii_m) else None
        if movers is None:
            surface = obs.surface_points_m if len(obs.surface_points_m) else obs.obstacle_points_m
        else:
            surface = obs.static_surface_m()
        # The static surface near enough to matter, and the footprint's clearance to it where the robot stands: once
        # a step, for 1-5 and 6 alike.
        points = near_points(surface, obs.position_m, self.reach_m)
        pose = (float(obs.position_m[0]), float(obs.position_m[1]), float(obs.yaw_rad))
        clearance = pose_clearance(pose, points, self.limits)
        safe = self._filter(obs, command, pose, points, clearance)
        if movers is None:
            return safe
        return self._against_movers(obs, safe, pose, points, clearance, movers)

    def _against_movers(self, obs: Observation, safe: Command, pose: tuple[float, float, float], points: np.ndarray,
                        here: float, movers: Movers) -> Command:
        """6 of the module's rules: the command kept if the movers' predicted discs leave it the margin."""
        p, limits = self.params, self.limits
        times, near, margins = self._mover_times_s, self._near_count, self._mover_margins_m
        options = self._options.copy()  # the ways out; the method's own first and last
        for k, scale in ((0, 1.0), (len(options) - 2, 0.5), (len(options) - 1, 0.25)):
            options[k] = (scale * safe.linear_m_s, scale * safe.angular_rad_s)
        options[:, 0] = rim_limited(options[:, 0], options[:, 1], limits)
        v, w = options[:, 0], options[:, 1]
        poses = rollout(pose, v, w, times)  # (O, T, 3)
        if p.safety_unconfirmed == "on":
            movers = self._with_unconfirmed(obs, movers)
        gaps = predicted_gaps(poses, times, movers, limits.footprint_radius_m)  # (O, T)
        checked = len(times) if self._evaded_before(obs.time_s) else near  # hysteresis: rule 6's last clause
        if (gaps[0, :checked] >= margins[:checked]).all():
            self._note_evasion(obs.time_s, False)
            return safe
        # Backing at speed into space not seen free: a conflict from that pose on (`_first_unseen`).
        unseen = self._first_unseen(poses, v) if self._free is not None else self._never_unseen
        leaves = self._never_leaves
        if self.bounds is not None:  # no way out of the world: backing away from a mover had taken robots out of it
            # The footprint's depth inside the bounds, where the robot stands and along each option (over the static
            # check's horizon): an option may not take the footprint out, nor, where it is out already, further out.
            now = float(depth_inside(np.array([[pose]]), 1, self.bounds, limits.footprint_radius_m)[0])
            leaves = depth_inside(poses, near, self.bounds, limits.footprint_radius_m) < min(now, 0.0) - 1e-9
        # The option whose first conflict (a gap under the margin) comes latest; of those with none, the one
        # with the largest least gap (scored above any conflict's time). Among equals, the larger gap at the
        # first conflict.
        scores, ties, least, order = _kernels().ways_out(np.ascontiguousarray(gaps), margins, times, unseen, leaves,
                                                         p.safety_mover_horizon_s)
        best = 0  # the layer's own command already answers for the static surface
        scores_list, ties_list = scores.tolist(), ties.tolist()
        for k in order.tolist():  # the best first: the static check only as needed
            if scores_list[k] < scores_list[0] - 1e-9 or (scores_list[k] <= scores_list[0] + 1e-9
                                                          and ties_list[k] <= ties_list[0] + 1e-9):
                break  # no better than the method's own command
            if first_pose_within(poses[k, :near], points, limits, min(p.safety_margin_m, here)) < 0:
                best = k
                break
        self._note_evasion(obs.time_s, True)
        info = dict(safe.info)
        info.update(safety="evading", mover_gap_m=float(least[best]))
        linear, angular = float(v[best]), float(w[best])
        if best != 0 and p.safety_evasion_proximity == "on":  # forward or backing: the clearance is all round
            cap = self._proximity_cap(here)
            if abs(linear) > cap:
                linear, angular = math.copysign(cap, linear), angular * cap / abs(linear)
        return Command(safe.direction, linear, angular, info)

    def _proximity_cap(self, clearance: float) -> float:
        """Rule 1: the speed allowed at this clearance to the static surface."""
        p = self.params
        # np.clip's on floats: the lower bound, then the upper
        fraction = min(max((clearance - p.safety_margin_m) / (p.safety_slow_clearance_m - p.safety_margin_m), 0.0), 1.0)
        return max(self.limits.max_speed_m_s * fraction, p.safety_min_speed_m_s)

    def _first_unseen(self, poses: np.ndarray, v: np.ndarray) -> np.ndarray:
        """(O,) per option, the first of its poses whose footprint's rear (its back and the two points 45 degrees
        either side) lies outside the space seen free, for the options backing faster than `safety_reverse_m_s`;
        the number of poses (none) for the others."""
        out = np.full(len(v), poses.shape[1])
        fast = np.flatnonzero(v < -self.params.safety_reverse_m_s - 1e-9)
        if not len(fast) or self._free is None:
            return out
        along = poses[fast]  # (F, T, 3)
        r = self.limits.footprint_radius_m
        angles = along[:, :, 2:3] + math.pi + np.array([-math.pi / 4, 0.0, math.pi / 4])  # (F, T, 3)
        rear = np.stack([along[:, :, 0:1] + r * np.cos(angles), along[:, :, 1:2] + r * np.sin(angles)], axis=-1)
        seen = self._free.seen_free(rear.reshape(-1, 2)).reshape(len(fast), poses.shape[1], 3)
        unseen = np.logical_not(np.all(seen, axis=2))
        out[fast] = np.where(unseen.any(axis=1), unseen.argmax(axis=1), poses.shape[1])
        return out

    def _with_unconfirmed(self, obs: Observation, movers: Movers) -> Movers:
        """The movers' discs and those of the tracks not yet classed moving whose estimated speed is at least
        `safety_unconfirmed_speed_m_s`: a mover is classed only after `confirm_hits` scans, late for one coming
        head on."""
        tracks = obs.tracks
        if tracks is None or not len(tracks.radii_m):
            return movers
        fast = ~tracks.moving & (np.hypot(tracks.velocities_m_s[:, 0], tracks.velocities_m_s[:, 1])
                                 >= self.params.safety_unconfirmed_speed_m_s)
        if not fast.any():
            return movers
        return Movers(movers.surface_m, movers.surface_velocity_m_s,
                      np.vstack([movers.disc_centres_m, tracks.positions_m[fast]]),
                      np.vstack([movers.disc_velocities_m_s, tracks.velocities_m_s[fast]]),
                      np.concatenate([movers.disc_radii_m, tracks.radii_m[fast]]))

    def _evaded_before(self, time_s: float) -> bool:
        """Whether the control step just before this one ended evading (a second command of the same step is
        judged as the first was)."""
        at, before, last = self._evasion
        if time_s != at:
            before = last and time_s - at <= 1.5 * self.period_s
            self._evasion = (time_s, before, False)
        return before

    def _note_evasion(self, time_s: float, evading: bool) -> None:
        self._evasion = (time_s, self._evasion[1], evading)

    def _filter(self, obs: Observation, command: Command, pose: tuple[float, float, float], points: np.ndarray,
                clearance: float) -> Command:
        """1-5 of the module's rules, against the surface `points` near the robot (its footprint `clearance` off)."""
        p, limits = self.params, self.limits
        speed = self.measured_speed_m_s(obs)
        v = rim_limited(max(command.linear_m_s, 0.0), command.angular_rad_s, limits)
        w = command.angular_rad_s
        state = "clear"
        cap = self._proximity_cap(clearance)
        if v > cap:
            w *= cap / v  # same curvature: the same path, slower
            v = cap
            state = "slowed"
        grip = limits.max_lateral_accel_m_s2
        if abs(w) * v > grip:  # the turn the method asks for, at a speed the base can make it
            v = grip / abs(w)
            state = "slowed"
        moving = max(v, speed)
        if abs(w) * moving > grip:  # still too fast (braking takes a moment): turn as hard as grip allows
            w = math.copysign(grip / moving, w)
            state = "slowed"
        if len(points) == 0:
            return _with(command, v, w, state, clearance, speed)
        if clearance < p.safety_margin_m:
            if speed > p.safety_braking_speed_m_s:
                return _with(command, 0.0, 0.0, "braking", clearance, speed)
            return self._recover(obs, command, pose, points, v, w, clearance, speed)
        if v > 1e-6:
            # Checked at the larger of the commanded and the measured speed: the base takes a moment to slow.
            free_m = self._free_distance(pose, moving, w * moving / v, points, p.safety_margin_m)
            stop_v = math.sqrt(2.0 * limits.max_accel_m_s2 * max(free_m - moving * self.period_s, 0.0))
            if stop_v < v:
                w *= stop_v / v
                v = stop_v
                state = "slowed"
            if v > p.safety_creep_m_s and stop_v >= p.safety_creep_m_s:
                return _with(command, v, w, state, clearance, speed)
        if speed > p.safety_braking_speed_m_s:
            return _with(command, 0.0, 0.0, "braking", clearance, speed)
        return self._blocked(obs, command, pose, points, clearance, speed)

    def _free_distance(self, pose: tuple[float, float, float], v: float, w: float, points: np.ndarray,
                       floor: float) -> float:
        """Arc length along the commanded arc before the footprint comes within `floor` of a surface."""
        times = self._times_s
        blocked = first_pose_within(rollout(pose, np.array([v]), np.array([w]), times)[0], points, self.limits, floor)
        if blocked < 0:
            return math.inf
        return abs(v) * (times[blocked - 1] if blocked > 0 else 0.0)

    def _turn_poses(self, pose: tuple[float, float, float], sense: float) -> np.ndarray:
        return turn_in_place_poses(pose, sense, self.params.safety_turn_check_rad, 8)

    def _turn_free(self, pose: tuple[float, float, float], sense: float, points: np.ndarray, floor: float) -> bool:
        return bool(np.all(footprint_clearance(self._turn_poses(pose, sense), points, self.limits) >= floor))

    def _recover(self, obs: Observation, command: Command, pose: tuple[float, float, float], points: np.ndarray,
                 v: float, w: float, clearance: float, speed: float) -> Command:
        """Inside the margin: the first move of 4's order that gains clearance (within the floor); else stop."""
        p = self.params
        need, lowest = clearance + p.safety_recover_gain_m, min(clearance, p.safety_inside_floor_m)

        def gains(poses: np.ndarray) -> bool:
            along = footprint_clearance(poses, points, self.limits)
            return bool(np.all(along >= lowest) and along[-1] >= need)

        times = self._times_s
        if v > p.safety_creep_m_s and gains(rollout(pose, np.array([v]), np.array([w]), times)[0]):
            return _with(command, v, w, "recovering", clearance, speed)
        return self._escape(obs, command, clearance, speed,
                            turn_ok=lambda sense: gains(self._turn_poses(pose, sense)),
                            back_ok=lambda: gains(rollout(pose, np.array([-p.safety_reverse_m_s]), np.array([0.0]),
                                                          times)[0]))

    def _blocked(self, obs: Observation, command: Command, pose: tuple[float, float, float], points: np.ndarray,
                 clearance: float, speed: float) -> Command:
        p, raw_w = self.params, command.angular_rad_s
        wants_to_turn = command.linear_m_s <= p.safety_creep_m_s and abs(raw_w) > 1e-6
        if wants_to_turn and self._turn_free(pose, math.copysign(1.0, raw_w), points, p.safety_margin_m):
            return _with(command, 0.0, raw_w, "clear", clearance, speed)  # the method itself turns in place
        return self._escape(
            obs, command, clearance, speed,
            turn_ok=lambda sense: self._turn_free(pose, sense, points, p.safety_margin_m),
            back_ok=lambda: self._free_distance(pose, -p.safety_reverse_m_s, 0.0, points, p.safety_margin_m)
            > p.safety_reverse_m_s * p.safety_horizon_s * 0.5)

    def _escape(self, obs: Observation, command: Command, clearance: float, speed: float,
                turn_ok: Callable[[float], bool], back_ok: Callable[[], bool]) -> Command:
        """Turn in place the way the method wants; else back up for room (turning the other way would only be
        undone by the method at the next step); else turn the other way; else stop. Each if `*_ok` allows it."""
        sense = _wanted_sense(obs, command)
        turn_rate = min(self.limits.max_yaw_rate_rad_s, self.params.safety_escape_turn_rate_rad_s)
        if turn_ok(sense):
            return _with(command, 0.0, sense * turn_rate, "turning", clearance, speed)
        if back_ok():
            return _with(command, -self.params.safety_reverse_m_s, 0.0, "reversing", clearance, speed)
        if turn_ok(-sense):
            return _with(command, 0.0, -sense * turn_rate, "turning", clearance, speed)
        return _with(command, 0.0, 0.0, "stopped", clearance, speed)


def _wanted_sense(obs: Observation, command: Command) -> float:
    """+1 (left) or -1: the way the method's direction lies from the heading, else its own turn."""
    wanted = command.angular_rad_s
    if float(np.linalg.norm(command.direction)) > 1e-9:
        error = wrap_angle(math.atan2(command.direction[1], command.direction[0]) - obs.yaw_rad)
        wanted = error if abs(error) > 1e-3 else wanted
    return 1.0 if wanted >= 0 else -1.0


def _with(command: Command, linear: float, angular: float, state: str, clearance: float, speed: float) -> Command:
    info = dict(command.info)
    info.update(safety=state, safety_clearance_m=clearance, measured_speed_m_s=speed,
                raw_command=(command.linear_m_s, command.angular_rad_s))
    return Command(command.direction, float(linear), float(angular), info)


def _ways_out(gaps: np.ndarray, margins: np.ndarray, times: np.ndarray, unseen: np.ndarray, leaves: np.ndarray,
              horizon_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Rule 6's ways out (gaps (O, T) to the movers along each, the margins and times (T,), the first pose not seen
    free (O,), whether each leaves the bounds (O,)) scored (compiled): (scores, ties, least gaps, the order to try
    them in: scores falling, then ties falling, then the options' order), the floats and the order of the numpy
    expressions they replaced (`tests/test_safety.py` checks). An option's score is the time of its first conflict
    (a gap under the margin, or a pose not seen free), or above any such time for one with none; its tie the gap
    at that conflict, or its least gap. Of those that keep clear: the least change first - the method's way, slower
    (yielding: a mover crosses ahead), at half then a quarter of its speed (the last two); then standing still
    (the second) - before the one that keeps farthest (scored above any gap the local view can hold)."""
    options, samples = gaps.shape
    scores, ties, least = np.empty(options), np.empty(options), np.empty(options)
    conflicts = np.zeros(options, dtype=np.bool_)
    for k in range(options):
        lowest = gaps[k, 0]
        first = -1
        for j in range(samples):
            g = gaps[k, j]
            if g < lowest or (np.isnan(g) and not np.isnan(lowest)):  # ndarray.min's: a NaN is the least
                lowest = g
            if first < 0 and (g < margins[j] or j >= unseen[k]):
                first = j
        least[k] = lowest
        if first >= 0:
            conflicts[k] = True
            scores[k], ties[k] = times[first], gaps[k, first]
        else:
            scores[k], ties[k] = horizon_s + 1.0 + lowest, lowest
    rank = 0
    for k in (options - 2, options - 1, 1):
        if not conflicts[k]:
            scores[k] = horizon_s + 100.0 - rank
        rank += 1
    for k in range(1, options):
        if leaves[k]:
            scores[k] = -np.inf
    order = np.arange(options)
    for i in range(1, options):  # a stable insertion sort: np.lexsort((-ties, -scores))'s order (NaN last)
        k = order[i]
        key, tie = -scores[k], -ties[k]
        j = i - 1
        while j >= 0:
            other_key, other_tie = -scores[order[j]], -ties[order[j]]
            if key < other_key or (np.isnan(other_key) and not np.isnan(key)):
                before = True
            elif other_key < key or (np.isnan(key) and not np.isnan(other_key)):
                before = False
            else:  # the same key (or both NaN): by the tie
                before = tie < other_tie or (np.isnan(other_tie) and not np.isnan(tie))
            if not before:
                break
            order[j + 1] = order[j]
            j -= 1
        order[j + 1] = k
    return scores, ties, least, order


@dataclass(frozen=True)
class _Kernels:
    ways_out: Callable[..., tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]]


@lru_cache(maxsize=1)
def _kernels() -> _Kernels:
    """The loop above compiled by numba (cached on disk beside this module), on first use: not at import."""
    return _Kernels(compiled(_ways_out))


def load_kernels() -> None:
    """Compile the ways out's scoring, or load it compiled from the disk cache, now rather than at the first step."""
    _kernels().ways_out(np.zeros((3, 2)), np.zeros(2), np.ones(2), np.full(3, 2, dtype=np.int64),
                        np.zeros(3, dtype=np.bool_), 2.0)
