"""Artificial potential fields, vectorised over obstacles: classic APF and the paper's improved field.

The paper (*Research of Robot Path Planning Based on Improved Artificial Potential Field*) lost
several equations to a damaged text; they are restated here, consistently, and this module
follows them.

Symbols: X robot, X_g goal, rho_g = |X - X_g|; P_i obstacle i's surface point nearest to the
robot; the robot is a point and each obstacle is grown by its footprint radius, so
rho_i = |X - P_i| - r_robot (clamped at a small positive value); n_i = (X - P_i)/|X - P_i|
points from the obstacle to the robot; rho_0 the influence distance, k and eta the gains, n > 0.

- Attraction (eq. 4-5): U_att = 1/2 k rho_g^2, F_att = k (X_g - X).
- Classic repulsion (Khatib, eq. 6-7), only where rho_i <= rho_0:
  U_rep,i = 1/2 eta (1/rho_i - 1/rho_0)^2, F_rep,i = eta (1/rho_i - 1/rho_0) (1/rho_i^2) n_i.
  Near an obstacle the goal is then not U's minimum ("GNRON", Fig. 1a and 2).
- Improved repulsion (eq. 8-11): U_rep,i = 1/2 eta (1/rho_i - 1/rho_0)^2 rho_g^n, whose negative
  gradient is F_rep1,i = eta (1/rho_i - 1/rho_0) (rho_g^n / rho_i^2) n_i (away from the obstacle)
  plus F_rep2,i = (n/2) eta (1/rho_i - 1/rho_0)^2 rho_g^(n-1) (X_g - X)/rho_g (towards the goal).
  n = 0 is the classic field; for every n > 0 the goal is U's global minimum.
- Tangential repulsion (the paper's answer to the local minima of Fig. 1b and 1c): keep
  |F_rep1,i| but turn it 90 deg, tangent to obstacle i's circle of influence, on the tangent
  t_i = +-rot90(n_i) with t_i . F_att >= 0; F_rep2,i unchanged. The paper leaves open when to
  turn (always inside rho_0, or only when F_rep1,i opposes F_att) and which tangent to take at a
  tie (robot, obstacle and goal collinear): `TangentialParams.turn_when` and `tie_rule`.
"""
from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np


@dataclass(frozen=True)
class FieldTerms:
    attraction: np.ndarray  # (2,) F_att
    rep1: np.ndarray  # (N, 2) F_rep1,i, radial: from obstacle i towards the robot
    rep2: np.ndarray  # (N, 2) F_rep2,i, towards the goal (zero for the classic field)
    normals: np.ndarray  # (N, 2) n_i
    rho: np.ndarray  # (N,) clamped distance to each grown obstacle
    active: np.ndarray  # (N,) bool, rho_i <= rho_0

    def total(self, rep1: np.ndarray | None = None) -> np.ndarray:
        """Resultant force, optionally with F_rep1 replaced (e.g. turned tangent)."""
        r1 = self.rep1 if rep1 is None else rep1
        return self.attraction + r1.sum(axis=0) + self.rep2.sum(axis=0)


_TERM_FIELDS = ("attraction", "rep1", "rep2", "normals", "rho", "active")


class _PendingTerms(FieldTerms):
    """FieldTerms of field_terms' inputs, worked out when a field is first read.

    A planner that needs only the resultant force and the sides (tangential_force) takes the inputs
    instead and works on the obstacles inside rho_0 alone; the arrays stay unbuilt unless read.
    """

    def __init__(self, inputs: tuple[Any, ...] | None = None, **fields: Any) -> None:
        if inputs is not None:
            object.__setattr__(self, "_inputs", inputs)
        for name, value in fields.items():  # given (dataclasses.replace): no computing
            object.__setattr__(self, name, value)

    def __getattr__(self, name: str) -> Any:  # only for attributes not set yet
        if name not in _TERM_FIELDS or "_inputs" not in self.__dict__:
            raise AttributeError(name)
        for field_name, value in zip(_TERM_FIELDS, _field_arrays(*self.__dict__["_inputs"])):
            object.__setattr__(self, field_name, value)
        return self.__dict__[name]


def _geometry(x: np.ndarray, points: np.ndarray, robot_radius_m: float, min_rho_m: float):
    diff = x[None, :] - points
    dist = np.linalg.norm(diff, axis=1)
    safe = np.where(dist > 1e-12, dist, 1.0)
    normals = np.where(dist[:, None] > 1e-12, diff / safe[:, None], np.array([1.0, 0.0]))
    rho = np.maximum(dist - robot_radius_m, min_rho_m)
    return normals, rho


def field_terms(x: np.ndarray, goal: np.ndarray, points: np.ndarray, *, k: float, eta: float,
                rho_0_m: float, n: float, robot_radius_m: float, min_rho_m: float) -> FieldTerms:
    """Forces at X. `points` (N, 2) are the obstacles' nearest surface points.

    The arrays are computed when first read (the inputs are copied now).
    """
    inputs = (np.array(x, dtype=float), np.array(goal, dtype=float), np.array(points, dtype=float).reshape(-1, 2),
              float(k), float(eta), float(rho_0_m), float(n), float(robot_radius_m), float(min_rho_m))
    return _PendingTerms(inputs)


def _field_arrays(x: np.ndarray, goal: np.ndarray, points: np.ndarray, k: float, eta: float, rho_0_m: float,
                  n: float, robot_radius_m: float, min_rho_m: float) -> tuple[np.ndarray, ...]:
    """FieldTerms' arrays, in field order."""
    to_goal = goal - x
    attraction = k * to_goal
    # _geometry's arithmetic on the two coordinates apart (the same values, in fewer and cheaper passes).
    dx = x[0] - points[:, 0]
    dy = x[1] - points[:, 1]
    dist = np.sqrt(dx * dx + dy * dy)
    normals = np.empty((len(points), 2))
    apart = dist > 1e-12
    if np.count_nonzero(apart) == len(points):
        np.divide(dx, dist, out=normals[:, 0])
        np.divide(dy, dist, out=normals[:, 1])
    else:  # on an obstacle's point: n = (1, 0)
        safe = np.where(apart, dist, 1.0)
        normals[:, 0] = np.where(apart, dx / safe, 1.0)
        normals[:, 1] = np.where(apart, dy / safe, 0.0)
    rho = np.maximum(dist - robot_radius_m, min_rho_m)
    active = rho <= rho_0_m
    base = np.where(active, 1.0 / rho - 1.0 / rho_0_m, 0.0)
    rho_g = float(np.sqrt(to_goal.dot(to_goal)))  # as np.linalg.norm
    scale = rho_g**n if n != 0 else 1.0
    rep1 = (eta * base / rho**2 * scale)[:, None] * normals
    if n == 0 or rho_g < 1e-12:
        rep2 = np.zeros_like(rep1)
    else:
        rep2 = (0.5 * n * eta * base**2 * rho_g ** (n - 1))[:, None] * (to_goal / rho_g)
    return attraction, rep1, rep2, normals, rho, active


def potential(x: np.ndarray, goal: np.ndarray, points: np.ndarray, *, k: float, eta: float,
              rho_0_m: float, n: float, robot_radius_m: float, min_rho_m: float) -> float:
    """U(X) = 1/2 k rho_g^2 + sum_i 1/2 eta (1/rho_i - 1/rho_0)^2 rho_g^n, inside rho_0."""
    x = np.asarray(x, dtype=float)
    goal = np.asarray(goal, dtype=float)
    points = np.asarray(points, dtype=float).reshape(-1, 2)
    rho_g = float(np.linalg.norm(x - goal))
    _, rho = _geometry(x, points, robot_radius_m, min_rho_m)
    base = np.where(rho <= rho_0_m, 1.0 / rho - 1.0 / rho_0_m, 0.0)
    scale = rho_g**n if n != 0 else 1.0
    return float(0.5 * k * rho_g**2 + np.sum(0.5 * eta * base**2) * scale)


def rot90(v: np.ndarray) -> np.ndarray:
    """Counter-clockwise quarter turn of each row."""
    v = np.asarray(v)
    return np.stack([-v[..., 1], v[..., 0]], axis=-1)


TIE_RULES = ("ccw", "cw", "hysteresis")
TURN_RULES = ("always", "opposing")


def tangential_rep1(terms: FieldTerms, *, turn_when: str, tie_rule: str, previous_sides: np.ndarray | None,
                    hysteresis: float, safety_distance_m: float) -> tuple[np.ndarray, np.ndarray]:
    """F_rep1 turned tangent to each obstacle's circle of influence, same magnitude (see `_turn`).

    `previous_sides` (N,): each obstacle's side at the last step, for tie_rule 'hysteresis' (or None).
    Returns the new F_rep1 (N, 2) and the side taken per obstacle (+1 ccw, -1 cw, 0 radial).
    """
    _check_rules(turn_when, tie_rule)
    previous = None if previous_sides is None else (lambda rows: previous_sides)
    count = len(terms.rho)
    return _turn(terms.rep1, terms.normals, terms.rho, terms.active, terms.attraction, np.arange(count), count,
                 turn_when, tie_rule, previous, hysteresis, safety_distance_m)


PreviousSides = Callable[[np.ndarray], "np.ndarray | None"]


def tangential_force(terms: FieldTerms, *, turn_when: str, tie_rule: str, previous_sides: PreviousSides | None,
                     hysteresis: float, safety_distance_m: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The paper's full field at X: (resultant force, turned F_rep1 (N, 2), sides (N,)).

    `previous_sides(rows)` (tie_rule 'hysteresis') gives an (N,) array holding the previous side of the
    obstacles at the indices `rows` (its other entries are not read), or None; it is asked only about
    turned obstacles within `hysteresis` of a tie, for no previous side changes the others.

    Only obstacles inside rho_0 contribute, so for terms from `field_terms` not yet read the terms are
    worked out for the obstacles near enough alone (by the same `_field_arrays`): the result equals
    ``terms.total(tangential_rep1(terms, ...)[0])``.
    """
    _check_rules(turn_when, tie_rule)
    count, rows, near = _near_terms(terms)
    turned_near, sides_near = _turn(near.rep1, near.normals, near.rho, near.active, near.attraction, rows, count,
                                    turn_when, tie_rule, previous_sides, hysteresis, safety_distance_m)
    turned, sides = np.zeros((count, 2)), np.zeros(count)
    turned[rows], sides[rows] = turned_near, sides_near
    return near.total(turned_near), turned, sides


def _check_rules(turn_when: str, tie_rule: str) -> None:
    if turn_when not in TURN_RULES:
        raise ValueError(f"turn_when must be one of {TURN_RULES}, got {turn_when!r}")
    if tie_rule not in TIE_RULES:
        raise ValueError(f"tie_rule must be one of {TIE_RULES}, got {tie_rule!r}")


def _near_terms(terms: FieldTerms) -> tuple[int, np.ndarray, FieldTerms]:
    """(the number of obstacles, the rows that may lie inside rho_0, their terms): for terms not yet worked
    out, only those rows are."""
    inputs = terms.__dict__.get("_inputs") if isinstance(terms, _PendingTerms) else None
    if inputs is None or "rep1" in terms.__dict__:
        return len(terms.rho), np.arange(len(terms.rho)), terms
    x, goal, points, k, eta, rho_0_m, n, robot_radius_m, min_rho_m = inputs
    offset = x - points
    square = offset * offset
    reach = (rho_0_m + robot_radius_m) * (1 + 1e-9) + 1e-9  # a margin over |X - P_i| <= rho_0 + r
    rows = np.flatnonzero(square[:, 0] + square[:, 1] <= reach * reach)
    near = FieldTerms(*_field_arrays(x, goal, points[rows], k, eta, rho_0_m, n, robot_radius_m, min_rho_m))
    return len(points), rows, near


def _turn(rep1: np.ndarray, normals: np.ndarray, rho: np.ndarray, active: np.ndarray, attraction: np.ndarray,
          rows: np.ndarray, count: int, turn_when: str, tie_rule: str, previous_sides: PreviousSides | None,
          hysteresis: float, safety_distance_m: float) -> tuple[np.ndarray, np.ndarray]:
    """The tangential turn of F_rep1 (the paper's Fig. 4), obstacle by obstacle: the rows of the
    arrays, which are obstacles `rows` of `count`.

    Of the two tangents +-rot90(n_i) the one with t . F_att >= 0 is taken (at most 90 deg from
    attraction). At a tie (t . F_att = 0: robot, obstacle and goal collinear) `tie_rule` decides: a fixed
    sense ('ccw'/'cw', the paper's Fig. 4), or 'hysteresis', which takes ccw but keeps an obstacle's
    previous side until that side opposes attraction by more than `hysteresis` (a cosine).
    `turn_when='opposing'` turns only obstacles whose radial F_rep1 makes more than 90 deg with F_att.
    Inside `safety_distance_m` of the grown obstacle a radial part is mixed back in, growing to equal
    weight at contact. Obstacles outside rho_0 keep their (zero) F_rep1 and side 0.
    """
    nx, ny = normals[:, 0], normals[:, 1]
    ax, ay = float(attraction[0]), float(attraction[1])
    magnitude = np.sqrt(rep1[:, 0] * rep1[:, 0] + rep1[:, 1] * rep1[:, 1])  # |F_rep1,i|
    f_att = math.sqrt(ax * ax + ay * ay)
    cosine = (-ny * ax + nx * ay) / f_att if f_att > 0 else np.zeros(len(rho))  # of rot90(n_i) with F_att
    if tie_rule == "cw":
        side = np.where(cosine >= 1e-9, 1.0, -1.0)
    else:  # ccw, and hysteresis before any previous side is known
        side = np.where(cosine > -1e-9, 1.0, -1.0)
    turn = active & (nx * ax + ny * ay < 0) if turn_when == "opposing" else active
    if tie_rule == "hysteresis" and previous_sides is not None:
        unsure = turn & (side * cosine <= hysteresis)  # only these can be held to another side
        if unsure.any():
            previous = previous_sides(rows[unsure])
            if previous is not None and len(previous) == count:
                held = np.asarray(previous, dtype=float)[rows]
                side = np.where(unsure & (held != 0) & (held * cosine >= -hysteresis), held, side)
    if safety_distance_m > 0:
        weight = np.clip((safety_distance_m - rho) / safety_distance_m, 0.0, 1.0)
        mx, my = side * -ny + weight * nx, side * nx + weight * ny
        length = np.sqrt(mx * mx + my * my)
        tx, ty = magnitude * (mx / length), magnitude * (my / length)
    else:
        tx, ty = magnitude * (side * -ny), magnitude * (side * nx)
    turned = np.where(turn[:, None], np.column_stack([tx, ty]), rep1)
    return turned, np.where(turn, side, 0.0)
