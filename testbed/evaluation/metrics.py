"""Metrics, declared once: `METRICS` drives the episode result, `--json`, the store and the report.

Adding a metric is one `Metric` row here (name, unit, how it aggregates per planner, whether
the report's summary shows it, how it is computed from an `EpisodeRecord`) plus its test;
the results store adds its column to an existing database when it opens it.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

RESAMPLE_M = 0.1  # smoothness is measured on the path resampled at this arc-length spacing


def path_length_m(xy: np.ndarray) -> float:
    if len(xy) < 2:
        return 0.0
    return float(np.sum(np.linalg.norm(np.diff(xy, axis=0), axis=1)))


def resample(xy: np.ndarray, spacing_m: float = RESAMPLE_M) -> np.ndarray:
    """Points every `spacing_m` of arc length along the polyline (its end included)."""
    if len(xy) < 2:
        return xy.copy()
    seg = np.linalg.norm(np.diff(xy, axis=0), axis=1)
    keep = np.concatenate([[True], seg > 1e-9])
    xy, s = xy[keep], np.concatenate([[0.0], np.cumsum(seg[seg > 1e-9])])
    if s[-1] < spacing_m:
        return xy[[0, -1]]
    targets = np.append(np.arange(0.0, s[-1], spacing_m), s[-1])
    return np.column_stack([np.interp(targets, s, xy[:, 0]), np.interp(targets, s, xy[:, 1])])


def smoothness(xy: np.ndarray) -> tuple[float, float]:
    """(mean absolute curvature 1/m, total absolute heading change per metre rad/m).

    Curvature at each interior resampled point is the turning angle over the spacing; the
    second figure is the sum of turning angles divided by the path length.
    """
    pts = resample(np.asarray(xy, dtype=float))
    if len(pts) < 3:
        return 0.0, 0.0
    d = np.diff(pts, axis=0)
    heading = np.arctan2(d[:, 1], d[:, 0])
    turn = np.abs((np.diff(heading) + math.pi) % (2 * math.pi) - math.pi)
    spacing = np.linalg.norm(d, axis=1)
    curvature = turn / ((spacing[:-1] + spacing[1:]) / 2)
    length = float(np.sum(spacing))
    return float(np.mean(curvature)), float(np.sum(turn) / length) if length > 0 else 0.0


def wilson_interval(successes: int, trials: int, z: float = 1.959964) -> tuple[float, float]:
    """95% Wilson score interval for a binomial proportion."""
    if trials == 0:
        return 0.0, 1.0
    p = successes / trials
    denom = 1 + z * z / trials
    centre = (p + z * z / (2 * trials)) / denom
    half = z * math.sqrt(p * (1 - p) / trials + z * z / (4 * trials * trials)) / denom
    return max(0.0, centre - half), min(1.0, centre + half)


# --- the metrics table --------------------------------------------------------------------


@dataclass(frozen=True)
class EpisodeRecord:
    """The raw facts of a finished episode, from which every metric is computed."""

    outcome: str
    trajectory: np.ndarray  # (T, 4): time_s, x, y, yaw at the control rate
    time_s: float
    collisions: int
    min_clearance_m: float
    optimal_length_m: float  # inf: no path; nan: not computed
    step_ms: Sequence[float]
    control_period_s: float  # the time a planner's step had before the next (its deadline on a real robot)
    estimate_ms: Sequence[float]
    estimation: Mapping[str, Any]  # the env's estimation figures (surface error, coverage, centre_errors_m)
    planning_time_s: float
    wall_time_s: float
    video_frames: int = 0
    render_s: float = 0.0
    benchmark_optimal_time_s: float | None = None  # a benchmark world's reference time (BARN's score)
    collision_by: str | None = None  # at the first collision: "robot" or "obstacle" (who moved into whom)
    collision_robot_motion: str | None = None  # ... and the robot then: "still", "away" or "towards" (Contact's)
    mover_clearances_m: Sequence[float] | np.ndarray = ()  # per trajectory row, clearance to the nearest mover
    top_speed_m_s: float = math.nan  # the robot's top speed: the optimum's time is its length at this speed

    @property
    def success(self) -> bool:
        return self.outcome == "goal"

    @property
    def xy(self) -> np.ndarray:
        return self.trajectory[:, 1:3] if len(self.trajectory) else np.zeros((0, 2))


AGGREGATES = ("median_success", "median", "mean", "max", "sum")


@dataclass(frozen=True)
class Metric:
    name: str
    unit: str
    description: str
    compute: Callable[[EpisodeRecord], float | int | str | None]
    aggregate: str = "median"  # per planner: median over successful episodes, over all, max, or sum
    report: str = ""  # column heading in the report's summary; empty: not in the summary
    timing: bool = False  # wall-clock: varies from run to run, never compared for reproducibility
    kind: type = float  # float, int or str: the store's column type (a str is never aggregated)
    # For rows stored before this metric existed: its value from the row's other columns, exactly (None: unknown).
    derive: Callable[[Mapping[str, Any]], float | int | str | None] | None = None
    choices: tuple[str, ...] = ()  # a str metric's values (None aside): OMPL's log writes it as an enum

    def __post_init__(self) -> None:
        if self.kind not in (int, float, str):
            raise ValueError(f"metric {self.name}: kind must be int, float or str")
        if (self.kind is str) != bool(self.choices):
            raise ValueError(f"metric {self.name}: a str metric, and only one, lists its choices")
        if self.aggregate not in AGGREGATES:
            raise ValueError(f"metric {self.name}: aggregate must be one of {AGGREGATES}")


def _finite_or_none(value: float) -> float | None:
    return value if math.isfinite(value) else None


def _length_ratio(r: EpisodeRecord) -> float | None:
    optimal = r.optimal_length_m
    if not r.success or not math.isfinite(optimal) or optimal <= 0:
        return None
    return path_length_m(r.xy) / optimal


def _spl(r: EpisodeRecord) -> float | None:
    """Success weighted by path length (Anderson et al. 2018): success x optimal / max(path, optimal)."""
    optimal = r.optimal_length_m
    if not math.isfinite(optimal):
        return None
    if not r.success:
        return 0.0
    return optimal / max(path_length_m(r.xy), optimal) if optimal > 0 else 1.0


# BARN's score rule changed in February 2024 (the benchmark's run.py, commit d17f00d): the lower clip on the
# time went from 4x to 2x the optimal time. A score is comparable only with one made under the same rule.
BARN_LOWER_CLIP = {"barn_score": 2.0, "barn_score_2022": 4.0}


def barn_score(success: bool, time_s: float, optimal_time_s: float, lower_clip: float) -> float:
    """success x optimal time / clip(time, lower_clip x optimal time, 8 x optimal time); at most 1 / lower_clip.

    `time_s` is by BARN's clock (`barn_clock_s`)."""
    clipped = float(np.clip(time_s, lower_clip * optimal_time_s, 8 * optimal_time_s))
    return float(success) * optimal_time_s / clipped


BARN_CLOCK_START_M = 0.1  # the benchmark's run.py starts its clock once the robot is this far from its start


def barn_clock_s(r: EpisodeRecord) -> float | None:
    """The episode's time as BARN's run.py measures it: from the first control step at which the base is 0.1 m
    from where it started (its run.py polls the same way) to the episode's end; 0 if it never got that far."""
    if r.benchmark_optimal_time_s is None:
        return None
    if len(r.trajectory) == 0:
        return 0.0
    moved = np.hypot(*(r.xy - r.xy[0]).T) >= BARN_CLOCK_START_M
    if not moved.any():
        return 0.0
    return r.time_s - float(r.trajectory[int(np.argmax(moved)), 0])


def _barn_score(lower_clip: float) -> Callable[[EpisodeRecord], float | None]:
    def compute(r: EpisodeRecord) -> float | None:
        reference, clock = r.benchmark_optimal_time_s, barn_clock_s(r)
        return None if reference is None or clock is None else barn_score(r.success, clock, reference, lower_clip)

    return compute


def barn_score_2022_from_current(score: float | None) -> float | None:
    """The 2022 score from the current one, exactly: both are success x max(min(OT / t, 1 / clip), 1/8), so the
    4x rule's score is the 2x rule's capped at 0.25 (how rows stored before both were kept get theirs)."""
    return None if score is None else min(score, 1.0 / BARN_LOWER_CLIP["barn_score_2022"])


DANGER_M = 0.2  # CrowdNav's discomfort distance: closer than this to a mover is time in danger


def _time_ratio(r: EpisodeRecord) -> float | None:
    optimal = r.optimal_length_m
    if not r.success or not math.isfinite(optimal) or optimal <= 0 or not r.top_speed_m_s > 0:
        return None
    return r.time_s / (optimal / r.top_speed_m_s)


def _time_in_danger(r: EpisodeRecord) -> float | None:
    clearances = np.asarray(r.mover_clearances_m, dtype=float)
    return float(np.mean(clearances < DANGER_M)) if len(clearances) else None


def _centre_errors(r: EpisodeRecord) -> Sequence[float]:
    return r.estimation.get("centre_errors_m", ())


def _deadline_misses(r: EpisodeRecord) -> int:
    return int(np.count_nonzero(np.asarray(r.step_ms, dtype=float) > r.control_period_s * 1e3))


def _mean(values: Sequence[float]) -> float | None:
    return float(np.mean(values)) if len(values) else None


METRICS: tuple[Metric, ...] = (
    Metric("time_s", "s", "simulated time", lambda r: r.time_s, "median_success", "median time s"),
    Metric("steps", "", "control steps", lambda r: max(len(r.trajectory) - 1, 0), kind=int),
    Metric("path_length_m", "m", "length of the base's trajectory sampled at the control rate",
           lambda r: path_length_m(r.xy)),
    Metric("optimal_length_m", "m", "shortest collision-free path to the goal disc for the robot's circumscribed "
           "disc (footprint_radius_m, no margin; the planners' own footprint is in their stats)",
           lambda r: _finite_or_none(r.optimal_length_m)),
    Metric("length_ratio", "", "path_length_m / optimal_length_m, for successful episodes", _length_ratio,
           "median_success", "median length ratio"),
    Metric("spl", "", "success x optimal / max(path length, optimal)", _spl, "mean", "mean SPL"),
    Metric("time_ratio", "", "time_s / the optimum's time at the robot's top speed, for successful episodes",
           _time_ratio, "median_success"),
    Metric("barn_time_s", "s", "on a BARN world, the time by the benchmark's clock: from when the base has first "
           "moved 0.1 m from its start to the end", barn_clock_s, "median_success"),
    Metric("barn_score", "", "BARN's score, the challenge's rule since 2024: success x optimal time / "
           "clip(time, 2x, 8x optimal time); at most 0.5", _barn_score(BARN_LOWER_CLIP["barn_score"]),
           "mean", "mean BARN score (2x rule)"),
    Metric("barn_score_2022", "", "BARN's score under its 2022-2023 rule, that of its published DWA baseline: "
           "success x optimal time / clip(time, 4x, 8x optimal time); at most 0.25",
           _barn_score(BARN_LOWER_CLIP["barn_score_2022"]), "mean", "mean BARN score (4x rule)",
           derive=lambda row: barn_score_2022_from_current(row.get("barn_score"))),
    Metric("min_clearance_m", "m", "smallest true distance from the robot to an obstacle",
           lambda r: _finite_or_none(r.min_clearance_m), "median", "median min clearance m"),
    Metric("collisions", "", "contact events with obstacles", lambda r: r.collisions, "sum", kind=int),
    Metric("collision_by", "", "at the first collision, who moved into whom: robot or obstacle (a static obstacle "
           "never; a robot standing still, under 0.05 m/s, never; otherwise the one closing the gap faster along the "
           "contact normal)", lambda r: r.collision_by, kind=str,
           choices=("robot", "obstacle"),  # rows from before movers: every obstacle stood still
           derive=lambda row: "robot" if row.get("outcome") == "collision" else None),
    Metric("collision_robot_motion", "", "at the first collision, what the robot was doing: still (under 0.05 m/s), "
           "away (its velocity opening the gap along the contact normal: backing or turning away) or towards",
           lambda r: r.collision_robot_motion, kind=str, choices=("still", "away", "towards")),
    Metric("min_mover_clearance_m", "m", "where obstacles move: smallest true distance from the robot to a mover",
           lambda r: float(np.min(r.mover_clearances_m)) if len(r.mover_clearances_m) else None, "median"),
    Metric("time_in_danger", "", f"where obstacles move: the fraction of control steps with the robot closer than "
           f"{DANGER_M} m to a mover (CrowdNav's discomfort distance)", _time_in_danger, "mean"),
    Metric("mean_speed_m_s", "m/s", "path length / time",
           lambda r: path_length_m(r.xy) / r.time_s if r.time_s > 0 else 0.0),
    Metric("mean_abs_curvature_per_m", "1/m", "mean turning angle / spacing on the path resampled every 0.1 m",
           lambda r: smoothness(r.xy)[0]),
    Metric("heading_change_rad_per_m", "rad/m", "total turning / length on the resampled path",
           lambda r: smoothness(r.xy)[1], "median_success", "median turning rad/m"),
    Metric("surface_error_mean_m", "m", "estimated surface samples to the nearest true surface, mean",
           lambda r: r.estimation.get("surface_error_mean_m")),
    Metric("surface_error_p95_m", "m", "estimated surface samples to the nearest true surface, 95th percentile",
           lambda r: r.estimation.get("surface_error_p95_m"), report="median surface error p95 m"),
    Metric("estimate_coverage", "", "share of the true surface within sensor range (facing the robot) estimated",
           lambda r: r.estimation.get("coverage"), report="median coverage"),
    Metric("estimation_error_mean_m", "m", "seen isolated cylinders: centre to the estimate's centre, mean",
           lambda r: _mean(_centre_errors(r))),
    Metric("estimation_error_max_m", "m", "seen isolated cylinders: centre to the estimate's centre, max",
           lambda r: float(np.max(_centre_errors(r))) if len(_centre_errors(r)) else None),
    Metric("obstacles_seen", "", "isolated cylinders the lidar saw", lambda r: len(_centre_errors(r)), kind=int),
    Metric("mover_velocity_error_m_s", "m/s", "where obstacles move: |estimated - true velocity| of the moving "
           "tracks taken for a mover (within 1 m of its centre), mean over tracks and scans",
           lambda r: r.estimation.get("mover_velocity_error_m_s")),
    Metric("track_latency_s", "s", "where obstacles move: from the first lidar hit on a mover to the first moving "
           "track on it, mean over the movers so tracked", lambda r: r.estimation.get("track_latency_s")),
    Metric("movers_tracked", "", "where obstacles move: movers that got a moving track",
           lambda r: r.estimation.get("movers_tracked"), kind=int),
    Metric("phantom_fraction", "", "where obstacles move: the share of the estimated surface farther than 0.1 m from "
           "every true surface (where nothing is: a mover's smear), counted once a second, mean",
           lambda r: r.estimation.get("phantom_fraction"), "mean"),
    Metric("planning_time_s", "s", "wall time in the planner's reset (global planning)",
           lambda r: r.planning_time_s, "median", "median planning s", timing=True),
    Metric("mean_step_ms", "ms", "planner compute per control step", lambda r: _mean(r.step_ms) or 0.0,
           "median", "median step ms", timing=True),
    Metric("p95_step_ms", "ms", "planner compute per control step, 95th percentile",
           lambda r: float(np.percentile(r.step_ms, 95)) if len(r.step_ms) else 0.0, "median", "p95 step ms",
           timing=True),
    Metric("max_step_ms", "ms", "slowest planner step", lambda r: float(np.max(r.step_ms)) if len(r.step_ms) else 0.0,
           "max", "max step ms", timing=True),
    Metric("deadline_misses", "", "control steps whose planning took longer than the control period: on a robot at "
           "this rate, the command would have come late", _deadline_misses, "sum", "deadline misses", kind=int,
           timing=True),
    Metric("mean_estimate_ms", "ms", "obstacle estimation per scan", lambda r: _mean(r.estimate_ms) or 0.0,
           timing=True),
    Metric("wall_time_s", "s", "wall time of the whole episode", lambda r: r.wall_time_s, timing=True),
    Metric("video_frames", "", "frames filmed", lambda r: r.video_frames, "sum", kind=int),
    Metric("render_s", "s", "wall time spent rendering video frames", lambda r: r.render_s, "sum", timing=True),
)


SQL_TYPES = {int: "INTEGER", float: "REAL", str: "TEXT"}


def sql_type(metric: Metric) -> str:
    return SQL_TYPES[metric.kind]


def metric_names() -> list[str]:
    return [m.name for m in METRICS]


def timing_metrics() -> list[str]:
    return [m.name for m in METRICS if m.timing]


def compute_metrics(record: EpisodeRecord) -> dict[str, float | int | str | None]:
    out: dict[str, float | int | str | None] = {}
    for metric in METRICS:
        value = metric.compute(record)
        out[metric.name] = None if value is None else metric.kind(value)
    return out


def aggregate(metric: Metric, rows: Sequence[Mapping[str, Any]]) -> float | None:
    """One planner's figure for `metric` over its episodes (rows carry `success` and the metric)."""
    if metric.kind is str:
        return None  # a label, not a number
    pool = [r for r in rows if r.get("success")] if metric.aggregate == "median_success" else rows
    values = [float(r[metric.name]) for r in pool if r.get(metric.name) is not None and math.isfinite(r[metric.name])]
    if not values:
        return None
    if metric.aggregate == "max":
        return max(values)
    if metric.aggregate == "sum":
        return float(sum(values))
    if metric.aggregate == "mean":
        return float(np.mean(values))
    return float(np.median(values))
