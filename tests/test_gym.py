"""The Gymnasium environment: registered, conformant in both models, reproducible, rendered."""

from __future__ import annotations

import warnings

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import testbed.gym  # noqa: F401 - registers testbed/Navigate-v0
from testbed.errors import UsageError
from testbed.scenario.world import load_world


@pytest.mark.parametrize("model", ["pointmass", "pybullet"])
def test_check_env_passes(model):
    env = gymnasium.make("testbed/Navigate-v0", world="fig5a", robot="compact", model=model,
                         render_mode="rgb_array", lidar=model == "pybullet")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # Gymnasium's advice to normalise the (v, w) action box
        check_env(env.unwrapped, skip_render_check=False)
    env.close()


def _rollout(env, seed: int, steps: int = 30) -> list[np.ndarray]:
    """Everything observed, lidar and estimate included: the seed drives the lidar noise."""
    obs, _ = env.reset(seed=seed)
    seen = [np.concatenate([obs[k].ravel() for k in sorted(obs)])]
    action = np.array([0.8, 0.3], np.float32)
    for _ in range(steps):
        obs, reward, terminated, truncated, info = env.step(action)
        seen.append(np.concatenate([*(obs[k].ravel() for k in sorted(obs)), [reward]]))
        if terminated or truncated:
            break
    return seen


def test_reset_with_a_seed_is_reproducible_in_pybullet():
    env = gymnasium.make("testbed/Navigate-v0", world="fig5a", robot="compact", lidar=True)
    a, b, other = _rollout(env, seed=5), _rollout(env, seed=5), _rollout(env, seed=6)
    assert all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))
    assert not all(np.array_equal(x, y) for x, y in zip(a, other))  # another seed, other lidar noise
    env.close()


def test_observation_is_in_the_robot_frame_and_reward_is_progress():
    env = gymnasium.make("testbed/Navigate-v0", world="fig5a", robot="husky", model="pointmass")
    obs, _ = env.reset(seed=0)
    world = env.unwrapped.world
    yaw = world.start_yaw
    dx, dy = np.subtract(world.goal, world.start)
    ahead = np.cos(yaw) * dx + np.sin(yaw) * dy
    assert obs["goal"][0] == pytest.approx(ahead, rel=1e-5) and abs(obs["goal"][1]) < 1e-4
    assert obs["obstacle_mask"].sum() == 1  # fig5a has one obstacle, the rest is padding
    _, reward, *_ = env.step(np.array([1.0, 0.0], np.float32))
    assert reward == pytest.approx(0.2, rel=1e-6)  # straight at the goal: 0.2 m nearer in one step
    env.close()


def test_render_returns_rgb_frames():
    env = gymnasium.make("testbed/Navigate-v0", world="fig1a", model="pointmass", render_mode="rgb_array")
    env.reset(seed=0)
    frame = env.render()
    assert frame.shape == (480, 640, 3) and frame.dtype == np.uint8
    env.close()


def test_bad_arguments_are_usage_errors():
    with pytest.raises(UsageError, match="lidar=True needs"):
        gymnasium.make("testbed/Navigate-v0", model="pointmass", lidar=True)
    with pytest.raises(UsageError, match="unknown model"):
        gymnasium.make("testbed/Navigate-v0", model="gazebo")


def test_the_map_option_adds_the_known_map_or_what_the_lidar_has_marked():
    from planners.geometry import GrownSet, GrownShape
    from testbed.gym import NavigateEnv
    from testbed.scenario.shapes import mapped_shapes

    known = NavigateEnv("trap", robot="husky", model="pybullet", map="known")
    obs, _ = known.reset(seed=0)
    grid = obs["map"]
    assert grid.dtype == np.uint8 and grid.shape == known.observation_space["map"].shape
    # A cell is marked where its centre lies within half a cell diagonal of a box: check two by hand.
    x0, y0 = known.world.bounds[:2]
    at = lambda x, y: grid[int((x - x0) / 0.1), int((y - y0) / 0.1)]  # noqa: E731
    assert at(5.0, 0.0) == 1 and at(0.0, 0.0) == 0
    shapes = GrownSet([GrownShape(s, 0.0) for s in mapped_shapes(known.world)])
    assert grid.sum() > 0 and shapes.point_clearance(np.array([[5.0, 0.0]]))[0] < 0
    known.close()

    sensed = NavigateEnv("trap", robot="husky", model="pybullet", map="sensed")
    obs, _ = sensed.reset(seed=0)
    first = int(obs["map"].sum())
    assert first > 0  # the first scan's hits: the trap's inside faces
    for _ in range(20):
        obs, *_ = sensed.step(np.array([0.8, 0.0]))
    assert obs["map"].sum() > first
    # Hits lie on the boxes' faces, so their cells are the known map's, but for the range noise (1 cm) at a cell edge.
    assert np.count_nonzero(obs["map"] > grid) <= 0.05 * obs["map"].sum()
    sensed.close()
    with pytest.raises(UsageError, match="map must be one of none, known, sensed"):
        NavigateEnv("trap", map="prior")
    with pytest.raises(UsageError, match="needs a pybullet model"):
        NavigateEnv("trap", model="pointmass", map="sensed")


MOVING = """\
name: moving
bounds: [-3, -6, 12, 6]
start: [0, 0]
goal: [10, 0]
obstacles:
  - {type: cylinder, xy: [6, 3], radius: 0.5}
  - {type: cylinder, radius: 0.3, motion: {waypoints: [[4, -4], [4, 4]], speed_m_s: 1}}
"""


@pytest.mark.parametrize("model", ["pointmass", "pybullet"])
def test_a_moving_world_runs_with_its_movers_in_the_observation(tmp_path, model):
    path = tmp_path / "moving.yaml"
    path.write_text(MOVING)
    env = gymnasium.make("testbed/Navigate-v0", world=load_world(path), robot="compact", model=model,
                         render_mode="rgb_array")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        check_env(env.unwrapped, skip_render_check=False)
    obs, _ = env.reset(seed=0)
    assert obs["tracks"].shape == (8, 5) and obs["track_mask"].shape == (8,)
    for _ in range(40):
        obs, *_ = env.step(np.array([0.0, 0.0], np.float32))  # stand at the start, facing +x
    time_s = env.unwrapped._inner.time_s
    assert obs["track_mask"].tolist() == [1] + [0] * 7  # one mover; the static cylinder is no track
    # The mover, seen from the robot at the origin facing +x: at (4, -4 + t) going +y at 1 m/s.
    assert obs["tracks"][0, :2] == pytest.approx([4.0, -4.0 + time_s], abs=0.15)
    assert obs["tracks"][0, 2:4] == pytest.approx([0.0, 1.0], abs=0.2)
    assert obs["tracks"][0, 4] == pytest.approx(0.3, abs=0.05)
    env.close()
    none = gymnasium.make("testbed/Navigate-v0", world="fig5a", robot="compact", model=model)
    assert "tracks" not in none.observation_space.spaces  # a static world: the observation as before
    none.close()
