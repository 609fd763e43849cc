"""Potential-field planners: classic APF, the improved field, and the paper's tangential method."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planners.base import Command, Observation, Planner, PlannerEntry, Task, UnicycleParams, predicted, unicycle_command
from planners.field import TIE_RULES, TURN_RULES, FieldTerms, field_terms, tangential_force
from planners.safety import SafetyLayer, SafetyParams


@dataclass(frozen=True)
class ApfParams(SafetyParams):
    k: float = 1.0  # attractive gain
    eta: float = 1.0  # repulsive gain
    rho_0_m: float = 1.5  # influence distance, measured from the grown obstacle
    min_rho_m: float = 0.02  # rho_i is clamped here (touching or inside the grown obstacle)
    heading_gain: float = 2.5
    slow_radius_m: float = 1.0  # within this distance of the goal the speed ramps down
    # The field pushes off the movers where their velocities take them this far ahead (0: where they are, as the
    # paper's field does with its obstacle positions); the safety layer always predicts over its own horizon.
    predict_s: float = 0.0

    def __post_init__(self) -> None:
        super().__post_init__()
        for name in ("k", "eta", "rho_0_m", "min_rho_m", "heading_gain", "slow_radius_m", "predict_s"):
            if getattr(self, name) < 0 or (name in ("rho_0_m", "min_rho_m") and getattr(self, name) == 0):
                raise ValueError(f"{name} must be {'positive' if name in ('rho_0_m', 'min_rho_m') else 'non-negative'}")


@dataclass(frozen=True)
class ImprovedParams(ApfParams):
    n: float = 2.0  # exponent of rho_g in the improved repulsion (n = 0: classic)

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.n < 0:
            raise ValueError("n must be non-negative")


@dataclass(frozen=True)
class TangentialParams(ImprovedParams):
    turn_when: str = "always"  # 'always' inside rho_0 (paper's definition) or 'opposing' (> 90 deg to F_att)
    # collinear tie: "ccw"/"cw" (a fixed sense, paper Fig. 4) or "hysteresis" (ccw, then held)
    tie_rule: str = "hysteresis"
    hysteresis: float = 0.17  # with tie_rule=hysteresis: keep a side until cos(angle) < -this
    safety_distance_m: float = 0.0  # > 0: mix a radial push back in this close to the grown obstacle

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.turn_when not in TURN_RULES:
            raise ValueError(f"turn_when must be one of {', '.join(TURN_RULES)}")
        if self.tie_rule not in TIE_RULES:
            raise ValueError(f"tie_rule must be one of {', '.join(TIE_RULES)}")
        if self.safety_distance_m < 0 or self.hysteresis < 0:
            raise ValueError("safety_distance_m and hysteresis must be non-negative")


class FieldPlanner(Planner):
    """Moves along the resultant force; the robot follows it with a unicycle law."""

    exponent_used = False
    tangential = False

    def __init__(self, params: ApfParams) -> None:
        super().__init__(params)
        self._sides: np.ndarray | None = None
        self._previous_points: np.ndarray | None = None
        self._safety: SafetyLayer | None = None
        self._last_field: tuple[np.ndarray, dict] | None = None  # the position and force info of the last step

    def reset(self, task: Task) -> None:
        super().reset(task)
        self._sides = None
        self._previous_points = None
        on = self.params.safety == "on"
        self._safety = SafetyLayer(task.robot, self.params, task.control_period_s, task.bounds) if on else None
        self._last_field = None

    def terms(self, position: np.ndarray, points: np.ndarray) -> FieldTerms:
        assert self.task is not None, "reset() first"
        p = self.params
        return field_terms(position, np.asarray(self.task.goal_m), points, k=p.k, eta=p.eta, rho_0_m=p.rho_0_m,
                           n=p.n if self.exponent_used else 0.0,
                           robot_radius_m=self.task.robot.footprint_radius_m, min_rho_m=p.min_rho_m)

    def force(self, obs: Observation) -> tuple[np.ndarray, dict]:
        terms = self.terms(obs.position_m, obs.obstacle_points_m)
        return terms.total(), {"terms": terms}

    def act(self, obs: Observation) -> Command:
        assert self.task is not None, "reset() first"
        force, info = self.force(predicted(obs, self.params.predict_s))
        self._last_field = (np.array(obs.position_m, dtype=float), info)
        norm = float(np.linalg.norm(force))
        direction = force / norm if norm > 1e-12 else np.zeros(2)
        distance = float(np.linalg.norm(np.asarray(self.task.goal_m) - obs.position_m))
        limits = self.task.robot
        speed = limits.max_speed_m_s
        if self.params.slow_radius_m > 0:
            speed *= float(np.clip(distance / self.params.slow_radius_m, 0.2, 1.0))
        linear, angular = unicycle_command(direction, obs.yaw_rad, limits,
                                           UnicycleParams(heading_gain=self.params.heading_gain), speed)
        info["force_norm"] = norm
        command = Command(direction, linear, angular, info)
        return self._safety.filter(obs, command) if self._safety is not None else command

    def overlay(self) -> dict[str, np.ndarray]:
        """The last step's field at the robot: `forces` (4, 2) rows attraction, radial repulsion (sum of
        F_rep1, what the paper's field pushes before any turn), its tangential turn (sum of the turned
        F_rep1; zero for a field that turns nothing) and the resultant followed (attraction + sum of F_rep2
        + the repulsion actually used); `force_origin` (1, 2). Worked out only when asked for (a video)."""
        if self._last_field is None:
            return {}
        position, info = self._last_field
        terms = info["terms"]
        radial = terms.rep1.sum(axis=0) if len(terms.rep1) else np.zeros(2)
        turned = info.get("rep1_tangential")
        tangential = turned.sum(axis=0) if turned is not None and len(turned) else np.zeros(2)
        rep2 = terms.rep2.sum(axis=0) if len(terms.rep2) else np.zeros(2)
        resultant = terms.attraction + rep2 + (tangential if turned is not None else radial)
        return {"forces": np.array([terms.attraction, radial, tangential, resultant], dtype=float),
                "force_origin": position[None, :]}


class ClassicApf(FieldPlanner):
    name = "apf"
    Params = ApfParams


class ImprovedApf(FieldPlanner):
    name = "apf-improved"
    Params = ImprovedParams
    exponent_used = True


class TangentialApf(FieldPlanner):
    name = "apf-tangential"
    Params = TangentialParams
    exponent_used = True

    def force(self, obs: Observation) -> tuple[np.ndarray, dict]:
        p = self.params
        terms = self.terms(obs.position_m, obs.obstacle_points_m)
        points = np.array(obs.obstacle_points_m, dtype=float).reshape(-1, 2)

        def previous_sides(rows: np.ndarray) -> np.ndarray | None:
            return self._match_previous_sides(points, rows)

        total, rep1, sides = tangential_force(terms, turn_when=p.turn_when, tie_rule=p.tie_rule,
                                              previous_sides=previous_sides, hysteresis=p.hysteresis,
                                              safety_distance_m=p.safety_distance_m)
        self._sides, self._previous_points = sides, points
        return total, {"terms": terms, "rep1_tangential": rep1, "sides": sides}

    def _match_previous_sides(self, points: np.ndarray, rows: np.ndarray | None = None) -> np.ndarray | None:
        """Carry each obstacle's side over from the last step (nearest previous point within 0.5 m).

        `rows`: the indices of the obstacles whose side is needed (default all); the others get 0.
        """
        if self._previous_points is None or self._sides is None or len(self._previous_points) == 0:
            return None
        points = np.asarray(points, dtype=float).reshape(-1, 2)
        out = np.zeros(len(points))
        rows = np.arange(len(points)) if rows is None else np.asarray(rows, dtype=np.intp)
        if len(rows) == 0:
            return out
        previous = self._previous_points
        # Squared distances as |a|^2 + |b|^2 - 2 a.b, the products by BLAS: no (N, M, 2) temporary.
        square = previous * previous
        b2 = square[:, 0] + square[:, 1]  # as np.einsum("ij,ij->i", previous, previous)
        if len(rows) <= 3:  # a row at a time: one matrix-vector product each
            for row in rows.tolist():
                a0, a1 = points[row].tolist()
                d2 = (a0 * a0 + a1 * a1 + b2) - previous @ np.array([2.0 * a0, 2.0 * a1])
                nearest = int(d2.argmin())
                out[row] = self._sides[nearest] if d2[nearest] < 0.25 else 0.0
            return out
        points = points.take(rows, axis=0)
        square = points * points
        d2 = (square[:, 0] + square[:, 1])[:, None] + b2
        d2 -= 2.0 * points @ previous.T
        nearest = d2.argmin(axis=1)
        carried = self._sides[nearest]
        carried[~(d2[np.arange(len(rows)), nearest] < 0.25)] = 0.0
        out[rows] = carried
        return out


def entries() -> list[PlannerEntry]:
    return [
        PlannerEntry("apf", "classic artificial potential field (Khatib; paper eq. 4-7)", ApfParams, ClassicApf, False),
        PlannerEntry("apf-improved", "repulsion times rho_g^n so the goal is the global minimum (eq. 8-11)",
                     ImprovedParams, ImprovedApf, False),
        PlannerEntry("apf-tangential", "improved field with F_rep1 turned tangent: the paper's full method",
                     TangentialParams, TangentialApf, False),
    ]
