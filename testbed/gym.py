"""The testbed as a Gymnasium environment: `import testbed.gym`, then `gymnasium.make("testbed/Navigate-v0")`.

    import gymnasium
    import testbed.gym  # registers testbed/Navigate-v0

    env = gymnasium.make("testbed/Navigate-v0", world="fig5a", robot="compact", model="pybullet")
    obs, info = env.reset(seed=0)
    obs, reward, terminated, truncated, info = env.step(env.action_space.sample())

Observation (a dict, float32):
- `pose`: the robot's (x, y, yaw) in the world frame, metres and radians;
- `goal`: the goal in the robot's frame (x ahead, y to the left), metres;
- `obstacles`: the K nearest estimated obstacle points in the robot's frame, (K, 2), padded with
  zeros; `obstacle_mask`: 1 where a row is a real point. In `pybullet` these come from the online
  lidar estimate, in `pointmass` from the true obstacles (the paper's model);
- `lidar` (with `lidar=True`, `pybullet` only): the scan's ranges, the sensor's range where no hit.
- `map` (with `map="known"` or `map="sensed"`, as the planners' option): an occupancy grid over the
  world's bounds, (nx, ny) uint8, cell (i, j) covering x0 + i `map_cell_m` (0.1 m) ... in the world
  frame; 1 where an obstacle is. `known`: the world's map (obstacles marked `in_map: false` left
  out), the same at every step; `sensed` (the `pybullet` models only): the cells the lidar's hits have marked so
  far, cleared again where later rays pass, without the hits on what the estimate has seen move
  (planners.costmap.Costmap, planners.sensed.static_hits). Without it (`map="none"`, the
  default) the observation is as above.
- `tracks` (with `tracks=K`; by default 8 in a world where obstacles move, else none): the K nearest
  obstacles seen moving, (K, 5), each its centre and velocity in the robot's frame (x ahead, y to the
  left; m, m/s) and its radius, padded with zeros; `track_mask`: 1 where a row is a real one. In
  `pybullet` these are the estimate's moving tracks (testbed.sensing.tracking), in `pointmass` and
  `pybullet-true-movers` the true movers.

Action: `(v, w)`, linear m/s in [0, top speed] and angular rad/s within the robot's yaw-rate limit.
In `pybullet` the wheel motors are driven as in every episode; in `pointmass` the particle moves
by unicycle kinematics over the 0.2 m-step time.

Reward: progress towards the goal in metres each step (previous distance minus current), plus
`goal_reward` (10) on reaching the goal, minus `collision_penalty` (10) on a collision or on
leaving the bounds. `terminated` (goal, collision, out of bounds) and `truncated` (the world's
time limit) follow the testbed's own episode rules; `info["outcome"]` says which.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces

from planners.base import Command
from planners.costmap import Costmap
from planners.geometry import GrownSet, GrownShape, Shape, circumradius
from planners.sensed import static_hits
from testbed.episode.envs import Env, PhysicsEnv, PointMassEnv, in_pybullet
from testbed.episode.runner import MAX_SEED, check_model, make_env
from testbed.errors import UsageError
from testbed.scenario.library import resolve_world
from testbed.scenario.robots import RobotSpec, get_robot
from testbed.scenario.shapes import check_placement, mapped_shapes
from testbed.scenario.world import World, load_world

ENV_ID = "testbed/Navigate-v0"
GYM_MAP_MODES = ("none", "known", "sensed")  # what the observation adds of a map (planners.base.MAP_MODES)


class NavigateEnv(gymnasium.Env):
    metadata = {"render_modes": ["rgb_array"], "render_fps": 20}

    def __init__(self, world: str | World = "fig5a", robot: str = "husky", model: str = "pybullet", *,
                 nearest_obstacles: int = 16, lidar: bool = False, map: str = "none", map_cell_m: float = 0.1,
                 tracks: int | None = None, goal_reward: float = 10.0, collision_penalty: float = 10.0,
                 render_mode: str | None = None) -> None:
        check_model(model)
        if map not in GYM_MAP_MODES:
            raise UsageError(f"map must be one of {', '.join(GYM_MAP_MODES)}, got {map!r}")
        if map == "sensed" and not in_pybullet(model):
            raise UsageError("map='sensed' needs a pybullet model (the particle has no sensor)")
        if not map_cell_m > 0:
            raise UsageError(f"map_cell_m must be positive, got {map_cell_m}")
        if render_mode not in (None, "rgb_array"):
            raise UsageError(f"render_mode must be 'rgb_array' or None, got {render_mode!r}")
        if lidar and not in_pybullet(model):
            raise UsageError("lidar=True needs a pybullet model (the particle has no sensor)")
        if nearest_obstacles < 1:
            raise UsageError(f"nearest_obstacles must be at least 1, got {nearest_obstacles}")
        self.world = world if isinstance(world, World) else load_world(resolve_world(world))
        if tracks is not None and (isinstance(tracks, bool) or not isinstance(tracks, int) or tracks < 0):
            raise UsageError(f"tracks must be a whole number >= 0, got {tracks!r}")
        self.tracks = (8 if self.world.movers else 0) if tracks is None else tracks
        self.robot_spec: RobotSpec = get_robot(robot)
        check_placement(self.world, self.robot_spec.footprint_radius_m, self.robot_spec.name)
        self.model = model
        self.k = nearest_obstacles
        self.lidar = lidar
        self.goal_reward = goal_reward
        self.collision_penalty = collision_penalty
        self.render_mode = render_mode
        self._inner: Env = (make_env(self.world, self.robot_spec, model) if in_pybullet(model)
                            else PointMassEnv(self.world, self.robot_spec, kinematics="unicycle"))
        s = self.robot_spec
        self._action_low = np.array([0.0, -s.max_yaw_rate_rad_s], np.float32)
        self._action_high = np.array([s.max_speed_m_s, s.max_yaw_rate_rad_s], np.float32)
        self.action_space = spaces.Box(self._action_low, self._action_high, dtype=np.float32)
        xmin, ymin, xmax, ymax = self.world.bounds
        reach = math.hypot(xmax - xmin, ymax - ymin) + s.lidar.range_m  # no point seen or held lies further off
        observation: dict[str, spaces.Space] = {
            "pose": spaces.Box(np.array([xmin - reach, ymin - reach, -math.pi], np.float32),
                               np.array([xmax + reach, ymax + reach, math.pi], np.float32), dtype=np.float32),
            "goal": spaces.Box(-reach, reach, (2,), np.float32),
            "obstacles": spaces.Box(-reach, reach, (self.k, 2), np.float32),
            "obstacle_mask": spaces.MultiBinary(self.k),
        }
        if lidar:
            observation["lidar"] = spaces.Box(0.0, s.lidar.range_m, (s.lidar.ray_count,), np.float32)
        if self.tracks:
            observation["tracks"] = spaces.Box(-np.inf, np.inf, (self.tracks, 5), np.float32)
            observation["track_mask"] = spaces.MultiBinary(self.tracks)
        self.map_mode = map
        self.map_cell_m = map_cell_m
        self._grid: Costmap | None = None
        self._known_grid: np.ndarray | None = None
        if map != "none":
            self._grid = self._new_grid()
            observation["map"] = spaces.Box(0, 1, self._grid.shape, np.uint8)
            if map == "known":
                self._known_grid = self._rasterised(mapped_shapes(self.world))
        self.observation_space = spaces.Dict(observation)
        self._distance = math.inf
        self._renderer: Any = None
        self._last_obs: Any = None
        self._last_info: dict[str, Any] = {}

    # --- the Gymnasium interface --------------------------------------------------------

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[dict, dict]:
        super().reset(seed=seed)
        episode_seed = int(self.np_random.integers(0, MAX_SEED))  # from the seeded generator: reproducible
        obs, info = self._inner.reset(episode_seed)
        if self.map_mode == "sensed":
            self._grid = self._new_grid()
        self._distance = self._goal_distance(obs.position_m)
        self._last_obs, self._last_info = obs, info
        return self._observation(obs, info), {"outcome": None, "episode_seed": episode_seed}

    def step(self, action: Any) -> tuple[dict, float, bool, bool, dict]:
        a = np.asarray(action, dtype=float).reshape(2)
        if not np.all(np.isfinite(a)):
            raise ValueError(f"action must be finite, got {a.tolist()}")
        low, high = self._action_low, self._action_high
        v, w = float(np.clip(a[0], low[0], high[0])), float(np.clip(a[1], low[1], high[1]))
        obs, terminated, truncated, info = self._inner.step(Command(np.zeros(2), v, w))
        distance = self._goal_distance(obs.position_m)
        reward = self._distance - distance
        self._distance = distance
        outcome = info.get("outcome")
        if outcome == "goal":
            reward += self.goal_reward
        elif outcome in ("collision", "out_of_bounds"):
            reward -= self.collision_penalty
        self._last_obs, self._last_info = obs, info
        return self._observation(obs, info), float(reward), bool(terminated), bool(truncated), {"outcome": outcome}

    def render(self) -> np.ndarray | None:
        if self.render_mode != "rgb_array":
            return None
        from testbed.reporting.topdown import TopDownRenderer

        if self._renderer is None:
            self._renderer = TopDownRenderer(self.world)
        obs = self._last_obs
        if obs is None:
            pose = (*self.world.start, self.world.start_yaw)
        else:
            pose = (float(obs.position_m[0]), float(obs.position_m[1]), obs.yaw_rad)
        trajectory = self._inner.trajectory()
        inner: Any = self._inner
        estimate = inner.map.circles() if isinstance(inner, PhysicsEnv) else None
        return self._renderer.frame(pose, self.robot_spec.footprint_radius_m,
                                    trail=trajectory[:, 1:3] if len(trajectory) > 1 else None,
                                    hits=self._last_info.get("hits"), estimate=estimate,
                                    text=f"t={self._inner.time_s:5.1f}s", time_s=self._inner.time_s)

    def close(self) -> None:
        self._inner.close()

    # --- observation --------------------------------------------------------------------

    def _goal_distance(self, position: np.ndarray) -> float:
        return float(np.linalg.norm(np.asarray(self.world.goal) - position))

    def _to_robot_frame(self, points: np.ndarray, position: np.ndarray, yaw: float) -> np.ndarray:
        c, s = math.cos(yaw), math.sin(yaw)
        rel = np.asarray(points, dtype=float).reshape(-1, 2) - position
        return np.column_stack([c * rel[:, 0] + s * rel[:, 1], -s * rel[:, 0] + c * rel[:, 1]])

    def _observation(self, obs: Any, info: dict[str, Any]) -> dict[str, np.ndarray]:
        position, yaw = np.asarray(obs.position_m, dtype=float), float(obs.yaw_rad)
        wrapped_yaw = (yaw + math.pi) % (2 * math.pi) - math.pi
        points = np.asarray(obs.obstacle_points_m, dtype=float).reshape(-1, 2)
        nearest = points[np.argsort(np.linalg.norm(points - position, axis=1), kind="stable")[:self.k]]
        obstacles = np.zeros((self.k, 2), np.float32)
        mask = np.zeros(self.k, np.int8)
        obstacles[:len(nearest)] = self._to_robot_frame(nearest, position, yaw)
        mask[:len(nearest)] = 1
        out = {
            "pose": np.array([position[0], position[1], wrapped_yaw], np.float32),
            "goal": self._to_robot_frame(np.asarray(self.world.goal), position, yaw)[0].astype(np.float32),
            "obstacles": obstacles,
            "obstacle_mask": mask,
        }
        if self.tracks:
            out["tracks"], out["track_mask"] = self._tracks(obs, position, yaw)
        if self.lidar:
            ranges = np.asarray(info.get("ranges_m", np.zeros(0)), dtype=float)
            out["lidar"] = np.where(np.isfinite(ranges), ranges, self.robot_spec.lidar.range_m).astype(np.float32)
        if self._known_grid is not None:
            out["map"] = self._known_grid.copy()
        elif self._grid is not None:
            if obs.rays is not None:
                self._grid.clear_rays(obs.rays.origin_m, obs.rays.ends_m, obs.rays.hit, mark=static_hits(obs))
            out["map"] = self._grid.occupied.astype(np.uint8)
        return out

    def _tracks(self, obs: Any, position: np.ndarray, yaw: float) -> tuple[np.ndarray, np.ndarray]:
        """The nearest movers (K, 5) in the robot's frame and their mask: the estimate's, or the particle's truth."""
        if obs.tracks is not None:
            moving = np.asarray(obs.tracks.moving, dtype=bool)
            centres, velocities = obs.tracks.positions_m[moving], obs.tracks.velocities_m_s[moving]
            radii = obs.tracks.radii_m[moving]
        elif isinstance(self._inner, PointMassEnv) and self.world.movers:
            inner = self._inner
            centres = np.array([inner.shapes[i].centre for i in self.world.movers], dtype=float)
            velocities = np.array([self.world.motions[i].velocity(inner.time_s)  # type: ignore[union-attr]
                                   for i in self.world.movers], dtype=float)
            radii = np.array([circumradius(inner.shapes[i]) for i in self.world.movers])
        else:
            centres, velocities, radii = np.zeros((0, 2)), np.zeros((0, 2)), np.zeros(0)
        order = np.argsort(np.linalg.norm(centres - position, axis=1), kind="stable")[:self.tracks]
        rows = np.zeros((self.tracks, 5), np.float32)
        mask = np.zeros(self.tracks, np.int8)
        if len(order):
            c, s = math.cos(yaw), math.sin(yaw)
            turn = np.array([[c, s], [-s, c]])  # world to robot frame
            rows[:len(order), 0:2] = self._to_robot_frame(centres[order], position, yaw)
            rows[:len(order), 2:4] = velocities[order] @ turn.T
            rows[:len(order), 4] = radii[order]
            mask[:len(order)] = 1
        return rows, mask

    def _new_grid(self) -> Costmap:
        r = self.robot_spec.footprint_radius_m
        return Costmap(self.world.bounds, self.map_cell_m, inscribed_m=r, inflation_m=r, near_weight=0.0,
                       outside_cost=0.0)

    def _rasterised(self, shapes: Sequence[Shape]) -> np.ndarray:
        """The cells whose centre lies within half a cell diagonal of an obstacle (every cell it touches)."""
        assert self._grid is not None
        grid = self._grid
        if not shapes:
            return np.zeros(grid.shape, np.uint8)
        cells = np.stack(np.meshgrid(np.arange(grid.shape[0]), np.arange(grid.shape[1]), indexing="ij"), axis=-1)
        centres = grid.centre_of(cells.reshape(-1, 2))
        clearance = GrownSet([GrownShape(s, 0.0) for s in shapes]).point_clearance(centres)
        return (clearance <= grid.res * math.sqrt(0.5)).reshape(grid.shape).astype(np.uint8)


def register() -> None:
    """Register `testbed/Navigate-v0` with Gymnasium (once)."""
    if ENV_ID not in gymnasium.registry:
        gymnasium.register(id=ENV_ID, entry_point="testbed.gym:NavigateEnv")


register()  # importing this module is how Gymnasium users ask for the registration
