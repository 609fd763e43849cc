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
from functools import lru_cache
from typing import Any

import numpy as np

from planners.compiled import compiled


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


def field_terms(x: np.ndarray, goal: np.ndarray, points: np.ndarray, *, k: float, eta: float,
                rho_0_m: float, n: float, robot_radius_m: float, min_rho_m: float) -> FieldTerms:
    """Forces at X. `points` (N, 2) are the obstacles' nearest surface points."""
    return FieldTerms(*_field_arrays(np.array(x, dtype=float), np.array(goal, dtype=float),
                                     np.array(points, dtype=float).reshape(-1, 2), float(k), float(eta),
                                     float(rho_0_m), float(n), float(robot_radius_m), float(min_rho_m)))


def _field_arrays(x: np.ndarray, goal: np.ndarray, points: np.ndarray, k: float, eta: float, rho_0_m: float,
                  n: float, robot_radius_m: float, min_rho_m: float) -> tuple[np.ndarray, ...]:
    """FieldTerms' arrays, in field order (the per-obstacle terms by `_obstacle_terms`, compiled)."""
    to_goal = goal - x
    attraction = k * to_goal
    rho_g = float(np.sqrt(to_goal.dot(to_goal)))  # as np.linalg.norm
    scale = rho_g**n if n != 0 else 1.0
    with_rep2 = not (n == 0 or rho_g < 1e-12)
    unit = to_goal / rho_g if with_rep2 else np.zeros(2)
    grow = rho_g ** (n - 1) if with_rep2 else 0.0
    rep1, rep2, normals, rho, active = _kernels().obstacle_terms(
        float(x[0]), float(x[1]), points, eta, rho_0_m, n, robot_radius_m, min_rho_m, scale, with_rep2,
        float(unit[0]), float(unit[1]), grow)
    return attraction, rep1, rep2, normals, rho, active


def _obstacle_terms(x: float, y: float, points: np.ndarray, eta: float, rho_0_m: float, n: float,
                    robot_radius_m: float, min_rho_m: float, scale: float, with_rep2: bool, ux: float, uy: float,
                    grow: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Eq. 8-11 for each obstacle i: n_i, rho_i, and F_rep1,i and F_rep2,i where rho_i <= rho_0 (else zero).

    `scale` is rho_g^n, (ux, uy) the unit vector to the goal, `grow` rho_g^(n-1) (with_rep2: n > 0 and
    the robot off the goal). Written as plain loops and compiled (`_kernels`)."""
    count = len(points)
    rep1, rep2, normals = np.zeros((count, 2)), np.zeros((count, 2)), np.zeros((count, 2))
    rho, active = np.zeros(count), np.zeros(count, dtype=np.bool_)
    for i in range(count):
        dx, dy = x - points[i, 0], y - points[i, 1]
        dist = math.sqrt(dx * dx + dy * dy)
        if dist > 1e-12:
            normals[i, 0], normals[i, 1] = dx / dist, dy / dist
        else:  # on the obstacle's point: n = (1, 0)
            normals[i, 0], normals[i, 1] = 1.0, 0.0
        rho[i] = max(dist - robot_radius_m, min_rho_m)  # the distance to the grown obstacle, clamped
        active[i] = rho[i] <= rho_0_m
        if not active[i]:
            continue
        base = 1.0 / rho[i] - 1.0 / rho_0_m  # (1/rho_i - 1/rho_0)
        push = eta * base / (rho[i] * rho[i]) * scale  # |F_rep1,i| = eta (1/rho_i - 1/rho_0) rho_g^n / rho_i^2
        rep1[i, 0], rep1[i, 1] = push * normals[i, 0], push * normals[i, 1]
        if with_rep2:
            pull = 0.5 * n * eta * (base * base) * grow  # |F_rep2,i| = n/2 eta (1/rho_i - 1/rho_0)^2 rho_g^(n-1)
            rep2[i, 0], rep2[i, 1] = pull * ux, pull * uy
    return rep1, rep2, normals, rho, active


def potential(x: np.ndarray, goal: np.ndarray, points: np.ndarray, *, k: float, eta: float,
              rho_0_m: float, n: float, robot_radius_m: float, min_rho_m: float) -> float:
    """U(X) = 1/2 k rho_g^2 + sum_i 1/2 eta (1/rho_i - 1/rho_0)^2 rho_g^n, inside rho_0."""
    x = np.asarray(x, dtype=float)
    goal = np.asarray(goal, dtype=float)
    points = np.asarray(points, dtype=float).reshape(-1, 2)
    rho_g = float(np.linalg.norm(x - goal))
    rho = _field_arrays(x, goal, points, k, eta, rho_0_m, n, robot_radius_m, min_rho_m)[4]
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
    return _turn(terms, turn_when, tie_rule, previous, hysteresis, safety_distance_m)


PreviousSides = Callable[[np.ndarray], "np.ndarray | None"]


def tangential_force(terms: FieldTerms, *, turn_when: str, tie_rule: str, previous_sides: PreviousSides | None,
                     hysteresis: float, safety_distance_m: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The paper's full field at X: (resultant force, turned F_rep1 (N, 2), sides (N,)).

    `previous_sides(rows)` (tie_rule 'hysteresis') gives an (N,) array holding the previous side of the
    obstacles at the indices `rows` (its other entries are not read), or None; it is asked only about
    turned obstacles within `hysteresis` of a tie, for no previous side changes the others.
    """
    _check_rules(turn_when, tie_rule)
    turned, sides = _turn(terms, turn_when, tie_rule, previous_sides, hysteresis, safety_distance_m)
    return terms.total(turned), turned, sides


def _check_rules(turn_when: str, tie_rule: str) -> None:
    if turn_when not in TURN_RULES:
        raise ValueError(f"turn_when must be one of {TURN_RULES}, got {turn_when!r}")
    if tie_rule not in TIE_RULES:
        raise ValueError(f"tie_rule must be one of {TIE_RULES}, got {tie_rule!r}")


def _turn(terms: FieldTerms, turn_when: str, tie_rule: str, previous_sides: PreviousSides | None, hysteresis: float,
          safety_distance_m: float) -> tuple[np.ndarray, np.ndarray]:
    """The tangential turn of F_rep1 (the paper's Fig. 4), for each obstacle of `terms`.

    Of the two tangents +-rot90(n_i) the one with t . F_att >= 0 is taken (at most 90 deg from
    attraction). At a tie (t . F_att = 0: robot, obstacle and goal collinear) `tie_rule` decides: a fixed
    sense ('ccw'/'cw', the paper's Fig. 4), or 'hysteresis', which takes ccw but keeps an obstacle's
    previous side until that side opposes attraction by more than `hysteresis` (a cosine).
    `turn_when='opposing'` turns only obstacles whose radial F_rep1 makes more than 90 deg with F_att.
    Inside `safety_distance_m` of the grown obstacle a radial part is mixed back in, growing to equal
    weight at contact. Obstacles outside rho_0 keep their (zero) F_rep1 and side 0.
    """
    kernels = _kernels()
    ax, ay = float(terms.attraction[0]), float(terms.attraction[1])
    side, cosine, turn = kernels.sides(terms.normals, terms.active, ax, ay, turn_when == "opposing", tie_rule == "cw")
    if tie_rule == "hysteresis" and previous_sides is not None:
        unsure = turn & (side * cosine <= hysteresis)  # only these can be held to another side
        if unsure.any():
            previous = previous_sides(np.flatnonzero(unsure))
            if previous is not None and len(previous) == len(side):
                held = np.asarray(previous, dtype=float)
                side = np.where(unsure & (held != 0) & (held * cosine >= -hysteresis), held, side)
    turned = kernels.turned(terms.rep1, terms.normals, terms.rho, side, turn, safety_distance_m)
    return turned, np.where(turn, side, 0.0)


def _sides(normals: np.ndarray, active: np.ndarray, ax: float, ay: float, opposing: bool,
           cw: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per obstacle: the side of the tangent within 90 deg of F_att (+1 ccw, -1 cw; a tie by `cw`), the cosine
    of rot90(n_i) with F_att, and whether it is turned. Compiled (`_kernels`)."""
    count = len(normals)
    side, cosine, turn = np.ones(count), np.zeros(count), np.zeros(count, dtype=np.bool_)
    f_att = math.sqrt(ax * ax + ay * ay)
    for i in range(count):
        nx, ny = normals[i, 0], normals[i, 1]
        if f_att > 0:
            cosine[i] = (-ny * ax + nx * ay) / f_att
        if cw:
            side[i] = 1.0 if cosine[i] >= 1e-9 else -1.0
        else:  # ccw, and hysteresis before any previous side is known
            side[i] = 1.0 if cosine[i] > -1e-9 else -1.0
        turn[i] = active[i] and (not opposing or nx * ax + ny * ay < 0)
    return side, cosine, turn


def _turned(rep1: np.ndarray, normals: np.ndarray, rho: np.ndarray, side: np.ndarray, turn: np.ndarray,
            safety_distance_m: float) -> np.ndarray:
    """F_rep1 turned to side_i rot90(n_i) with its magnitude kept (a radial part mixed back in within
    `safety_distance_m`), where `turn`; as it was elsewhere. Compiled (`_kernels`)."""
    turned = rep1.copy()
    for i in range(len(rep1)):
        if not turn[i]:
            continue
        nx, ny = normals[i, 0], normals[i, 1]
        magnitude = math.sqrt(rep1[i, 0] * rep1[i, 0] + rep1[i, 1] * rep1[i, 1])
        if safety_distance_m > 0:
            weight = min(max((safety_distance_m - rho[i]) / safety_distance_m, 0.0), 1.0)
            mx, my = side[i] * -ny + weight * nx, side[i] * nx + weight * ny
            length = math.sqrt(mx * mx + my * my)
            turned[i, 0], turned[i, 1] = magnitude * (mx / length), magnitude * (my / length)
        else:
            turned[i, 0], turned[i, 1] = magnitude * (side[i] * -ny), magnitude * (side[i] * nx)
    return turned


@dataclass(frozen=True)
class _Kernels:
    obstacle_terms: Callable[..., Any]
    sides: Callable[..., Any]
    turned: Callable[..., Any]


def load_kernels() -> None:
    """Compile the loops, or load them compiled from the disk cache, now rather than at the first field: a
    process's one-off cost (3 s the first time after an install, then about 0.6 s)."""
    terms = field_terms(np.zeros(2), np.ones(2), np.array([[0.5, 0.0]]), k=1.0, eta=1.0, rho_0_m=1.0, n=2.0,
                        robot_radius_m=0.1, min_rho_m=0.01)
    tangential_force(terms, turn_when="always", tie_rule="ccw", previous_sides=None, hysteresis=0.0,
                     safety_distance_m=0.0)


@lru_cache(maxsize=1)
def _kernels() -> _Kernels:
    """The loops above compiled by numba (cached on disk beside this module), on first use: not at import."""
    return _Kernels(compiled(_obstacle_terms), compiled(_sides), compiled(_turned))
