"""`pybullet-true-movers`: the physics of `pybullet` with a perfect tracker in place of the estimate's movers."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from planners.base import LOCAL_RADIUS_M, Command
from planners.geometry import nearest_point, signed_distance
from testbed.episode.envs import PhysicsEnv, TrueMoversEnv
from testbed.episode.runner import run_episode
from testbed.scenario.robots import get_robot
from testbed.scenario.shapes import shapes_at
from testbed.scenario.world import load_world

STAND = Command(np.zeros(2), 0.0, 0.0)
CROSSING = Path(__file__).parent / "data" / "crossing_movers.yaml"


def _stood(env, steps):
    obs, _ = env.reset(0)
    for _ in range(steps):
        obs = env.step(STAND).observation
    return obs


def test_every_mover_is_given_where_it_is_with_its_velocity_and_disc():
    world = load_world(CROSSING)
    env = TrueMoversEnv(world, get_robot("compact"))
    try:
        obs = _stood(env, 20)  # 1 s
        movers = obs.movers
        assert movers is not None and obs.time_s == pytest.approx(1.0)
        # The world's movers in order: the spline cylinder (r 0.4), the box (0.6 x 0.8, at 1.1, -0.7 m/s from
        # (-3, 3)) and the cylinder on its waypoints (r 0.3, 1.5 m/s from (-2, -4) towards (-2, 4)).
        spline = world.obstacle_xy(1, 1.0)
        assert movers.disc_centres_m == pytest.approx(np.array([spline, (-3 + 1.1, 3 - 0.7), (-2, -4 + 1.5)]),
                                                      abs=1e-9)
        assert movers.disc_radii_m == pytest.approx([0.4, 0.5, 0.3])
        assert movers.disc_velocities_m_s[1:] == pytest.approx(np.array([(1.1, -0.7), (0.0, 1.5)]), abs=1e-9)
        assert movers.disc_velocities_m_s[0] == pytest.approx(world.motions[1].velocity(1.0))
        # ... and the same as the tracks the planner is told of, each classed moving.
        tracks = obs.tracks
        assert np.array_equal(tracks.positions_m, movers.disc_centres_m) and tracks.moving.all()
        assert np.array_equal(tracks.velocities_m_s, movers.disc_velocities_m_s)
        assert np.array_equal(tracks.radii_m, movers.disc_radii_m)
    finally:
        env.close()


def test_the_movers_points_are_on_their_true_surfaces():
    world = load_world(CROSSING)
    env = TrueMoversEnv(world, get_robot("compact"))
    try:
        obs = _stood(env, 20)
        shapes = [shapes_at(world, obs.time_s)[i] for i in world.movers]
        movers = obs.movers
        local = movers.surface_m
        assert len(local) and np.all(np.linalg.norm(local - obs.position_m, axis=1) <= LOCAL_RADIUS_M)
        assert np.min([np.abs(signed_distance(s, local)) for s in shapes], axis=0).max() < 1e-9
        assert np.array_equal(obs.surface_points_m[-len(local):], local)
        # Each point moves with its own mover.
        owner = np.argmin([np.abs(signed_distance(s, local)) for s in shapes], axis=0)
        assert np.array_equal(movers.surface_velocity_m_s, movers.disc_velocities_m_s[owner])
        # Each mover's nearest point: the last rows of the obstacle points, in the movers' order.
        nearest = np.array([nearest_point(s, obs.position_m) for s in shapes])
        assert obs.obstacle_points_m[-len(shapes):] == pytest.approx(nearest, abs=1e-12)
    finally:
        env.close()


@pytest.mark.parametrize("model, clean", [(TrueMoversEnv, True), (PhysicsEnv, False)])
def test_no_mover_is_smeared_into_the_static_map(model, clean):
    world = load_world(CROSSING)
    env = model(world, get_robot("compact"))
    try:
        _stood(env, 40)
        static = env.map.surface_points()
        box = shapes_at(world, 0.0)[0]  # the one obstacle that stands still
        off_the_box = np.abs(signed_distance(box, static)) > 0.1
        assert off_the_box.any() != clean  # the estimate's tracker takes a second or more to class a mover
    finally:
        env.close()


STATIC = """\
name: static
bounds: [-2, -3, 6, 3]
start: [0, 0]
goal: [4, 0]
obstacles:
  - {type: cylinder, xy: [2, 0.2], radius: 0.3}
"""


def test_a_static_world_runs_as_in_pybullet(tmp_path):
    path = tmp_path / "static.yaml"
    path.write_text(STATIC)
    world = load_world(path)
    rows = [run_episode(world, "apf-tangential", robot="compact", seed=1, model=m) for m in
            ("pybullet", "pybullet-true-movers")]
    assert rows[0].outcome == "goal"
    assert np.array_equal(rows[0].trajectory, rows[1].trajectory)
    env = TrueMoversEnv(world, get_robot("compact"))
    try:
        obs = _stood(env, 3)
        assert obs.movers is None and not len(obs.tracks.radii_m)
    finally:
        env.close()


def test_the_gym_env_tells_of_the_true_movers():
    import gymnasium

    import testbed.gym  # noqa: F401 - registers the environment

    world = load_world(CROSSING)
    env = gymnasium.make("testbed/Navigate-v0", world=world, robot="compact", model="pybullet-true-movers", tracks=3)
    try:
        obs, _ = env.reset(seed=0)
        assert obs["track_mask"].tolist() == [1, 1, 1]
        inner = env.unwrapped._inner
        x, y = inner.sim.pose().xy
        yaw = inner.sim.pose().yaw
        truth = np.array([world.obstacle_xy(i, 0.0) for i in world.movers]) - (x, y)
        in_robot_frame = truth @ np.array([[np.cos(yaw), -np.sin(yaw)], [np.sin(yaw), np.cos(yaw)]])
        got = obs["tracks"][:, :2]
        assert sorted(map(tuple, np.round(got, 4))) == sorted(map(tuple, np.round(in_robot_frame, 4)))
    finally:
        env.close()
