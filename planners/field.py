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
    rep1, normals, f_att = terms.rep1, terms.normals, terms.attraction
    count = len(normals)
    r1x, r1y = rep1[:, 0], rep1[:, 1]
    magnitude = np.sqrt(r1x * r1x + r1y * r1y)  # as np.linalg.norm(rep1, axis=1)
    ccw = np.empty((count, 2))  # rot90(normals)
    np.negative(normals[:, 1], out=ccw[:, 0])
    ccw[:, 1] = normals[:, 0]
    scale = float(np.sqrt(f_att.dot(f_att)))  # as np.linalg.norm
    dot = ccw @ f_att / scale if scale > 0 else np.zeros(count)  # cos of the angle with ccw
    # The tangent within 90 deg of attraction; a tie (|dot| < 1e-9) takes ccw, or cw under tie_rule 'cw'.
    side = np.where(dot >= 1e-9, 1.0, -1.0) if tie_rule == "cw" else np.where(dot > -1e-9, 1.0, -1.0)
    if tie_rule == "hysteresis" and previous_sides is not None and len(previous_sides) == count:
        prev = np.asarray(previous_sides)
        side = np.where((prev != 0) & (prev * dot >= -hysteresis), prev, side)
    turn = terms.active
    if turn_when == "opposing":
        turn = turn & (normals @ f_att < 0)
    if safety_distance_m > 0:
        direction = side[:, None] * ccw
        w = np.clip((safety_distance_m - terms.rho) / safety_distance_m, 0.0, 1.0)[:, None]
        mixed = direction + w * normals
        direction = mixed / np.linalg.norm(mixed, axis=1, keepdims=True)
        turned = magnitude[:, None] * direction
    else:  # |F_rep1| side rot90(n): side is +-1, so the products round as |F_rep1| (side rot90(n))
        along = magnitude * side
        turned = np.empty((count, 2))
        np.multiply(along, ccw[:, 0], out=turned[:, 0])
        np.multiply(along, ccw[:, 1], out=turned[:, 1])
    if np.count_nonzero(turn) < count:
        turned = np.where(turn[:, None], turned, rep1)
    return turned, np.where(turn, side, 0.0)


# Above this many obstacles near rho_0, tangential_force takes the array path (tangential_rep1).
_ROW_BY_ROW_LIMIT = 48

PreviousSides = Callable[[np.ndarray], "np.ndarray | None"]


def tangential_force(terms: FieldTerms, *, turn_when: str, tie_rule: str, previous_sides: PreviousSides | None,
                     hysteresis: float, safety_distance_m: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """tangential_rep1 and FieldTerms.total in one pass: (resultant force, turned F_rep1, sides).

    `previous_sides(rows)` (tie_rule 'hysteresis') gives an (N,) array holding the previous side of
    the obstacles at the indices `rows` (its other entries are not read), or None. Previous sides
    are +-1 or 0, so it is asked only about turned obstacles within `hysteresis` of a tie: for the
    others no previous side changes the side taken.

    For terms from field_terms, only the obstacles inside rho_0 are worked on, one by one, in the
    arithmetic of field_terms, tangential_rep1 and FieldTerms.total (the sums in row order, as numpy
    sums the rows of an (N, 2) array), so the results are ``terms.total(tangential_rep1(terms, ...)[0])``
    to the last bit, but for the cosine with F_att, which the BLAS product there may round
    differently: a side can differ only where that cosine is within a rounding of a tie's or the
    hysteresis' threshold. With many obstacles that near, or other terms, it is tangential_rep1 and
    FieldTerms.total.
    """
    if turn_when not in TURN_RULES:
        raise ValueError(f"turn_when must be one of {TURN_RULES}, got {turn_when!r}")
    if tie_rule not in TIE_RULES:
        raise ValueError(f"tie_rule must be one of {TIE_RULES}, got {tie_rule!r}")
    inputs = terms.__dict__.get("_inputs") if isinstance(terms, _PendingTerms) else None
    if inputs is not None:
        x, points, rho_0_m, robot_radius_m = inputs[0], inputs[2], inputs[5], inputs[7]
        # Obstacles that may be inside rho_0: |X - P_i|^2 within a margin of (rho_0 + r)^2, from
        # field_terms' X - P_i and its squared length before the square root.
        diff = x - points
        square = diff * diff
        d2 = square[:, 0] + square[:, 1]
        reach = (rho_0_m + robot_radius_m) * (1 + 1e-9) + 1e-9
        near = (d2 <= reach * reach).nonzero()[0]
        if len(near) <= _ROW_BY_ROW_LIMIT:
            return _tangential_rows(inputs, near.tolist(), diff.take(near, axis=0).tolist(), d2.take(near).tolist(),
                                    turn_when, tie_rule, previous_sides, hysteresis, safety_distance_m)
    wanted = terms.active if turn_when == "always" else terms.active & (terms.normals @ terms.attraction < 0)
    previous = previous_sides(wanted.nonzero()[0]) if previous_sides is not None and tie_rule == "hysteresis" else None
    turned, sides = tangential_rep1(terms, turn_when=turn_when, tie_rule=tie_rule, previous_sides=previous,
                                    hysteresis=hysteresis, safety_distance_m=safety_distance_m)
    return terms.total(turned), turned, sides


def _tangential_rows(inputs: tuple[Any, ...], near: list[int], offsets: list[list[float]], d2: list[float],
                     turn_when: str, tie_rule: str, previous_sides: PreviousSides | None, hysteresis: float,
                     safety_distance_m: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """tangential_force on the obstacles `near` (a superset of those inside rho_0), given X - P_i and |X - P_i|^2."""
    x, goal, points, k, eta, rho_0_m, n, robot_radius_m, min_rho_m = inputs
    count = len(points)
    to_goal = goal - x
    attraction = k * to_goal
    (tx, ty), (ax, ay) = to_goal.tolist(), attraction.tolist()
    rho_g = math.sqrt(to_goal.dot(to_goal))  # as _field_arrays and tangential_rep1 (a BLAS dot)
    f_scale = math.sqrt(attraction.dot(attraction))
    scale = rho_g**n if n != 0 else 1.0
    with_rep2 = not (n == 0 or rho_g < 1e-12)
    ux = uy = coef = grow = 0.0
    if with_rep2:
        ux, uy, coef, grow = tx / rho_g, ty / rho_g, 0.5 * n * eta, rho_g ** (n - 1)
    inv_rho_0 = 1.0 / rho_0_m
    sqrt = math.sqrt
    opposing, cw, hold, guard = turn_when == "opposing", tie_rule == "cw", tie_rule == "hysteresis", safety_distance_m
    turned_array, sides_array = np.zeros((count, 2)), np.zeros(count)
    if count == 0:
        return np.array([(ax + 0.0) + 0.0, (ay + 0.0) + 0.0]), turned_array, sides_array
    turned = turned_array.data.cast("B").cast("d")  # written element by element, row-major
    sides = sides_array.data.cast("B").cast("d")
    rows: list[int] = []
    maybe: list[tuple[int, float, float, float, float, float]] = []  # a previous side may change these
    s1x = s1y = s2x = s2y = 0.0
    for row, (dx, dy), dd in zip(near, offsets, d2):
        dist = sqrt(dd)
        rho = dist - robot_radius_m
        if rho < min_rho_m:
            rho = min_rho_m
        if not rho <= rho_0_m:
            continue
        if dist > 1e-12:
            nx = dx / dist
            ny = dy / dist
        else:
            nx, ny = 1.0, 0.0
        base = 1.0 / rho - inv_rho_0
        c1 = eta * base / (rho * rho) * scale
        fx = c1 * nx  # F_rep1, radial
        fy = c1 * ny
        if with_rep2:
            c2 = coef * (base * base) * grow
            s2x += c2 * ux
            s2y += c2 * uy
        if not opposing or nx * ax + ny * ay < 0:  # turned
            magnitude = sqrt(fx * fx + fy * fy)
            dot = (-ny * ax + nx * ay) / f_scale if f_scale > 0 else 0.0  # cos of the angle with ccw
            if cw:
                side = 1.0 if dot >= 1e-9 else -1.0
            else:
                side = 1.0 if dot > -1e-9 else -1.0
            if hold and side * dot <= hysteresis:
                maybe.append((row, rho, nx, ny, magnitude, dot))
            if guard > 0:
                fx, fy = _guarded(side, rho, nx, ny, magnitude, guard)
            else:
                fx = magnitude * (side * -ny)
                fy = magnitude * (side * nx)
            sides[row] = side
        at = row + row
        turned[at] = fx
        turned[at + 1] = fy
        rows.append(row)
        s1x += fx
        s1y += fy
    if maybe and previous_sides is not None:
        previous = previous_sides(np.array([m[0] for m in maybe]))
        if previous is not None and len(previous) == count:
            changed = False
            for row, rho, nx, ny, magnitude, dot in maybe:
                p = float(previous[row])
                if p != 0 and p * dot >= -hysteresis and p != sides[row]:
                    if guard > 0:
                        fx, fy = _guarded(p, rho, nx, ny, magnitude, guard)
                    else:
                        fx, fy = magnitude * (p * -ny), magnitude * (p * nx)
                    turned[row + row], turned[row + row + 1] = fx, fy
                    sides[row] = p
                    changed = True
            if changed:  # the sum again, in row order
                s1x = s1y = 0.0
                for row in rows:
                    s1x += turned[row + row]
                    s1y += turned[row + row + 1]
    return np.array([(ax + s1x) + s2x, (ay + s1y) + s2y]), turned_array, sides_array


def _guarded(side: float, rho: float, nx: float, ny: float, magnitude: float, safety_distance_m: float
             ) -> tuple[float, float]:
    """tangential_rep1's turned F_rep1 with the radial part mixed back in, for one obstacle."""
    w = min(max((safety_distance_m - rho) / safety_distance_m, 0.0), 1.0)  # np.clip
    mx, my = side * -ny + w * nx, side * nx + w * ny
    length = math.sqrt(mx * mx + my * my)
    return magnitude * (mx / length), magnitude * (my / length)
