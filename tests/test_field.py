"""The potential fields against finite differences, and the tangential turn's defining properties."""

from __future__ import annotations

import numpy as np
import pytest

from planners.apf import TangentialApf, TangentialParams
from planners.base import Observation, RobotLimits, Task
from planners.field import field_terms, potential, rot90, tangential_rep1

GOAL = np.array([6.0, 1.0])
POINTS = np.array([[2.0, 1.5], [3.5, -0.5], [5.0, 2.2], [1.0, -1.0]])
FIELD = dict(k=1.3, eta=0.7, rho_0_m=1.5, robot_radius_m=0.3, min_rho_m=0.02)


def _random_points(rng, count):
    """Points where every obstacle is either well inside its influence or outside it, not clamped."""
    out = []
    while len(out) < count:
        x = rng.uniform([-1, -2], [7, 4])
        rho = np.linalg.norm(POINTS - x, axis=1) - FIELD["robot_radius_m"]
        if np.all(rho > 0.15) and np.all(np.abs(rho - FIELD["rho_0_m"]) > 1e-3) and np.any(rho < FIELD["rho_0_m"]):
            out.append(x)
    return out


@pytest.mark.parametrize("n", [0.0, 0.5, 1.0, 2.0, 3.0])
def test_force_is_the_negative_gradient_of_the_potential(n):
    rng = np.random.default_rng(11)
    h = 1e-6
    for x in _random_points(rng, 25):
        force = field_terms(x, GOAL, POINTS, n=n, **FIELD).total()
        grad = np.array([
            (potential(x + h * e, GOAL, POINTS, n=n, **FIELD) - potential(x - h * e, GOAL, POINTS, n=n, **FIELD)) / (2 * h)
            for e in np.eye(2)
        ])
        assert force == pytest.approx(-grad, rel=1e-5, abs=1e-6)


def test_n_zero_is_the_classic_field_by_hand():
    x = np.array([2.0, 0.2])
    terms = field_terms(x, GOAL, POINTS[:1], n=0.0, **FIELD)
    d = np.linalg.norm(x - POINTS[0])
    rho = d - 0.3
    expected_rep = 0.7 * (1 / rho - 1 / 1.5) / rho**2 * (x - POINTS[0]) / d  # Khatib, eq. 7
    assert terms.attraction == pytest.approx(1.3 * (GOAL - x))
    assert terms.rep1[0] == pytest.approx(expected_rep)
    assert np.all(terms.rep2 == 0)


def test_improved_repulsion_vanishes_at_the_goal_for_n_above_one():
    near_goal = GOAL + np.array([1e-4, 0.0])
    obstacle = np.array([[6.9, 1.0]])  # goal inside the influence (GNRON)
    classic = field_terms(near_goal, GOAL, obstacle, n=0.0, **FIELD)
    improved = field_terms(near_goal, GOAL, obstacle, n=2.0, **FIELD)
    assert np.linalg.norm(classic.rep1) > 1.0  # classic: repulsion at the goal, the minimum is elsewhere
    assert np.linalg.norm(improved.rep1 + improved.rep2) < 1e-3


def _terms_at(x):
    return field_terms(x, GOAL, POINTS, n=2.0, **FIELD)


@pytest.mark.parametrize("tie_rule", ["ccw", "cw", "hysteresis"])
def test_tangential_rep1_is_perpendicular_same_magnitude_and_within_90_deg(tie_rule):
    rng = np.random.default_rng(12)
    for x in _random_points(rng, 40):
        terms = _terms_at(x)
        turned, sides = tangential_rep1(terms, turn_when="always", tie_rule=tie_rule, previous_sides=None,
                                        hysteresis=0.17, safety_distance_m=0.0)
        for i in np.flatnonzero(terms.active):
            assert np.linalg.norm(turned[i]) == pytest.approx(np.linalg.norm(terms.rep1[i]))
            assert turned[i] @ terms.rep1[i] == pytest.approx(0.0, abs=1e-9 * np.linalg.norm(terms.rep1[i]) ** 2)
            assert turned[i] @ terms.attraction >= -1e-12  # at most 90 deg from attraction
        assert np.all(turned[~terms.active] == 0)


def test_tie_rule_is_deterministic_on_the_collinear_case():
    # Robot, obstacle and goal on the x axis (paper Fig. 1b): both tangents make exactly 90 deg.
    x, goal, point = np.array([0.0, 0.0]), np.array([10.0, 0.0]), np.array([[1.0, 0.0]])
    terms = field_terms(x, goal, point, n=2.0, **FIELD)
    for rule, expected_y in (("ccw", -1.0), ("cw", 1.0), ("hysteresis", -1.0)):
        turned, _ = tangential_rep1(terms, turn_when="always", tie_rule=rule, previous_sides=None,
                                    hysteresis=0.17, safety_distance_m=0.0)
        # n = (-1, 0); ccw of n is (0, -1).
        assert np.sign(turned[0, 1]) == expected_y
        again, _ = tangential_rep1(terms, turn_when="always", tie_rule=rule, previous_sides=None,
                                   hysteresis=0.17, safety_distance_m=0.0)
        assert np.array_equal(turned, again)


def test_hysteresis_keeps_the_side_across_a_near_tie():
    task = Task((0, 0), (10, 0), (-5, -5, 15, 5), 0.3, RobotLimits(0.3, 1.0, 1.0), seed=0)
    planner = TangentialApf(TangentialParams(k=1.0, eta=1.0, n=2.0))
    planner.reset(task)
    sides = []
    for y in (0.01, -0.01, 0.01, -0.01):  # the obstacle's nearest point jitters across the line
        obs = Observation(np.array([0.0, 0.0]), 0.0, 0.0, np.array([[1.2, y]]))
        sides.append(planner.act(obs).info["sides"][0])
    assert len(set(sides)) == 1
    fixed = TangentialApf(TangentialParams(k=1.0, eta=1.0, n=2.0, tie_rule="ccw"))
    fixed.reset(task)
    flips = {fixed.act(Observation(np.zeros(2), 0.0, 0.0, np.array([[1.2, y]]))).info["sides"][0] for y in (0.01, -0.01)}
    assert flips == {1.0, -1.0}  # without hysteresis the side follows the jitter


def test_opposing_rule_turns_only_obstacles_ahead():
    x = np.array([3.0, 0.0])
    goal = np.array([10.0, 0.0])
    points = np.array([[3.6, 0.0], [2.4, 0.0]])  # one ahead (radial push opposes attraction), one behind
    terms = field_terms(x, goal, points, n=2.0, **FIELD)
    turned, sides = tangential_rep1(terms, turn_when="opposing", tie_rule="ccw", previous_sides=None,
                                    hysteresis=0.17, safety_distance_m=0.0)
    assert sides[0] != 0 and sides[1] == 0
    assert np.array_equal(turned[1], terms.rep1[1])


def test_safety_distance_mixes_a_radial_push_back_in():
    x = np.array([0.0, 0.0])
    terms = field_terms(x, np.array([10.0, 0.0]), np.array([[0.4, 0.0]]), n=2.0, **FIELD)  # rho = 0.1
    plain, _ = tangential_rep1(terms, turn_when="always", tie_rule="ccw", previous_sides=None,
                               hysteresis=0.17, safety_distance_m=0.0)
    guarded, _ = tangential_rep1(terms, turn_when="always", tie_rule="ccw", previous_sides=None,
                                 hysteresis=0.17, safety_distance_m=0.2)
    radial = terms.normals[0]
    assert plain[0] @ radial == pytest.approx(0.0, abs=1e-9)
    assert guarded[0] @ radial > 0.3 * np.linalg.norm(guarded[0])  # half-way in: w = 0.5
    assert np.linalg.norm(guarded[0]) == pytest.approx(np.linalg.norm(plain[0]))


def test_rot90_is_counter_clockwise():
    assert np.array_equal(rot90(np.array([1.0, 0.0])), np.array([0.0, 1.0]))
