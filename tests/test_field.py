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


# --- The fast field against the formulas as they were --------------------------------------------------------------
# _ref_* are verbatim copies of planners/field.py's field_terms and tangential_rep1, and of TangentialApf's force and
# _match_previous_sides, before they were made fast; the fast ones must give the same numbers (to 1e-12; in fact to
# the last bit) and the same sides.


def _ref_geometry(x, points, robot_radius_m, min_rho_m):
    diff = x[None, :] - points
    dist = np.linalg.norm(diff, axis=1)
    safe = np.where(dist > 1e-12, dist, 1.0)
    normals = np.where(dist[:, None] > 1e-12, diff / safe[:, None], np.array([1.0, 0.0]))
    rho = np.maximum(dist - robot_radius_m, min_rho_m)
    return normals, rho


def _ref_field_terms(x, goal, points, *, k, eta, rho_0_m, n, robot_radius_m, min_rho_m):
    from planners.field import FieldTerms

    x = np.asarray(x, dtype=float)
    goal = np.asarray(goal, dtype=float)
    points = np.asarray(points, dtype=float).reshape(-1, 2)
    attraction = k * (goal - x)
    normals, rho = _ref_geometry(x, points, robot_radius_m, min_rho_m)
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


def _ref_tangential_rep1(terms, *, turn_when, tie_rule, previous_sides, hysteresis, safety_distance_m):
    magnitude = np.linalg.norm(terms.rep1, axis=1)
    ccw = rot90(terms.normals)
    f_att = terms.attraction
    scale = float(np.linalg.norm(f_att))
    dot = ccw @ f_att / scale if scale > 0 else np.zeros(len(ccw))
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
        turn &= terms.normals @ f_att < 0
    direction = side[:, None] * ccw
    if safety_distance_m > 0:
        w = np.clip((safety_distance_m - terms.rho) / safety_distance_m, 0.0, 1.0)[:, None]
        mixed = direction + w * terms.normals
        direction = mixed / np.linalg.norm(mixed, axis=1, keepdims=True)
    rep1 = np.where(turn[:, None], magnitude[:, None] * direction, terms.rep1)
    return rep1, np.where(turn, side, 0.0)


class _RefTangentialApf(TangentialApf):
    def force(self, obs):
        p = self.params
        terms = _ref_field_terms(obs.position_m, np.asarray(self.task.goal_m), obs.obstacle_points_m, k=p.k, eta=p.eta,
                                 rho_0_m=p.rho_0_m, n=p.n, robot_radius_m=self.task.robot.footprint_radius_m,
                                 min_rho_m=p.min_rho_m)
        previous = self._match_previous_sides(obs.obstacle_points_m) if p.tie_rule == "hysteresis" else None
        rep1, sides = _ref_tangential_rep1(terms, turn_when=p.turn_when, tie_rule=p.tie_rule, previous_sides=previous,
                                           hysteresis=p.hysteresis, safety_distance_m=p.safety_distance_m)
        self._sides, self._previous_points = sides, np.array(obs.obstacle_points_m, dtype=float).reshape(-1, 2)
        return terms.total(rep1), {"terms": terms, "rep1_tangential": rep1, "sides": sides}

    def _match_previous_sides(self, points, rows=None):
        if self._previous_points is None or self._sides is None or len(self._previous_points) == 0:
            return None
        points = np.asarray(points, dtype=float).reshape(-1, 2)
        previous = self._previous_points
        d2 = (np.einsum("ij,ij->i", points, points)[:, None] + np.einsum("ij,ij->i", previous, previous)[None, :]
              - 2.0 * points @ previous.T)
        nearest = np.argmin(d2, axis=1)
        return np.where(d2[np.arange(len(points)), nearest] < 0.25, self._sides[nearest], 0.0)


TERM_FIELDS = ("attraction", "rep1", "rep2", "normals", "rho", "active")


def _awkward_points(rng, x, goal, count):
    """Obstacle points about X: some on X, inside the robot, on the line to the goal (ties), near rho_0's edge."""
    points = x + rng.normal(0, float(rng.choice([0.6, 1.5, 4.0])), size=(count, 2))
    if count:
        u = (goal - x) / max(np.linalg.norm(goal - x), 1e-12)
        picks = rng.choice(count, size=min(count, 6), replace=False)
        points[picks[0]] = x  # zero distance
        if len(picks) > 1:
            points[picks[1]] = x + 0.1 * rng.normal(size=2)  # inside the robot's radius
        if len(picks) > 2:
            points[picks[2]] = x + rng.uniform(0.4, 1.5) * u  # collinear with the goal, ahead
        if len(picks) > 3:
            points[picks[3]] = x - rng.uniform(0.4, 1.5) * u  # collinear, behind
        if len(picks) > 4:
            points[picks[4]] = x + (FIELD["robot_radius_m"] + FIELD["rho_0_m"]) * np.array([0.6, 0.8])  # rho = rho_0
        if len(picks) > 5:
            points[picks[5]] = x + 1.0 * u + 1e-12 * np.array([-u[1], u[0]])  # a near tie
    return points


def _assert_terms_equal(ours, reference):
    for name in TERM_FIELDS:
        assert np.array_equal(getattr(ours, name), getattr(reference, name)), name


@pytest.mark.parametrize("n", [0.0, 1.0, 2.0, 2.5])
def test_field_terms_match_the_formulas_as_they_were(n):
    rng = np.random.default_rng(20)
    for trial in range(200):
        goal = np.array([6.0, 1.0]) if trial % 9 else np.zeros(2)  # and the robot on the goal
        x = rng.uniform(-1, 7, size=2) if trial % 9 else np.zeros(2)
        points = _awkward_points(rng, x, goal, int(rng.integers(0, 60)))
        _assert_terms_equal(field_terms(x, goal, points, n=n, **FIELD), _ref_field_terms(x, goal, points, n=n, **FIELD))


@pytest.mark.parametrize("turn_when", ["always", "opposing"])
@pytest.mark.parametrize("tie_rule", ["ccw", "cw", "hysteresis"])
@pytest.mark.parametrize("safety_distance_m", [0.0, 0.25])
def test_tangential_rep1_and_force_match_the_formulas_as_they_were(turn_when, tie_rule, safety_distance_m):
    from planners.field import tangential_force

    rng = np.random.default_rng(21)
    kw = dict(turn_when=turn_when, tie_rule=tie_rule, hysteresis=0.17, safety_distance_m=safety_distance_m)
    for trial in range(150):
        goal = np.array([6.0, 1.0])
        x = rng.uniform(-1, 7, size=2)
        count = int(rng.choice([0, 1, 5, 30, 120]))  # 120 obstacles near: the array path
        points = _awkward_points(rng, x, goal, count)
        previous = rng.choice([-1.0, 0.0, 1.0], size=count) if trial % 3 else None
        terms = field_terms(x, goal, points, n=2.0, **FIELD)
        reference = _ref_field_terms(x, goal, points, n=2.0, **FIELD)
        turned, sides = tangential_rep1(terms, previous_sides=previous, **kw)
        ref_turned, ref_sides = _ref_tangential_rep1(reference, previous_sides=previous, **kw)
        assert np.array_equal(turned, ref_turned) and np.array_equal(sides, ref_sides)
        for fresh in (True, False):  # terms unread (one obstacle at a time) and read (the array path)
            terms = field_terms(x, goal, points, n=2.0, **FIELD)
            if not fresh:
                _ = terms.rep1
            total, turned, sides = tangential_force(
                terms, previous_sides=None if previous is None else (lambda rows, p=previous: p), **kw)
            assert np.array_equal(sides, ref_sides)
            scale = 1.0 + np.abs(ref_turned).sum() + np.abs(reference.rep2).sum()
            assert np.allclose(turned, ref_turned, rtol=0, atol=1e-12 * scale)
            assert np.allclose(total, reference.total(ref_turned), rtol=0, atol=1e-12 * scale)


@pytest.mark.parametrize("params", [
    dict(), dict(tie_rule="ccw"), dict(tie_rule="cw"), dict(turn_when="opposing"), dict(safety_distance_m=0.3),
    dict(n=0.0), dict(hysteresis=0.0), dict(hysteresis=0.6, safety_distance_m=0.2, turn_when="opposing"),
])
def test_tangential_planner_matches_the_planner_as_it_was_over_episodes(params):
    """Moving robot, jittering obstacle points (ties crossed back and forth), sides carried over by hysteresis."""
    rng = np.random.default_rng(22)
    task = Task((0, 0), (10, 0), (-5, -5, 15, 5), 0.3, RobotLimits(0.3, 1.0, 1.0), seed=0)
    for episode in range(6):
        count = int(rng.choice([0, 3, 20, 100]))
        base = rng.uniform([-1, -3], [11, 3], size=(count, 2))
        if count:
            base[: count // 4, 1] = 0.0  # on the robot's line to the goal
        ours, reference = TangentialApf(TangentialParams(safety="off", **params)), \
            _RefTangentialApf(TangentialParams(safety="off", **params))
        ours.reset(task)
        reference.reset(task)
        for step in range(60):
            x = np.array([0.15 * step, 0.02 * np.sin(step)])
            jitter = rng.normal(0, 0.01 if step % 5 else 0.3, size=(count, 2))
            points = base + jitter
            if count and step % 7 == 0:
                points[-1] = x  # on the robot
            if count and step % 11 == 3:
                points = points[rng.permutation(count)[: max(count - 2, 0)]]  # obstacles dropped and reordered
            obs = Observation(x, 0.0, 0.1 * step, points)
            force, info = ours.force(obs)
            ref_force, ref_info = reference.force(obs)
            assert np.array_equal(info["sides"], ref_info["sides"]), (episode, step)
            scale = 1.0 + np.abs(ref_info["rep1_tangential"]).sum() + np.abs(ref_info["terms"].rep2).sum()
            assert np.allclose(force, ref_force, rtol=0, atol=1e-12 * scale), (episode, step)
            assert np.allclose(info["rep1_tangential"], ref_info["rep1_tangential"], rtol=0, atol=1e-12 * scale)
            _assert_terms_equal(info["terms"], ref_info["terms"])


@pytest.mark.parametrize("planner_type, turned", [("apf", False), ("apf-improved", False), ("apf-tangential", True)])
def test_the_overlay_forces_add_up_to_the_direction_the_planner_moves(planner_type, turned):
    from planners.apf import ApfParams as ClassicParams
    from planners.apf import ClassicApf, ImprovedApf, ImprovedParams

    build = {"apf": (ClassicApf, ClassicParams), "apf-improved": (ImprovedApf, ImprovedParams),
             "apf-tangential": (TangentialApf, TangentialParams)}[planner_type]
    planner = build[0](build[1](safety="off"))
    task = Task((0, 0), (10, 0), (-5, -5, 15, 5), 0.3, RobotLimits(0.3, 1.0, 1.0), seed=0)
    planner.reset(task)
    assert planner.overlay() == {}  # nothing before the first step
    points = np.array([[2.0, 0.3], [1.5, -1.2]])
    command = planner.act(Observation(np.array([0.5, 0.0]), 0.0, 0.0, points))
    drawn = planner.overlay()
    attraction, radial, tangential, resultant = drawn["forces"]
    terms = planner.terms(np.array([0.5, 0.0]), points)
    assert np.allclose(attraction, terms.attraction) and np.allclose(radial, terms.rep1.sum(axis=0))
    assert np.allclose(drawn["force_origin"], [[0.5, 0.0]])
    assert (np.linalg.norm(tangential) > 0) == turned
    if turned:  # the turned repulsion is perpendicular to the radial one, obstacle by obstacle
        assert np.allclose(resultant, attraction + terms.rep2.sum(axis=0) + tangential)
    else:
        assert np.allclose(resultant, terms.total())
    assert np.allclose(resultant / np.linalg.norm(resultant), command.direction)


def test_loading_the_kernels_leaves_nothing_to_compile_at_the_first_field():
    """A process pays for the compiled loops once, in load_kernels (bench reports it apart), not in a step."""
    from planners.field import _kernels, load_kernels

    load_kernels()
    before = {name: len(getattr(_kernels(), name).signatures) for name in ("obstacle_terms", "sides", "turned")}
    planner = TangentialApf(TangentialParams(safety="off", safety_distance_m=0.2))
    planner.reset(Task((0, 0), (10, 0), (-5, -5, 15, 5), 0.3, RobotLimits(0.3, 1.0, 1.0), seed=0))
    planner.act(Observation(np.array([0.5, 0.0]), 0.0, 0.0, POINTS))
    after = {name: len(getattr(_kernels(), name).signatures) for name in ("obstacle_terms", "sides", "turned")}
    assert after == before == {"obstacle_terms": 1, "sides": 1, "turned": 1}
