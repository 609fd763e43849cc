"""Obstacles that move, from the lidar: small clusters followed across scans with a velocity, and the
static map kept clean of where they were.

Per scan, after `ObstacleMap.segment`:

1. **Clusters.** Every group of hits no wider than `max_extent_m` (a pedestrian, a cylinder; walls and
   large boxes are static by assumption) is a measurement: its centre is the centre of the circle fitted
   to it (Kasa), or its bounding box's where the fit is no circle of a plausible radius.
2. **Tracks.** Each track is a constant-velocity Kalman filter (state x, y, vx, vy; white-acceleration
   process noise; the two axes are independent and share one 2x2 covariance, so it is written out in
   scalars). Measurements join the track whose predicted centre is nearest, within the gate;
   the others start tracks. A track unseen for `forget_s` is dropped; a moving one that the scan could not
   have seen (predicted out of the field of view, out of range, or behind what the ray towards it hit) is
   carried on by its velocity for up to `hidden_forget_s` (a mover that passed behind the robot, where a
   270-degree lidar is blind, comes on from there). A group cut by the edge of the field of view keeps
   its track going, but is no measurement of its centre (the fit of a sliver is off towards the part in
   view, and would bend the velocity as the mover leaves the view): the prediction stands. So does a
   group whose fit is no circle of about the radius of a track fitted as a circle (a mover seen as one
   group with a neighbour, or a sliver fitted by its box, is off by up to its radius), for up to `refit_s`.
   A mover that touches something (a wall, another mover) is one group with it: too wide to be followed,
   or a fit that is no circle of its radius. Its track is then measured from that group's points near its
   predicted circle (`ring_m`), and, once anything moves, what is left of a group too wide to follow outside
   those circles is followed as groups are (the neighbour, seen first as part of one group, gets its own track).
3. **Moving or static.** The centres measured over the last `window_s` are fitted by a straight line in
   time (least squares). A track is classed moving when that window holds at least `confirm_hits`
   measurements, the line's speed is above `moving_speed_m_s`, it carries the centre more than
   `moving_displacement_m` over the window, and the centres keep to it (residual RMS under
   `consistency_m`): a static obstacle's fitted centre jumps about as its visible part changes, a mover's
   drifts steadily. Where the whole window fails those tests, its latest `recent_s` (again at least
   `confirm_hits` measurements) may pass them: a track whose first centres were something else's (a mover
   seen first as one group with a neighbour) is classed once its recent centres keep to a line, not only
   when the window has forgotten the old ones. And its points must stand where a scan `evidence_lag_s`
   or `evidence_long_lag_s` earlier saw free space (at least `free_share` of them, at least once in the window:
   that scan's ray towards a point went `clear_margin_m` beyond it; over the short lag alone a mover coming
   straight at the sensor slower than `clear_margin_m / evidence_lag_s` never does). No earlier ray passes
   through a static surface, so the static obstacles whose fitted centres drift with the view (neighbours seen
   as one group, a box's corner) are not taken for movers. It stays moving until that speed has been under half
   the threshold for `forget_s`.
4. **The static map.** A group that joined a moving track is not added to the static map (it is the
   mover's surface now, given to planners apart; a group too wide to be one mover is added whole, the parts
   of it that are a mover's given apart too), nor, once anything has been seen to move, a group
   most of which (`fresh_share`, `fresh_points` at least) stands where the scan `evidence_lag_s` earlier saw
   free space
   (a mover not yet classed). Samples a mover left in the static map (before it was
   classed moving, or out of the tracker's range) are cleared by free space: a static sample that a ray
   of this scan passed well beyond (the ray's hit is `clear_margin_m` farther than the sample, along the
   ray nearest the sample's bearing, within RAY_LATERAL_M of it) is removed. The map forgets only once
   something has been seen to move: until then free space behind a sample is a grazing ray's artefact,
   and a static world's map is exactly what it was without tracking.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import lru_cache
from typing import NamedTuple

import numpy as np

from planners.compiled import compiled
from testbed.sensing.estimation import ObstacleMap, run_starts
from testbed.sim.simulation import LidarScan


@dataclass(frozen=True)
class TrackerParams:
    max_extent_m: float = 1.4  # a group wider than this (its bounding box's diagonal) is static
    range_m: float = 15.0  # groups farther than this from the sensor are not followed
    gate_m: float = 0.6  # a measurement joins a track whose predicted centre is this near
    confirm_hits: int = 5  # measurements in the window before it can be classed moving
    window_s: float = 1.0
    moving_speed_m_s: float = 0.4
    moving_displacement_m: float = 0.25
    consistency_m: float = 0.06
    evidence_lag_s: float = 0.3
    # ... and this long before, for the classing only (0: none): over 0.3 s a mover coming at the sensor slower than
    # clear_margin_m / evidence_lag_s (0.67 m/s) never stands far enough inside the space seen free (README).
    evidence_long_lag_s: float = 1.0
    # ... where every ray passing this near a point at its distance went beyond it too: a point seen a second later
    # from another side is off across that scan's rays by its range noise, and a pole's edge seen then is a ray or
    # two beside it (barn:294).
    evidence_long_width_m: float = 0.1
    free_share: float = 0.3  # a track's points this much where free space was: evidence that it moves
    fresh_share: float = 0.6  # a cluster's points this much where free space was: withheld from the static map
    fresh_points: int = 5  # (a cluster of at least this many points; a static world's reach 0.36 at most)
    forget_s: float = 0.5  # unseen this long: the track is dropped
    hidden_forget_s: float = 2.0  # ... unless it moves and the scan could not have seen it: dropped this late
    recent_s: float = 0.5  # the latest part of the window, tried on its own where the whole window fails
    measurement_std_m: float = 0.05
    acceleration_std_m_s2: float = 2.0  # the constant-velocity model's white acceleration
    clear_margin_m: float = 0.2  # a ray clears a static sample it passed at least this far beyond
    radius_change_m: float = 0.15  # a circle's track takes no centre whose fit is no circle of its radius, this near
    refit_s: float = 0.3  # ... for this long: then it takes what it is given again (a box, a changed view)
    ring_m: float = 0.05  # a circle's track is measured from the points this near its circle in a group too wide
    ring_points: int = 5  # ... at least this many, fitted by a circle of its radius


@dataclass
class Track:
    """One cluster followed across scans: a constant-velocity Kalman filter on its centre."""

    ident: int
    state: list[float]  # x, y, vx, vy
    covariance: tuple[float, float, float]  # per axis: var(position), cov(position, velocity), var(velocity)
    radius_m: float
    first_time_s: float
    last_time_s: float
    hits: int = 1
    moving: bool = False
    slow_since_s: float = math.nan
    points: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))  # its latest group, world frame
    history: list[tuple[float, float, float]] = field(default_factory=list)  # (time, x, y) measured centres
    free_seen_s: float = -math.inf  # when its points last stood where an earlier scan saw free space
    circle: bool = False  # its radius is a circle's fit (not a box's half diagonal)
    measured_s: float = -math.inf  # when its centre was last measured

    @property
    def position(self) -> np.ndarray:
        return np.array(self.state[:2])

    @property
    def velocity(self) -> np.ndarray:
        return np.array(self.state[2:])


def _cluster_fits(points: np.ndarray, starts: np.ndarray, stops: np.ndarray, max_radius_m: float) -> np.ndarray:
    """Per cluster (rows starts[k]..stops[k] of `points`): extent, centre x, centre y, radius, circle, as rows. The
    extent is its bounding box's diagonal; the centre and radius the Kasa circle's by its 3x3 normal equations
    (about the mean: x, y sum to 0), circle 1, or the box's centre and half diagonal, circle 0, where that is no
    circle of radius 0.03..max_radius_m."""
    out = np.empty((len(starts), 5))
    for k in range(len(starts)):
        start, stop = starts[k], stops[k]
        n = stop - start
        lo_x, lo_y, hi_x, hi_y = np.inf, np.inf, -np.inf, -np.inf
        mx, my = 0.0, 0.0
        for i in range(start, stop):
            x, y = points[i, 0], points[i, 1]
            lo_x, lo_y, hi_x, hi_y = min(lo_x, x), min(lo_y, y), max(hi_x, x), max(hi_y, y)
            mx += x
            my += y
        mx, my = mx / n, my / n
        extent = np.sqrt((hi_x - lo_x) ** 2 + (hi_y - lo_y) ** 2)
        out[k, 0] = extent
        out[k, 1], out[k, 2], out[k, 3] = (lo_x + hi_x) / 2, (lo_y + hi_y) / 2, max(extent / 2, 0.03)
        out[k, 4] = 0.0
        if n >= 3:
            sxx = sxy = syy = sxz = syz = sz = 0.0
            for i in range(start, stop):
                x, y = points[i, 0] - mx, points[i, 1] - my
                z = x * x + y * y
                sxx += x * x
                sxy += x * y
                syy += y * y
                sxz += x * z
                syz += y * z
                sz += z
            # [[sxx, sxy, 0], [sxy, syy, 0], [0, 0, n]] (a, b, c) = (sxz, syz, sz): the x, y sums vanish about the mean
            det = sxx * syy - sxy * sxy
            if abs(det) > 1e-12:
                a = (sxz * syy - syz * sxy) / det
                b = (syz * sxx - sxz * sxy) / det
                c = sz / n
                cx, cy = a / 2, b / 2
                radius_sq = c + cx * cx + cy * cy
                if 0.03**2 < radius_sq <= max_radius_m**2:
                    out[k, 1], out[k, 2], out[k, 3] = mx + cx, my + cy, np.sqrt(radius_sq)
                    out[k, 4] = 1.0
    return out


def _chosen(points: np.ndarray, starts: np.ndarray, fits: np.ndarray, x: float, y: float, range_sq: float,
            max_extent_m: float) -> np.ndarray:
    """The clusters followed: those whose first point is within the range of (x, y) (dx * dx + dy * dy against
    range_sq) and whose extent (`_cluster_fits`' first column) is at most max_extent_m, in order."""
    out = np.empty(len(starts), dtype=np.int64)
    n = 0
    for k in range(len(starts)):
        dx, dy = points[starts[k], 0] - x, points[starts[k], 1] - y
        if dx * dx + dy * dy <= range_sq and fits[k, 0] <= max_extent_m:
            out[n] = k
            n += 1
    return out[:n].copy()


def _associate(measured: np.ndarray, expected: np.ndarray, gate_m: float,
               ahead: np.ndarray | None = None) -> np.ndarray:
    """Per measurement, the track it joins (-1: none): the nearest pairs first (ties in row order), each
    measurement and each track taken once, none farther apart than `gate_m`. `ahead`, where given: `expected`
    holds the tracks' states (x, y, vx, vy), their centres predicted `ahead` (x + vx * dt, y + vy * dt)."""
    count_m, count_t = len(measured), len(expected)
    centres = np.empty((count_t, 2))
    for j in range(count_t):
        if ahead is None:
            centres[j, 0], centres[j, 1] = expected[j, 0], expected[j, 1]
        else:
            centres[j, 0] = expected[j, 0] + expected[j, 2] * ahead[j]
            centres[j, 1] = expected[j, 1] + expected[j, 3] * ahead[j]
    distance = np.empty(count_m * count_t)
    for k in range(count_m):
        for j in range(count_t):
            dx, dy = measured[k, 0] - centres[j, 0], measured[k, 1] - centres[j, 1]
            distance[k * count_t + j] = np.sqrt(dx * dx + dy * dy)
    within = np.flatnonzero(distance <= gate_m)
    order = within[np.argsort(distance[within], kind="mergesort")]  # stable: the flat order among ties
    assigned = np.full(count_m, -1, dtype=np.int64)
    taken = np.zeros(count_t, dtype=np.bool_)
    for flat in order:
        k, j = flat // count_t, flat % count_t
        if assigned[k] < 0 and not taken[j]:
            assigned[k] = j
            taken[j] = True
    return assigned


class _Shares(NamedTuple):
    """Per cluster, the share of its points where an earlier scan saw free space: `fresh` the scan `evidence_lag_s`
    before's (what is withheld from the static map), `evidence` the greater of that and the scan `evidence_long_lag_s`
    before's (a track's classing)."""

    fresh: np.ndarray
    evidence: np.ndarray


Earlier = tuple[LidarScan | None, LidarScan | None]  # the scans evidence_lag_s and evidence_long_lag_s before


class _Kernels(NamedTuple):
    cluster_fits: Callable[..., np.ndarray]
    associate: Callable[..., np.ndarray]
    ray_beyond: Callable[..., tuple[np.ndarray, np.ndarray]]
    line_tests: Callable[..., tuple[int, int]]
    chosen: Callable[..., np.ndarray]
    ring_points: Callable[..., tuple[np.ndarray, np.ndarray, np.ndarray]]


@lru_cache(maxsize=1)
def _kernels() -> _Kernels:
    """The loops of this module compiled by numba (cached on disk beside it), on first use: not at import."""
    return _Kernels(compiled(_cluster_fits), compiled(_associate), compiled(_ray_beyond_loop), compiled(_line_tests),
                    compiled(_chosen), compiled(_ring_points))


def cluster_centre(points: np.ndarray, max_radius_m: float) -> tuple[np.ndarray, float]:
    """Centre and radius of a cluster (see `_cluster_fits`)."""
    _, cx, cy, radius, _ = _kernels().cluster_fits(points, np.zeros(1, dtype=np.int64),
                                                   np.full(1, len(points), dtype=np.int64), max_radius_m)[0]
    return np.array([cx, cy]), float(radius)


def load_kernels() -> None:
    """Compile the loops, or load them compiled from the disk cache, now rather than at the first scan."""
    cluster_centre(np.array([[0.0, 0.0], [0.1, 0.0], [0.0, 0.1]]), 1.0)
    _kernels().associate(np.zeros((1, 2)), np.zeros((1, 4)), 0.5, np.zeros(1))
    _kernels().ray_beyond(np.zeros((1, 2)), np.zeros(1, dtype=np.int64), np.ones(1, dtype=np.int64), 0.0, 0.0, 0.0,
                          np.linspace(0.0, 6.0, 4), 2.0, np.ones(4), 0.02, 0.2, 0.0)
    _kernels().chosen(np.zeros((1, 2)), np.zeros(1, dtype=np.int64), np.zeros((1, 4)), 0.0, 0.0, 1.0, 1.0)
    _kernels().line_tests(np.zeros((1, 3)), 0.0, 8, 0.4, 0.4, 0.06, LINE_TEST_MARGIN)
    _kernels().ring_points(np.zeros((1, 2)), np.zeros(1, dtype=np.int64), np.ones(1, dtype=np.int64),
                           np.ones(1, dtype=np.bool_), np.ones((1, 3)), 0.1)


class MoverTracker:
    """Tracks of the small clusters in the scans, each classed moving or static (module docstring)."""

    def __init__(self, params: TrackerParams = TrackerParams()) -> None:
        self.params = params
        self.tracks: list[Track] = []
        self._next_ident = 0
        self.confirmations: list[tuple[int, float, float]] = []  # (ident, first seen, classed moving) per mover
        self.joined: dict[int, Track] = {}  # group index -> the track it joined or started, at the last scan
        # The tracks measured from part of a group too wide to be one mover, at the last scan, each with whether
        # that part (its `points`) is a mover's (given to planners apart, as a withheld group is).
        self.parts: list[tuple[Track, bool]] = []
        self._scans: list[tuple[float, LidarScan]] = []  # the recent scans, for the free-space evidence

    @property
    def movers(self) -> list[Track]:
        return [t for t in self.tracks if t.moving]

    def _predict(self, track: Track, dt: float) -> tuple[list[float], tuple[float, float, float]]:
        x, y, vx, vy = track.state
        a, b, c = track.covariance
        q = self.params.acceleration_std_m_s2 ** 2
        covariance = (a + 2 * dt * b + dt * dt * c + q * dt**4 / 4, b + dt * c + q * dt**3 / 2, c + q * dt * dt)
        return [x + vx * dt, y + vy * dt, vx, vy], covariance

    def update(self, groups: list[np.ndarray], scan: LidarScan, time_s: float,
               runs: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None) -> list[bool]:
        """Follow this scan's groups; for each, whether it is withheld from the static map: it joined a moving
        track, or most of it stands where the scan `evidence_lag_s` earlier saw free space (a mover not yet
        classed: its points are given to planners apart, never smeared into the map). `runs`, where given: the
        groups laid end to end (`ObstacleMap.segment_runs`)."""
        p = self.params
        self._scans = [(t, s) for t, s in self._scans
                       if t >= time_s - max(p.evidence_lag_s, p.evidence_long_lag_s) - 1e-9]
        earlier = (self._scan_before(time_s, p.evidence_lag_s), self._scan_before(time_s, p.evidence_long_lag_s))
        self._scans.append((time_s, scan))
        if runs is None:
            sizes = np.array([len(g) for g in groups], dtype=np.int64)
            stacked = np.concatenate(groups) if groups else np.zeros((0, 2))
            starts = run_starts(sizes) if groups else np.zeros(0, dtype=np.int64)
            runs = stacked, starts, starts + sizes
        stacked, starts, stops = runs
        # Each track's prediction to this scan: its centre for the association, all of it only for the tracks
        # a measurement joins (each at most one, so none has changed before its own is taken).
        ahead = [time_s - t.last_time_s for t in self.tracks]
        fits, chosen, assigned, shares = self._associated(runs, scan, list(range(len(self.tracks))), ahead, earlier)
        candidates = [(i, (cx, cy), radius, circle > 0.5)
                      for i, (cx, cy, radius, circle) in zip(chosen.tolist(), fits[chosen, 1:5].tolist())]
        withheld = [False] * len(groups)
        self.joined = {}  # group index -> the track it joined or started, this scan
        self.parts = []
        cut = _cut_by_the_view(groups, scan)
        seen_motion = bool(self.confirmations)  # before anything has been seen to move, nothing is withheld
        rejected: list[tuple[Track, int]] = []  # the tracks whose group's fit was not taken, with the group
        for k, (i, centre, radius, circle) in enumerate(candidates):
            withheld[i] = self._fresh(groups[i], shares.fresh[k], seen_motion)
            if k in assigned:
                track = self.tracks[assigned[k]]
                dt = ahead[assigned[k]]
                if i in cut:  # seen, its centre not measured: the prediction stands
                    track.state, track.covariance = self._predict(track, dt)
                elif not self._observe(track, dt, centre, radius, circle, shares.evidence[k], time_s):
                    rejected.append((track, i))  # ... unless its circle is found in the group
                track.last_time_s = time_s
                track.points = groups[i]
                withheld[i] = withheld[i] or track.moving
                self.joined[i] = track
            else:
                self.joined[i] = self._start(centre, radius, circle, groups[i], time_s)
        if p.ring_points and (rejected or len(self.tracks) > len(self.joined)):
            self._measure_rings(runs, fits, ahead, rejected, earlier, scan, time_s)
        kept, view = [], None
        for t in self.tracks:
            if time_s - t.last_time_s <= p.forget_s:
                kept.append(t)
            elif t.moving and time_s - t.last_time_s <= p.hidden_forget_s:
                view = _View.of(scan) if view is None else view
                if _hidden(t, time_s, view):
                    kept.append(t)
        self.tracks = kept
        return withheld

    def _takes(self, track: Track, radius: float, circle: bool, time_s: float) -> bool:
        """Whether a measurement is taken for the track's centre: a circle's track (of `confirm_hits` at least:
        the first fits, of a sliver, are off) takes a circle of about its radius, anything else only once it has
        had no centre for `refit_s` (a group seen as one with a neighbour, or a sliver fitted by its box, is off
        by up to the radius)."""
        p = self.params
        return (not track.circle or track.hits < p.confirm_hits
                or (circle and abs(radius - track.radius_m) <= p.radius_change_m)
                or time_s - track.measured_s >= p.refit_s - 1e-9)

    def _start(self, centre: tuple[float, float], radius: float, circle: bool, points: np.ndarray,
               time_s: float) -> Track:
        """A new track on a measurement, its velocity unknown (2 m/s either way)."""
        track = Track(self._next_ident, [*centre, 0.0, 0.0], (self.params.measurement_std_m ** 2, 0.0, 4.0), radius,
                      time_s, time_s, points=points, history=[(time_s, *centre)], circle=circle, measured_s=time_s)
        self._next_ident += 1
        self.tracks.append(track)
        return track

    def _observe(self, track: Track, dt: float, centre: tuple[float, float], radius: float, circle: bool,
                 share: float, time_s: float) -> bool:
        """The track predicted `dt` on and, where it `_takes` the measurement, updated by it; whether it did."""
        if not self._takes(track, radius, circle, time_s):
            track.state, track.covariance = self._predict(track, dt)
            return False
        self._measure(track, dt, centre, radius, circle, share, time_s)
        return True

    def _measure(self, track: Track, dt: float, centre: tuple[float, float], radius: float, circle: bool,
                 share: float, time_s: float) -> None:
        """The Kalman update of the track predicted `dt` on by a measured centre, and its classing."""
        p = self.params
        r = p.measurement_std_m ** 2
        (x, y, vx, vy), (a, b, c) = self._predict(track, dt)
        gain_p, gain_v = a / (a + r), b / (a + r)
        ex, ey = centre[0] - x, centre[1] - y
        track.state = [x + gain_p * ex, y + gain_p * ey, vx + gain_v * ex, vy + gain_v * ey]
        track.covariance = ((1 - gain_p) * a, (1 - gain_p) * b, c - gain_v * b)
        track.radius_m, track.circle, track.measured_s = radius, circle, time_s
        track.hits += 1
        track.history.append((time_s, *centre))
        if share >= p.free_share:
            track.free_seen_s = time_s
        self._classify(track, time_s)

    def _measure_rings(self, runs: tuple[np.ndarray, np.ndarray, np.ndarray], fits: np.ndarray, ahead: list[float],
                       rejected: list[tuple[Track, int]], earlier: Earlier, scan: LidarScan,
                       time_s: float) -> None:
        """The circles' tracks measured where they touch something (a wall, a neighbour): those no group joined
        from the points of the groups too wide to follow, and those whose group's fit was not taken (`rejected`:
        each with its group, predicted to this scan already) from that group's; the points within `ring_m` of
        the track's predicted circle, if at least `ring_points` and fitted by a circle of its radius within the
        gate of the prediction. What is left of the groups too wide to follow once these tracks are taken out
        of them is followed as the groups are; a group not taken stays whole, its track's as it joined it."""
        p = self.params
        stacked, starts, stops = runs
        joined = {id(t) for t in self.joined.values()}
        wide = fits[:, 0] > p.max_extent_m
        asks: list[tuple[Track, float, np.ndarray]] = []  # a track, how far to predict it, where to look
        if wide.any():
            asks += [(t, ahead[j], wide) for j, t in enumerate(self.tracks[:len(ahead)])
                     if id(t) not in joined and t.circle and t.hits >= 3]
        for track, i in rejected:
            own = np.zeros(len(starts), dtype=np.bool_)
            own[i] = True
            asks.append((track, 0.0, own))
        looked = np.zeros(len(starts), dtype=np.bool_)
        kernels = _kernels()
        for flags in {id(f): f for _, _, f in asks}.values():  # the asks that look in the same groups at once
            tracks = [(t, dt) for t, dt, f in asks if f is flags]
            predicted = np.array([[t.state[0] + t.state[2] * dt, t.state[1] + t.state[3] * dt, t.radius_m]
                                  for t, dt in tracks])
            points, ring_starts, ring_stops = kernels.ring_points(stacked, starts, stops, flags, predicted, p.ring_m)
            enough = np.flatnonzero(ring_stops - ring_starts >= p.ring_points)
            if not len(enough):
                continue
            ring_fits = kernels.cluster_fits(points, ring_starts[enough], ring_stops[enough], p.max_extent_m)
            shares = self._free_shares(points, ring_starts[enough], ring_stops[enough], earlier)
            for m, n in enumerate(enough.tolist()):
                track, dt = tracks[n]
                _, cx, cy, radius, circle = ring_fits[m].tolist()
                if circle < 0.5 or abs(radius - track.radius_m) > p.radius_change_m or math.hypot(
                        cx - predicted[n, 0], cy - predicted[n, 1]) > p.gate_m:
                    continue
                self._measure(track, dt, (cx, cy), radius, True, float(shares.evidence[m]), time_s)
                if flags is not wide:  # its own group: given as it was joined (whole, at this track's velocity)
                    continue
                track.last_time_s = time_s
                track.points = points[ring_starts[n]:ring_stops[n]]
                self.parts.append((track, track.moving or self._fresh(track.points, float(shares.fresh[m]),
                                                                      bool(self.confirmations))))
                looked |= flags
        if any(t.moving for t, _ in self.parts):  # (where nothing moves, no group is taken apart)
            self._follow_leftovers(runs, np.flatnonzero(looked), [t for t, _ in self.parts], ahead, earlier, scan,
                                   time_s)

    def _fresh(self, points: np.ndarray, share: float, seen_motion: bool) -> bool:
        """Whether a group is withheld from the static map though on no moving track (`update`): once anything
        has been seen to move, most of it stands where free space was."""
        p = self.params
        return seen_motion and len(points) >= p.fresh_points and share >= p.fresh_share

    def _follow_leftovers(self, runs: tuple[np.ndarray, np.ndarray, np.ndarray], wide: np.ndarray,
                          measured: list[Track], ahead: list[float], earlier: Earlier, scan: LidarScan,
                          time_s: float) -> None:
        """The runs of a wide group's points outside the circles of the tracks measured from it (`measured`: a
        neighbour seen as one group with a mover), each at least `fresh_points` long and no wider than a mover:
        measurements of the tracks no other joined, or new tracks, as `update`'s groups are."""
        p = self.params
        stacked, starts, stops = runs
        circles = np.array([[t.state[0], t.state[1], t.radius_m + p.ring_m] for t in measured])
        pieces = []
        for g in wide.tolist():
            points = stacked[starts[g]:stops[g]]
            dx = points[:, 0, None] - circles[None, :, 0]
            dy = points[:, 1, None] - circles[None, :, 1]
            outside = ~(dx * dx + dy * dy <= circles[None, :, 2] ** 2).any(axis=1)
            if outside.all():
                continue
            edges = np.flatnonzero(np.diff(np.concatenate(([0], outside.astype(np.int8), [0]))))
            pieces += [points[a:b] for a, b in zip(edges[0::2].tolist(), edges[1::2].tolist())
                       if b - a >= p.fresh_points]
        if not pieces:
            return
        sizes = np.array([len(piece) for piece in pieces], dtype=np.int64)
        points, piece_starts = np.concatenate(pieces), run_starts(sizes)
        piece_stops = piece_starts + sizes
        taken = {id(t) for t in self.joined.values()} | {id(t) for t, _ in self.parts}
        rows = [j for j in range(len(ahead)) if id(self.tracks[j]) not in taken]
        fits, chosen, assigned, shares = self._associated((points, piece_starts, piece_stops), scan, rows, ahead,
                                                          earlier)
        for k, n in enumerate(chosen.tolist()):
            _, cx, cy, radius, circle = fits[n].tolist()
            piece = points[piece_starts[n]:piece_stops[n]]
            if k in assigned:
                track = self.tracks[assigned[k]]
                self._observe(track, ahead[assigned[k]], (cx, cy), radius, circle > 0.5, float(shares.evidence[k]),
                              time_s)
                track.last_time_s = time_s
                track.points = piece
            else:
                track = self._start((cx, cy), radius, circle > 0.5, piece, time_s)
            self.parts.append((track, track.moving or self._fresh(piece, float(shares.fresh[k]),
                                                                  bool(self.confirmations))))

    def _associated(self, runs: tuple[np.ndarray, np.ndarray, np.ndarray], scan: LidarScan, rows: list[int],
                    ahead: list[float], earlier: Earlier) -> tuple[np.ndarray, np.ndarray, dict[int, int], _Shares]:
        """The groups (rows starts[k]..stops[k] of the points) fitted (`_cluster_fits`), those to follow chosen,
        each joined to the nearest of the tracks `rows` predicted `ahead` (per track) within the gate: (fits,
        chosen, {chosen's index: track index}, the chosen's free shares)."""
        p, kernels = self.params, _kernels()
        points, starts, stops = runs
        fits = kernels.cluster_fits(points, starts, stops, p.max_extent_m)
        chosen = kernels.chosen(points, starts, fits, scan.origin.x, scan.origin.y, p.range_m ** 2, p.max_extent_m)
        assigned: dict[int, int] = {}
        if len(chosen) and rows:
            states = np.array([self.tracks[j].state for j in rows])  # each predicted: x + vx * dt, y + vy * dt
            joins = kernels.associate(fits[chosen, 1:3], states, p.gate_m, np.array([ahead[j] for j in rows]))
            assigned = {k: rows[j] for k, j in enumerate(joins.tolist()) if j >= 0}
        return fits, chosen, assigned, self._free_shares(points, starts[chosen], stops[chosen], earlier)

    def _free_shares(self, points: np.ndarray, starts: np.ndarray, stops: np.ndarray, earlier: Earlier) -> _Shares:
        """Per cluster (rows starts[k]..stops[k] of `points`), the shares of its points where the `earlier` scans saw
        free space (0 where there is no such scan)."""
        shares = []
        for before, half_width_m in zip(earlier, (0.0, self.params.evidence_long_width_m)):
            if before is None or not len(starts):
                shares.append(np.zeros(len(starts)))
            else:
                _, counts = _ray_beyond_runs(points, starts, stops, before, self.params.clear_margin_m, half_width_m)
                shares.append(counts / (stops - starts))
        return _Shares(shares[0], np.maximum(shares[0], shares[1]))

    def _scan_before(self, time_s: float, lag_s: float) -> LidarScan | None:
        """The kept scan made `lag_s` before `time_s` (None where there is none, or for no lag)."""
        if lag_s <= 0:
            return None
        for t, scan in self._scans:
            if t >= time_s - lag_s - 1e-9:
                return scan if t <= time_s - lag_s + 1e-9 else None
        return None

    @staticmethod
    def _window_speed(history: list[tuple[float, float, float]]) -> tuple[float, float, float]:
        """(speed, displacement over the history, residual RMS) of the straight line through its centres."""
        h = np.array(history)
        n = len(h)
        if n < 3:
            return 0.0, 0.0, math.inf
        # Means as np.mean takes them (the sum's reduction, over the count), without its wrapper's cost.
        add = np.add.reduce
        t = h[:, 0] - add(h[:, 0]) / n
        span = float(t @ t)
        if span <= 0:
            return 0.0, 0.0, math.inf
        centred = h[:, 1:] - add(h[:, 1:], axis=0) / n
        slope = (t @ centred) / span
        residual = centred - t[:, None] * slope[None]
        speed = math.sqrt(float(slope.dot(slope)))  # as np.linalg.norm takes it
        return speed, speed * float(t[-1] - t[0]), math.sqrt(float(add(add(residual * residual, axis=1))) / n)

    def _moves_along_a_line(self, history: list[tuple[float, float, float]]) -> bool:
        p = self.params
        if len(history) < p.confirm_hits:
            return False
        speed, displaced, residual = self._window_speed(history)
        return speed > p.moving_speed_m_s and displaced > p.moving_displacement_m and residual < p.consistency_m

    def _classify(self, track: Track, time_s: float) -> None:
        p = self.params
        while track.history and track.history[0][0] < time_s - p.window_s - 1e-9:
            track.history.pop(0)
        if not track.moving:
            if len(track.history) < p.confirm_hits or time_s - track.free_seen_s > p.window_s:
                return
            # The window's and its recent part's line tests, compiled; numpy's floats decide where either is
            # within LINE_TEST_MARGIN of a threshold (the only place the two sums' last bits could matter).
            recent_since_s = time_s - p.recent_s - 1e-9
            whole, recent = _kernels().line_tests(np.array(track.history), recent_since_s, p.confirm_hits,
                                                  p.moving_speed_m_s, p.moving_displacement_m, p.consistency_m,
                                                  LINE_TEST_MARGIN)
            if _decided(whole, lambda: self._moves_along_a_line(track.history)) or _decided(
                    recent, lambda: self._moves_along_a_line([h for h in track.history if h[0] >= recent_since_s])):
                track.moving, track.slow_since_s = True, math.nan
                self.confirmations.append((track.ident, track.first_time_s, time_s))
        elif math.sqrt(track.state[2] * track.state[2] + track.state[3] * track.state[3]) < p.moving_speed_m_s / 2:
            if math.isnan(track.slow_since_s):
                track.slow_since_s = time_s
            elif time_s - track.slow_since_s >= p.forget_s:
                track.moving = False
        else:
            track.slow_since_s = math.nan


LINE_TEST_MARGIN = 1e-9  # a line test's figure this near its threshold is left to numpy's (errors are ~1e-14)
FAILS, PASSES, UNDECIDED = 0, 1, 2


def _decided(verdict: int, exact: Callable[[], bool]) -> bool:
    return verdict == PASSES or (verdict == UNDECIDED and exact())


def _line_tests(history: np.ndarray, recent_since_s: float, confirm_hits: int, speed_m_s: float,
                displacement_m: float, consistency_m: float, margin: float) -> tuple[int, int]:
    """`MoverTracker._moves_along_a_line` of the history's rows (time, x, y), and of those from `recent_since_s` on,
    its sums taken in order: each FAILS or PASSES where every figure it compares is farther than `margin` from
    its threshold (or one that fails is), else UNDECIDED."""
    verdicts = [FAILS, FAILS]
    for which in range(2):
        n, first, last = 0, -1, -1
        tm = xm = ym = 0.0
        for i in range(len(history)):
            if which == 0 or history[i, 0] >= recent_since_s:
                n += 1
                first = i if first < 0 else first
                last = i
                tm += history[i, 0]
                xm += history[i, 1]
                ym += history[i, 2]
        if n < confirm_hits or n < 3:
            continue
        tm, xm, ym = tm / n, xm / n, ym / n
        span = sx = sy = 0.0
        for i in range(first, last + 1):
            if which == 0 or history[i, 0] >= recent_since_s:
                t = history[i, 0] - tm
                span += t * t
                sx += t * (history[i, 1] - xm)
                sy += t * (history[i, 2] - ym)
        if span <= margin:
            verdicts[which] = UNDECIDED
            continue
        sx, sy = sx / span, sy / span
        squares = 0.0
        for i in range(first, last + 1):
            if which == 0 or history[i, 0] >= recent_since_s:
                t = history[i, 0] - tm
                rx, ry = history[i, 1] - xm - t * sx, history[i, 2] - ym - t * sy
                squares += rx * rx + ry * ry
        speed = np.sqrt(sx * sx + sy * sy)
        displaced = speed * ((history[last, 0] - tm) - (history[first, 0] - tm))
        residual = np.sqrt(squares / n)
        if (speed < speed_m_s - margin or displaced < displacement_m - margin
                or residual > consistency_m + margin):
            continue  # FAILS
        if (speed > speed_m_s + margin and displaced > displacement_m + margin
                and residual < consistency_m - margin):
            verdicts[which] = PASSES
        else:
            verdicts[which] = UNDECIDED
    return verdicts[0], verdicts[1]


def _ring_points(points: np.ndarray, starts: np.ndarray, stops: np.ndarray, groups: np.ndarray,
                 circles: np.ndarray, ring_m: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per circle (rows x, y, radius), the points of the flagged groups (rows starts[k]..stops[k] of `points`)
    within ring_m of it, in order: laid end to end, with the row each circle's begin and end at."""
    near = np.zeros((len(circles), len(points)), dtype=np.bool_)
    count = np.zeros(len(circles), dtype=np.int64)
    for c in range(len(circles)):
        x, y, radius = circles[c, 0], circles[c, 1], circles[c, 2]
        for k in range(len(starts)):
            if groups[k]:
                for i in range(starts[k], stops[k]):
                    dx, dy = points[i, 0] - x, points[i, 1] - y
                    if abs(math.sqrt(dx * dx + dy * dy) - radius) <= ring_m:
                        near[c, i] = True
                        count[c] += 1
    ring_stops = np.cumsum(count)
    ring_starts = ring_stops - count
    out = np.empty((int(count.sum()), 2))
    n = 0
    for c in range(len(circles)):
        for i in range(len(points)):
            if near[c, i]:
                out[n, 0], out[n, 1] = points[i, 0], points[i, 1]
                n += 1
    return out, ring_starts, ring_stops


def _cut_by_the_view(groups: list[np.ndarray], scan: LidarScan) -> set[int]:
    """The groups (in scan order) that run to the edge of a field of view narrower than a full circle: only
    part of what they are seen of, their fitted centres are off towards the part in view."""
    ranges = scan.ranges_m
    if not groups or scan.full_circle:
        return set()
    return ({0} if math.isfinite(ranges[0]) else set()) | ({len(groups) - 1} if math.isfinite(ranges[-1]) else set())


class _View(NamedTuple):
    """What `_hidden` asks of a scan, taken once a scan."""

    x: float
    y: float
    yaw: float
    first_rad: float
    spacing_rad: float
    rays: int
    full_circle: bool
    max_range_m: float
    reach_m: np.ndarray

    @classmethod
    def of(cls, scan: LidarScan) -> _View:
        angles = scan.angles_rad
        spacing = float(angles[1] - angles[0]) if len(angles) > 1 else 2 * math.pi
        return cls(scan.origin.x, scan.origin.y, scan.origin.yaw, float(angles[0]) if len(angles) else 0.0, spacing,
                   len(angles), scan.full_circle, scan.max_range_m, scan.reach_m)


def _hidden(track: Track, time_s: float, view: _View) -> bool:
    """Could the scan not have seen the track where its velocity has taken it: out of range, out of the
    field of view, or behind what the ray nearest its bearing hit?"""
    dt = time_s - track.last_time_s
    dx = track.state[0] + track.state[2] * dt - view.x
    dy = track.state[1] + track.state[3] * dt - view.y
    near_side = math.sqrt(dx * dx + dy * dy) - track.radius_m
    if near_side >= view.max_range_m:
        return True
    ray = round(((math.atan2(dy, dx) - view.yaw - view.first_rad) % (2 * math.pi)) / view.spacing_rad)
    if ray >= view.rays:
        if not view.full_circle:
            return True  # behind the sensor, where no ray goes
        ray = 0  # a full circle: just short of the first ray is the first ray
    return bool(view.reach_m[ray] < near_side)


RAY_LATERAL_M = 0.02  # a ray passing farther from a sample than this tells nothing of it (a thin pole between rays)


def _ray_beyond(points: np.ndarray, scan: LidarScan, margin_m: float, half_width_m: float = 0.0) -> np.ndarray:
    """For each point, whether `scan` saw free space there: the ray nearest its bearing passed within
    RAY_LATERAL_M of it, and that ray and its two neighbours all went on at least margin_m beyond it
    (one ray is not enough: in clutter a ray slips past the edge of an obstacle next to the one it grazes);
    with `half_width_m`, every ray passing within that of it at its distance (at least the two neighbours)."""
    beyond, _ = _ray_beyond_runs(points, np.zeros(1, dtype=np.int64), np.full(1, len(points), dtype=np.int64),
                                 scan, margin_m, half_width_m)
    return beyond


def _ray_beyond_runs(points: np.ndarray, starts: np.ndarray, stops: np.ndarray, scan: LidarScan,
                     margin_m: float, half_width_m: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """`_ray_beyond` of the rows starts[k]..stops[k] of `points` (the others: false), and how many are, per run."""
    angles = scan.angles_rad
    spacing = float(angles[1] - angles[0]) if len(angles) > 1 else 1.0
    return _kernels().ray_beyond(np.ascontiguousarray(points, dtype=float), starts, stops, scan.origin.x,
                                 scan.origin.y, scan.origin.yaw, angles, spacing, scan.reach_m, RAY_LATERAL_M, margin_m,
                                 half_width_m)


def _ray_beyond_loop(points: np.ndarray, starts: np.ndarray, stops: np.ndarray, ox: float, oy: float, yaw: float,
                     angles: np.ndarray, spacing: float, reach: np.ndarray, lateral_m: float,
                     margin_m: float, half_width_m: float) -> tuple[np.ndarray, np.ndarray]:
    """`_ray_beyond_runs`, point by point (compiled); `tests/test_tracking.py` holds it to the numpy expression."""
    count = len(angles)
    out = np.zeros(len(points), dtype=np.bool_)
    counts = np.zeros(len(starts), dtype=np.int64)
    turn = 2 * math.pi
    for k in range(len(starts)):
        for i in range(starts[k], stops[k]):
            dx, dy = points[i, 0] - ox, points[i, 1] - oy
            distance = math.sqrt(dx * dx + dy * dy)
            bearing = math.atan2(dy, dx) - yaw
            around = (bearing - angles[0]) % turn  # as np.mod: the sign of the divisor
            ray = int(np.rint(around / spacing))
            width = 1  # the rays either side that must pass beyond it too
            if half_width_m > 0.0 and distance > 0.0:
                width = max(1, int(math.ceil(half_width_m / (distance * spacing))))
            if ray < width or ray >= count - width:
                continue
            least = reach[ray]
            for j in range(ray - width, ray + width + 1):
                least = min(least, reach[j])
            if least >= distance + margin_m:  # (the lateral offset, a sine, only where it decides)
                out[i] = distance * abs(math.sin(bearing - angles[ray])) <= lateral_m
                counts[k] += out[i]
    return out, counts


def clear_seen_free(static: ObstacleMap, tracker: MoverTracker, scan: LidarScan) -> int:
    """Static samples this scan's rays passed well beyond, removed once anything has been seen to move; how many."""
    if not tracker.confirmations or not static.track_count:
        return 0
    points, starts = static.surface_runs()
    stops = np.concatenate((starts[1:], (len(points),)))
    cleared, counts = _ray_beyond_runs(points, starts, stops, scan, tracker.params.clear_margin_m)
    total = int(np.add.reduce(counts))
    if total:
        static.forget(cleared, counts)
    return total
