"""How an obstacle moves: the forms a world file's `motion:` may take, each a pure function of time.

The position at time t depends on t alone (no state, no integration), so runs are bit-reproducible and
any instant can be asked for in any order: the physics substep, the lidar's scan, the metrics, the video.
A mover translates; it keeps the yaw its obstacle was given. What a form's `position(t)` returns is where
the obstacle's `xy` is at t.

Forms, each declared once below and found by the key that names it:
- `keyframes: [[t, x, y], ...]`, `interpolation: linear | spline`, `repeat: loop | reverse | none`.
  `spline` is Gazebo's `PoseAnimation`: a cubic Hermite spline through all the keyframes with Catmull-Rom
  tangents 0.5 (P[i+1] - P[i-1]) (tension 0), the ends' tangents 0.5 (P[1] - P[0]) and 0.5 (P[n-1] - P[n-2]),
  or wrapped where the first and last points are the same (a closed spline); each segment's cubic is
  evaluated at the fraction of its time interval (gz-common's `PoseAnimation::InterpolatedKeyFrame` calls
  gz-math's `Spline::Interpolate(index, fraction)`, which evaluates the segment at the fraction itself).
  `loop` starts again from the first keyframe when the last one's time has passed (what Gazebo does).
- `velocity: [vx, vy]`, `bounce: true` (the default): a straight line at constant velocity, reflected
  off the bounds so that the obstacle's footprint stays inside them.
- `waypoints: [[x, y], ...]`, `speed_m_s`: along the polyline at constant speed, back and forth.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any, ClassVar, Protocol, Union

import numpy as np

from planners.geometry import Circle, Rectangle, Shape
from planners.registry import Registry
from testbed.scenario.checks import Checker, kind_of

# A faster mover is a slip of units. Not lower: DynaBARN's splines, played as Gazebo plays them (each segment's
# cubic at the fraction of its time), reach 77 m/s for an instant where two keyframes 0.17 s apart lie between
# far neighbours (their tangents are the neighbours' half difference); its straight-line speeds are 0.49-1.95 m/s.
MAX_MOVER_SPEED_M_S = 100.0
SPLINE_SAMPLES = 64  # per segment, for the speed and bounds checks of a spline


class Motion(Protocol):
    kind: ClassVar[str]

    def position(self, time_s: float) -> tuple[float, float]: ...

    def positions(self, times_s: np.ndarray) -> np.ndarray:
        """`position` at each of `times_s` (N,) as (N, 2), the same to the bit: the physics places movers
        from a second's worth of these at a time."""
        ...

    def velocity(self, time_s: float) -> tuple[float, float]: ...

    def path_points(self, horizon_s: float) -> np.ndarray:
        """Points (N, 2) the obstacle's xy passes through up to `horizon_s`, densely enough to check bounds."""
        ...

    def max_speed_m_s(self) -> float: ...

    def max_speed_between(self, t0_s: float, t1_s: float) -> float:
        """The top speed within [t0, t1] as `max_speed_m_s` takes it (a spline's sampled): the contact checks'
        bound on how far the obstacle can go in a control period."""
        ...

    def jumps_between(self, t0_s: float, t1_s: float) -> bool:
        """Whether the position is discontinuous in (t0, t1]: a looping path starting again."""
        ...

    def to_data(self) -> dict[str, Any]: ...


# --- keyframes ------------------------------------------------------------------------------------


def _hermite(f: float) -> tuple[float, float, float, float]:
    f2, f3 = f * f, f * f * f
    return 2 * f3 - 3 * f2 + 1, f3 - 2 * f2 + f, -2 * f3 + 3 * f2, f3 - f2


def _hermite_rate(f: float) -> tuple[float, float, float, float]:
    f2 = f * f
    return 6 * f2 - 6 * f, 3 * f2 - 4 * f + 1, -6 * f2 + 6 * f, 3 * f2 - 2 * f


@dataclass(frozen=True)
class Keyframes:
    kind: ClassVar[str] = "keyframes"
    times_s: tuple[float, ...]  # from 0, strictly rising; the last is the period
    points: tuple[tuple[float, float], ...]
    interpolation: str = "linear"
    repeat: str = "loop"
    tangents: tuple[tuple[float, float], ...] = field(init=False, repr=False, compare=False)

    INTERPOLATIONS: ClassVar[tuple[str, ...]] = ("linear", "spline")
    REPEATS: ClassVar[tuple[str, ...]] = ("loop", "reverse", "none")

    def __post_init__(self) -> None:
        p = np.asarray(self.points, dtype=float)
        n = len(p)
        closed = bool(np.all(p[0] == p[-1]))
        t = np.empty_like(p)
        t[1:-1] = 0.5 * (p[2:] - p[:-2])
        t[0] = 0.5 * (p[1] - p[-2]) if closed else 0.5 * (p[1] - p[0])
        t[-1] = t[0] if closed else 0.5 * (p[n - 1] - p[n - 2])
        object.__setattr__(self, "tangents", tuple((float(a), float(b)) for a, b in t))

    @property
    def period_s(self) -> float:
        return self.times_s[-1]

    def _clock(self, time_s: float) -> tuple[float, float]:
        """(time within the keyframes, direction of play: 1 forward, -1 backward, 0 at rest)."""
        period = self.period_s
        if self.repeat == "loop":
            return math.fmod(time_s, period) if time_s >= 0 else 0.0, 1.0
        if self.repeat == "reverse":
            u = math.fmod(max(time_s, 0.0), 2 * period)
            return (u, 1.0) if u < period else (2 * period - u, -1.0)
        return min(max(time_s, 0.0), period), (1.0 if time_s < period else 0.0)

    def _segment(self, u: float) -> tuple[int, float]:
        i = min(max(bisect.bisect_right(self.times_s, u) - 1, 0), len(self.times_s) - 2)
        t0, t1 = self.times_s[i], self.times_s[i + 1]
        return i, (u - t0) / (t1 - t0)

    def _at(self, i: int, f: float) -> tuple[float, float]:
        (x0, y0), (x1, y1) = self.points[i], self.points[i + 1]
        if self.interpolation == "linear":
            return x0 + f * (x1 - x0), y0 + f * (y1 - y0)
        h00, h10, h01, h11 = _hermite(f)
        (a0, b0), (a1, b1) = self.tangents[i], self.tangents[i + 1]
        return h00 * x0 + h10 * a0 + h01 * x1 + h11 * a1, h00 * y0 + h10 * b0 + h01 * y1 + h11 * b1

    def _rate(self, i: int, f: float) -> tuple[float, float]:
        """d(position)/dt within segment i, m/s."""
        (x0, y0), (x1, y1) = self.points[i], self.points[i + 1]
        dt = self.times_s[i + 1] - self.times_s[i]
        if self.interpolation == "linear":
            return (x1 - x0) / dt, (y1 - y0) / dt
        h00, h10, h01, h11 = _hermite_rate(f)
        (a0, b0), (a1, b1) = self.tangents[i], self.tangents[i + 1]
        return ((h00 * x0 + h10 * a0 + h01 * x1 + h11 * a1) / dt, (h00 * y0 + h10 * b0 + h01 * y1 + h11 * b1) / dt)

    def position(self, time_s: float) -> tuple[float, float]:
        u, _ = self._clock(time_s)
        return self._at(*self._segment(u))

    def positions(self, times_s: np.ndarray) -> np.ndarray:
        # position()'s arithmetic, operation for operation, over an array (IEEE's rounding is the same).
        t = np.asarray(times_s, dtype=float)
        period = self.period_s
        if self.repeat == "loop":
            u = np.where(t >= 0, np.fmod(t, period), 0.0)
        elif self.repeat == "reverse":
            u = np.fmod(np.maximum(t, 0.0), 2 * period)
            u = np.where(u < period, u, 2 * period - u)
        else:
            u = np.minimum(np.maximum(t, 0.0), period)
        times = np.asarray(self.times_s, dtype=float)
        i = np.clip(np.searchsorted(times, u, side="right") - 1, 0, len(times) - 2)
        t0, t1 = times[i], times[i + 1]
        f = (u - t0) / (t1 - t0)
        p = np.asarray(self.points, dtype=float)
        p0, p1 = p[i], p[i + 1]
        f = f[:, None]
        if self.interpolation == "linear":
            return p0 + f * (p1 - p0)
        f2, f3 = f * f, f * f * f
        h00, h10, h01, h11 = 2 * f3 - 3 * f2 + 1, f3 - 2 * f2 + f, -2 * f3 + 3 * f2, f3 - f2
        tangents = np.asarray(self.tangents, dtype=float)
        return h00 * p0 + h10 * tangents[i] + h01 * p1 + h11 * tangents[i + 1]

    def velocity(self, time_s: float) -> tuple[float, float]:
        u, direction = self._clock(time_s)
        vx, vy = self._rate(*self._segment(u))
        return direction * vx, direction * vy

    def segment_speeds_m_s(self) -> list[float]:
        """Top speed within each segment (a spline's sampled), m/s."""
        return list(self._segment_speeds)

    def max_speed_m_s(self) -> float:
        return max(self._segment_speeds)

    @cached_property
    def _segment_speeds(self) -> tuple[float, ...]:
        """Sampled once a motion: the file's check, the contact checks' bounds and max_speed_m_s all ask."""
        fractions = np.linspace(0.0, 1.0, SPLINE_SAMPLES + 1) if self.interpolation == "spline" else [0.0]
        return tuple(max(math.hypot(*self._rate(i, float(f))) for f in fractions) for i in range(len(self.points) - 1))

    def max_speed_between(self, t0_s: float, t1_s: float) -> float:
        (u0, d0), (u1, d1) = self._clock(t0_s), self._clock(t1_s)
        # A period or more, or it wraps, turns back or comes to rest within: any segment.
        if t1_s - t0_s >= self.period_s or d0 != d1 or (u1 < u0 if d0 > 0 else u1 > u0):
            return max(self._segment_speeds)
        (i0, _), (i1, _) = self._segment(min(u0, u1)), self._segment(max(u0, u1))
        return max(self._segment_speeds[i0:i1 + 1])

    def jumps_between(self, t0_s: float, t1_s: float) -> bool:
        if self.repeat != "loop" or self.points[0] == self.points[-1]:
            return False
        # A hair wide on both sides: position() wraps with fmod, which rounds differently from a division.
        return math.floor(max(t1_s, 0.0) / self.period_s + 1e-9) != math.floor(max(t0_s / self.period_s - 1e-9, 0.0))

    def path_points(self, horizon_s: float) -> np.ndarray:
        if self.interpolation == "linear":
            return np.asarray(self.points, dtype=float)
        fractions = np.linspace(0.0, 1.0, SPLINE_SAMPLES + 1)
        return np.array([self._at(i, float(f)) for i in range(len(self.points) - 1) for f in fractions])

    def to_data(self) -> dict[str, Any]:
        return {"keyframes": [[t, x, y] for t, (x, y) in zip(self.times_s, self.points)],
                "interpolation": self.interpolation, "repeat": self.repeat}


# --- constant velocity ----------------------------------------------------------------------------


def _fold(start: float, rate: float, lo: float, hi: float, time_s: float) -> tuple[float, float]:
    """Position and velocity along one axis, reflected between lo and hi (a triangle wave)."""
    span = hi - lo
    if span <= 0 or rate == 0:
        return start, 0.0 if span <= 0 else rate
    u = math.fmod(start - lo + rate * time_s, 2 * span)
    if u < 0:
        u += 2 * span
    return (lo + u, rate) if u <= span else (lo + 2 * span - u, -rate)


def _folds(start: float, rate: float, lo: float, hi: float, times_s: np.ndarray) -> np.ndarray:
    """`_fold`'s position at each of `times_s`, the same to the bit."""
    span = hi - lo
    if span <= 0 or rate == 0:
        return np.full(len(times_s), start)
    u = np.fmod(start - lo + rate * times_s, 2 * span)
    u = np.where(u < 0, u + 2 * span, u)
    return np.where(u <= span, lo + u, lo + 2 * span - u)


@dataclass(frozen=True)
class ConstantVelocity:
    kind: ClassVar[str] = "velocity"
    origin: tuple[float, float]
    velocity_m_s: tuple[float, float]
    bounce: bool = True
    box: tuple[float, float, float, float] = (-math.inf, -math.inf, math.inf, math.inf)  # where xy may go

    def position(self, time_s: float) -> tuple[float, float]:
        t = max(time_s, 0.0)
        if not self.bounce:
            return self.origin[0] + self.velocity_m_s[0] * t, self.origin[1] + self.velocity_m_s[1] * t
        x, _ = _fold(self.origin[0], self.velocity_m_s[0], self.box[0], self.box[2], t)
        y, _ = _fold(self.origin[1], self.velocity_m_s[1], self.box[1], self.box[3], t)
        return x, y

    def positions(self, times_s: np.ndarray) -> np.ndarray:
        t = np.maximum(np.asarray(times_s, dtype=float), 0.0)
        if not self.bounce:
            (x, y), (vx, vy) = self.origin, self.velocity_m_s
            return np.column_stack([x + vx * t, y + vy * t])
        return np.column_stack([_folds(self.origin[0], self.velocity_m_s[0], self.box[0], self.box[2], t),
                                _folds(self.origin[1], self.velocity_m_s[1], self.box[1], self.box[3], t)])

    def velocity(self, time_s: float) -> tuple[float, float]:
        if not self.bounce:
            return self.velocity_m_s
        t = max(time_s, 0.0)
        _, vx = _fold(self.origin[0], self.velocity_m_s[0], self.box[0], self.box[2], t)
        _, vy = _fold(self.origin[1], self.velocity_m_s[1], self.box[1], self.box[3], t)
        return vx, vy

    def max_speed_m_s(self) -> float:
        return math.hypot(*self.velocity_m_s)

    def max_speed_between(self, t0_s: float, t1_s: float) -> float:
        return self.max_speed_m_s()

    def jumps_between(self, t0_s: float, t1_s: float) -> bool:
        return False

    def path_points(self, horizon_s: float) -> np.ndarray:
        if self.bounce:
            return np.array([self.origin])  # reflected inside the box by construction
        return np.array([self.origin, self.position(horizon_s)])

    def to_data(self) -> dict[str, Any]:
        return {"velocity": list(self.velocity_m_s), "bounce": self.bounce}


# --- waypoints ------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Waypoints:
    kind: ClassVar[str] = "waypoints"
    points: tuple[tuple[float, float], ...]
    speed_m_s: float
    distances_m: tuple[float, ...] = field(init=False, repr=False, compare=False)  # along the path to each point

    def __post_init__(self) -> None:
        steps = [math.dist(a, b) for a, b in zip(self.points, self.points[1:])]
        object.__setattr__(self, "distances_m", tuple(float(d) for d in np.concatenate([[0.0], np.cumsum(steps)])))

    def _place(self, time_s: float) -> tuple[int, float, float]:
        """(segment, distance along it, direction of travel)."""
        total = self.distances_m[-1]
        u = math.fmod(self.speed_m_s * max(time_s, 0.0), 2 * total)
        along, direction = (u, 1.0) if u < total else (2 * total - u, -1.0)
        i = min(bisect.bisect_right(self.distances_m, along) - 1, len(self.points) - 2)
        return i, along - self.distances_m[i], direction

    def position(self, time_s: float) -> tuple[float, float]:
        i, s, _ = self._place(time_s)
        (x0, y0), (x1, y1) = self.points[i], self.points[i + 1]
        f = s / (self.distances_m[i + 1] - self.distances_m[i])
        return x0 + f * (x1 - x0), y0 + f * (y1 - y0)

    def positions(self, times_s: np.ndarray) -> np.ndarray:
        distances = np.asarray(self.distances_m, dtype=float)
        total = distances[-1]
        u = np.fmod(self.speed_m_s * np.maximum(np.asarray(times_s, dtype=float), 0.0), 2 * total)
        along = np.where(u < total, u, 2 * total - u)
        i = np.minimum(np.searchsorted(distances, along, side="right") - 1, len(self.points) - 2)
        f = ((along - distances[i]) / (distances[i + 1] - distances[i]))[:, None]
        p = np.asarray(self.points, dtype=float)
        return p[i] + f * (p[i + 1] - p[i])

    def velocity(self, time_s: float) -> tuple[float, float]:
        i, _, direction = self._place(time_s)
        (x0, y0), (x1, y1) = self.points[i], self.points[i + 1]
        scale = direction * self.speed_m_s / (self.distances_m[i + 1] - self.distances_m[i])
        return scale * (x1 - x0), scale * (y1 - y0)

    def max_speed_m_s(self) -> float:
        return self.speed_m_s

    def max_speed_between(self, t0_s: float, t1_s: float) -> float:
        return self.speed_m_s

    def jumps_between(self, t0_s: float, t1_s: float) -> bool:
        return False

    def path_points(self, horizon_s: float) -> np.ndarray:
        return np.asarray(self.points, dtype=float)

    def to_data(self) -> dict[str, Any]:
        return {"waypoints": [list(p) for p in self.points], "speed_m_s": self.speed_m_s}


AnyMotion = Union[Keyframes, ConstantVelocity, Waypoints]


def traced(motion: AnyMotion, from_s: float, until_s: float, step_s: float = 0.05) -> list[np.ndarray]:
    """Where the obstacle's xy goes from from_s to until_s, sampled every step_s, in the pieces between its jumps
    (a looping path's restarts): what pictures draw of a mover's path."""
    times = np.arange(from_s, until_s + 1e-9, step_s)
    points = np.array([motion.position(float(t)) for t in times]).reshape(-1, 2)
    cuts = [k + 1 for k in range(len(times) - 1) if motion.jumps_between(float(times[k]), float(times[k + 1]))]
    return [piece for piece in np.split(points, cuts) if len(piece) > 1]


# --- reading a world file's `motion:` -------------------------------------------------------------


def shape_extent(shape: Shape) -> tuple[float, float]:
    """Half extents of a shape's axis-aligned box: a translating shape's box keeps them."""
    if isinstance(shape, Circle):
        return shape.radius, shape.radius
    hx, hy = shape.half_extents
    c, s = abs(math.cos(shape.yaw)), abs(math.sin(shape.yaw))
    return hx * c + hy * s, hx * s + hy * c


def moved(shape: Shape, dx: float, dy: float) -> Shape:
    """The shape translated by (dx, dy)."""
    centre = (shape.centre[0] + dx, shape.centre[1] + dy)
    if isinstance(shape, Circle):
        return Circle(centre, shape.radius)
    return Rectangle(centre, shape.half_extents, shape.yaw)


@dataclass(frozen=True)
class MotionContext:
    """What a motion is placed against: the world's bounds and time limit, the obstacle as parsed."""

    bounds: tuple[float, float, float, float]
    time_limit_s: float
    xy: tuple[float, float]  # the obstacle's xy: its own, or (left out) where its motion starts
    xy_given: bool
    shape: Shape  # the obstacle's footprint at xy


def _choice(c: Checker, value: Any, field_path: str, options: tuple[str, ...]) -> str:
    if not isinstance(value, str) or value not in options:
        c.fail(field_path, f"must be one of {', '.join(options)}, got {value!r}")
    return value


def _speed_check(c: Checker, field_path: str, speed: float) -> None:
    if speed > MAX_MOVER_SPEED_M_S:
        c.fail(field_path, f"moves at {speed:.2f} m/s, over the {MAX_MOVER_SPEED_M_S:g} m/s a mover may")


def _parse_keyframes(c: Checker, raw: dict, where: str) -> Keyframes:
    c.mapping(raw, where, {"keyframes"}, {"interpolation", "repeat"})
    frames = raw["keyframes"]
    if not isinstance(frames, list) or len(frames) < 2:
        c.fail(f"{where}.keyframes", f"must be a list of at least 2 [t, x, y], got {kind_of(frames)}"
               + (f" of {len(frames)}" if isinstance(frames, list) else ""))
    rows = [c.vector(k, f"{where}.keyframes[{j}]", 3) for j, k in enumerate(frames)]
    if rows[0][0] != 0:
        c.fail(f"{where}.keyframes[0]", f"must start at t = 0 s, got t = {rows[0][0]:g} s")
    for j in range(1, len(rows)):
        if not rows[j][0] > rows[j - 1][0]:
            c.fail(f"{where}.keyframes[{j}]",
                   f"time {rows[j][0]:g} s is not after the one before ({rows[j - 1][0]:g} s)")
    motion = Keyframes(
        times_s=tuple(r[0] for r in rows), points=tuple((r[1], r[2]) for r in rows),
        interpolation=_choice(c, raw.get("interpolation", "linear"), f"{where}.interpolation",
                              Keyframes.INTERPOLATIONS),
        repeat=_choice(c, raw.get("repeat", "loop"), f"{where}.repeat", Keyframes.REPEATS),
    )
    for j, speed in enumerate(motion.segment_speeds_m_s()):
        _speed_check(c, f"{where}.keyframes[{j + 1}]", speed)
    return motion


def _parse_velocity(c: Checker, raw: dict, where: str) -> ConstantVelocity:
    c.mapping(raw, where, {"velocity"}, {"bounce"})
    velocity = c.vector(raw["velocity"], f"{where}.velocity", 2)
    bounce = raw.get("bounce", True)
    if not isinstance(bounce, bool):
        c.fail(f"{where}.bounce", f"must be true or false, got {bounce!r}")
    _speed_check(c, f"{where}.velocity", math.hypot(*velocity))
    return ConstantVelocity(origin=(0.0, 0.0), velocity_m_s=velocity, bounce=bounce)  # type: ignore[arg-type]


def _parse_waypoints(c: Checker, raw: dict, where: str) -> Waypoints:
    c.mapping(raw, where, {"waypoints", "speed_m_s"}, set())
    points = raw["waypoints"]
    if not isinstance(points, list) or len(points) < 2:
        c.fail(f"{where}.waypoints", f"must be a list of at least 2 [x, y], got {kind_of(points)}"
               + (f" of {len(points)}" if isinstance(points, list) else ""))
    xy = [c.vector(p, f"{where}.waypoints[{j}]", 2) for j, p in enumerate(points)]
    for j in range(1, len(xy)):
        if xy[j] == xy[j - 1]:
            c.fail(f"{where}.waypoints[{j}]", "is the same point as the one before")
    speed = c.number(raw["speed_m_s"], f"{where}.speed_m_s", positive=True)
    _speed_check(c, f"{where}.speed_m_s", speed)
    motion = Waypoints(points=tuple(xy), speed_m_s=speed)  # type: ignore[arg-type]
    for j in range(1, len(xy)):
        if not motion.distances_m[j] > motion.distances_m[j - 1]:  # so near that the path's length does not grow
            c.fail(f"{where}.waypoints[{j}]", "is too near the one before to make a segment")
    return motion


def motion_forms() -> Registry[Any]:
    """The forms of `motion:` by the key that names each (a fresh registry: no import-time state)."""
    forms: Registry[Any] = Registry("motion form")
    forms.add("keyframes", _parse_keyframes)
    forms.add("velocity", _parse_velocity)
    forms.add("waypoints", _parse_waypoints)
    return forms


def read_motion(c: Checker, raw: Any, where: str) -> AnyMotion:
    """One obstacle's `motion:` as written, checked in itself (its form, times, speeds); `place_motion` next."""
    forms = motion_forms()
    if not isinstance(raw, dict):
        c.fail(where, f"must be a mapping with one of: {', '.join(forms)}; got {kind_of(raw)}")
    named = [key for key in forms if key in raw]
    if len(named) != 1:
        said = f"it has {' and '.join(named)}" if named else f"it has {', '.join(map(str, raw)) or 'no key'}"
        c.fail(where, f"must have exactly one of: {', '.join(forms)} ({said})")
    return forms.get(named[0])(c, raw, where)


def place_motion(c: Checker, motion: AnyMotion, where: str, context: MotionContext) -> AnyMotion:
    """The motion put on its obstacle: a velocity starts from its xy, a path must start at it (where the
    file gives one), and the obstacle's footprint stays inside the bounds."""
    obstacle_field = where.rsplit(".", 1)[0]
    if isinstance(motion, ConstantVelocity):
        if not context.xy_given:
            c.fail(f"{obstacle_field}.xy", "required key is missing (a velocity starts from the obstacle's xy)")
        box = (-math.inf, -math.inf, math.inf, math.inf)
        if motion.bounce:
            ex, ey = shape_extent(context.shape)
            (cx, cy), (xmin, ymin, xmax, ymax) = context.shape.centre, context.bounds
            dx, dy = cx - context.xy[0], cy - context.xy[1]  # footprint centre relative to xy
            box = (xmin + ex - dx, ymin + ey - dy, xmax - ex - dx, ymax - ey - dy)
            if box[0] > box[2] or box[1] > box[3]:
                c.fail(where, f"the obstacle is too large to move inside the bounds {list(context.bounds)}")
        motion = ConstantVelocity(origin=context.xy, velocity_m_s=motion.velocity_m_s, bounce=motion.bounce, box=box)
    elif context.xy_given:
        x0, y0 = motion.position(0.0)
        if math.dist((x0, y0), context.xy) > 1e-9:
            c.fail(f"{obstacle_field}.xy", f"{list(context.xy)} is not where its motion starts "
                   f"([{x0:g}, {y0:g}] at t = 0 s): leave xy out or make them agree")
    _bounds_check(c, where, motion, context)
    return motion


def start_point(motion: AnyMotion) -> tuple[float, float] | None:
    """Where a path's motion puts its obstacle at t = 0 (None for a velocity: it starts from the obstacle's xy)."""
    return None if isinstance(motion, ConstantVelocity) else motion.position(0.0)


def _bounds_check(c: Checker, where: str, motion: AnyMotion, context: MotionContext) -> None:
    """The obstacle's footprint (its axis-aligned box) stays inside the bounds along the whole path."""
    ex, ey = shape_extent(context.shape)
    offset = np.array(context.shape.centre) - np.array(context.xy)  # footprint centre relative to xy
    xmin, ymin, xmax, ymax = context.bounds
    if isinstance(motion, ConstantVelocity) and motion.bounce:
        x0, y0 = motion.origin
        xlo, ylo, xhi, yhi = motion.box
        if not (xlo - 1e-9 <= x0 <= xhi + 1e-9 and ylo - 1e-9 <= y0 <= yhi + 1e-9):
            c.fail(where, f"the obstacle starts outside the bounds {list(context.bounds)}: it cannot bounce "
                          "inside them")
        return
    centres = motion.path_points(context.time_limit_s) + offset
    outside = ((centres[:, 0] - ex < xmin - 1e-9) | (centres[:, 0] + ex > xmax + 1e-9)
               | (centres[:, 1] - ey < ymin - 1e-9) | (centres[:, 1] + ey > ymax + 1e-9))
    if np.any(outside):
        x, y = centres[int(np.argmax(outside))] - offset
        when = f" before the time limit ({context.time_limit_s:g} s)" if isinstance(motion, ConstantVelocity) else ""
        c.fail(where, f"takes the obstacle outside the bounds {list(context.bounds)}{when}, "
                      f"near [{x:.3f}, {y:.3f}]")
