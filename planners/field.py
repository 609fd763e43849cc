"""Artificial potential fields, vectorised over obstacles (see shared/docs/method.md).

Symbols follow the paper: X robot, X_g goal, rho_g = |X - X_g|, P_i obstacle i's nearest
surface point, rho_i = |X - P_i| - r_robot (distance to the grown obstacle, clamped),
n_i = (X - P_i)/|X - P_i|. Classic (Khatib, eq. 4-7) is n = 0 of the improved field
(eq. 8-11), whose repulsion is multiplied by rho_g^n.
"""

from __future__ import annotations

from dataclasses import dataclass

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


def _geometry(x: np.ndarray, points: np.ndarray, robot_radius_m: float, min_rho_m: float):
    diff = x[None, :] - points
    dist = np.linalg.norm(diff, axis=1)
    safe = np.where(dist > 1e-12, dist, 1.0)
    normals = np.where(dist[:, None] > 1e-12, diff / safe[:, None], np.array([1.0, 0.0]))
    rho = np.maximum(dist - robot_radius_m, min_rho_m)
    return normals, rho


def field_terms(x: np.ndarray, goal: np.ndarray, points: np.ndarray, *, k: float, eta: float,
                rho_0_m: float, n: float, robot_radius_m: float, min_rho_m: float) -> FieldTerms:
    """Forces at X. `points` (N, 2) are the obstacles' nearest surface points."""
    x = np.asarray(x, dtype=float)
    goal = np.asarray(goal, dtype=float)
    points = np.asarray(points, dtype=float).reshape(-1, 2)
    attraction = k * (goal - x)
    normals, rho = _geometry(x, points, robot_radius_m, min_rho_m)
    active = rho <= rho_0_m
    base = np.where(active, 1.0 / rho - 1.0 / rho_0_m, 0.0)
    to_goal = goal - x
    rho_g = float(np.linalg.norm(to_goal))
    scale = rho_g**n if n != 0 else 1.0
    rep1 = (eta * base / rho**2 * scale)[:, None] * normals
    if n == 0 or rho_g < 1e-12:
        rep2 = np.zeros_like(rep1)
    else:
        rep2 = (0.5 * n * eta * base**2 * rho_g ** (n - 1))[:, None] * (to_goal / rho_g)[None, :]
    return FieldTerms(attraction, rep1, rep2, normals, rho, active)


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
    """F_rep1 turned tangent to each obstacle's circle of influence, same magnitude.

    Of the two tangents +-rot90(n_i) the one with t . F_att >= 0 is taken (at most 90 deg
    from attraction). Ties (t . F_att = 0: robot, obstacle and goal collinear) follow
    `tie_rule`: a fixed sense ('ccw'/'cw', the paper's Fig. 4), or 'hysteresis', which keeps
    each obstacle's previous side until it opposes attraction by more than `hysteresis`
    (as a fraction of |t||F_att|). `turn_when='opposing'` turns only obstacles whose radial
    F_rep1 makes more than 90 deg with F_att. Inside `safety_distance_m` of the grown
    obstacle a radial part is mixed back in, growing to equal weight at contact.
    Returns the new F_rep1 (N, 2) and the side taken per obstacle (+1 ccw, -1 cw, 0 radial).
    """
    if turn_when not in TURN_RULES:
        raise ValueError(f"turn_when must be one of {TURN_RULES}, got {turn_when!r}")
    if tie_rule not in TIE_RULES:
        raise ValueError(f"tie_rule must be one of {TIE_RULES}, got {tie_rule!r}")
    magnitude = np.linalg.norm(terms.rep1, axis=1)
    ccw = rot90(terms.normals)
    f_att = terms.attraction
    scale = float(np.linalg.norm(f_att))
    dot = ccw @ f_att / scale if scale > 0 else np.zeros(len(ccw))  # cos of the angle with ccw
    tie = np.abs(dot) < 1e-9
    side = np.where(dot > 0, 1.0, -1.0)
    if tie_rule == "ccw":
        side = np.where(tie, 1.0, side)
    elif tie_rule == "cw":
        side = np.where(tie, -1.0, side)
    else:
        prev = previous_sides if previous_sides is not None and len(previous_sides) == len(side) else None
        if prev is not None:
            keep = (prev != 0) & (prev * dot >= -hysteresis)
            side = np.where(keep, prev, np.where(tie, 1.0, side))
        else:
            side = np.where(tie, 1.0, side)
    turn = terms.active.copy()
    if turn_when == "opposing":
        radial_dot = terms.normals @ f_att
        turn &= radial_dot < 0
    direction = side[:, None] * ccw
    if safety_distance_m > 0:
        w = np.clip((safety_distance_m - terms.rho) / safety_distance_m, 0.0, 1.0)[:, None]
        mixed = direction + w * terms.normals
        direction = mixed / np.linalg.norm(mixed, axis=1, keepdims=True)
    rep1 = np.where(turn[:, None], magnitude[:, None] * direction, terms.rep1)
    return rep1, np.where(turn, side, 0.0)
