"""The result of one episode: who ran where, how it ended, and every metric of the table."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from testbed.evaluation.metrics import metric_names, timing_metrics

IDENTITY_FIELDS = ("world", "planner", "robot", "seed", "model", "map", "outcome", "success", "message")
WALL_CLOCK_SUFFIXES = ("_s", "_ms")  # a planner's own figures named so are wall-clock times: never reproducible
OUTCOMES = ("goal", "collision", "timeout", "stuck", "out_of_bounds", "error")


@dataclass
class EpisodeResult:
    world: str
    planner: str
    robot: str
    seed: int
    model: str
    map: str  # what the planner knew of the obstacles: one of planners.base.MAP_MODES
    outcome: str  # one of OUTCOMES
    success: bool
    message: str
    metrics: dict[str, Any]  # every name of testbed.evaluation.metrics.METRICS
    params: dict[str, Any]
    planner_stats: dict[str, Any]
    trajectory: np.ndarray = field(repr=False)  # (T, 4): time_s, x, y, yaw
    global_path: np.ndarray = field(repr=False, default_factory=lambda: np.zeros((0, 2)))  # a global planner's

    def __getattr__(self, name: str) -> Any:
        """A metric by its name, as an attribute: `result.time_s`."""
        metrics = self.__dict__.get("metrics")
        if metrics is not None and name in metrics:
            return metrics[name]
        raise AttributeError(f"{type(self).__name__} has no field or metric {name!r}")

    def to_dict(self, *, with_trajectory: bool = False) -> dict[str, Any]:
        """Identity, then the metrics in table order, then parameters and planner figures (JSON-ready)."""
        out: dict[str, Any] = {k: _jsonable(getattr(self, k)) for k in IDENTITY_FIELDS}
        out.update({k: _jsonable(self.metrics.get(k)) for k in metric_names()})
        out["params"] = _jsonable(self.params)
        out["planner_stats"] = _jsonable(self.planner_stats)
        if with_trajectory:
            out["trajectory"] = [[float(v) for v in row] for row in self.trajectory]
            out["global_path"] = [[float(v) for v in row] for row in self.global_path]
        return out

    def reproducible_dict(self) -> dict[str, Any]:
        """Everything that must be equal between two runs with one seed."""
        out = self.to_dict(with_trajectory=True)
        for key in timing_metrics():
            out.pop(key, None)
        out["planner_stats"] = {k: v for k, v in self.planner_stats.items() if not k.endswith(WALL_CLOCK_SUFFIXES)}
        return out


def _jsonable(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, (np.floating, np.integer)):
        return _jsonable(value.item())
    if isinstance(value, dict):
        return {k: _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    return value
