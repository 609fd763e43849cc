"""Episode rules that are not the world's own, as wrappers around an env (after Gymnasium's).

`StuckLimit` ends an episode that makes no progress towards the goal (or whose planner gives
no direction at all); `WallTimeLimit` ends one that has used up its wall-clock budget. Both
end it as `truncated`, with the outcome and a message in `info`.
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np

from planners.base import Command, Observation
from testbed.episode.envs import Env, Transition


class Wrapper:
    """Passes everything through to the env inside; subclasses change `reset` and `step`."""

    def __init__(self, env: Env) -> None:
        self.env = env

    @property
    def unwrapped(self) -> Env:
        inner: Any = self.env
        while isinstance(inner, Wrapper):
            inner = inner.env
        return inner

    def reset(self, seed: int | None = None) -> tuple[Observation, dict[str, Any]]:
        return self.env.reset(seed)

    def step(self, command: Command) -> Transition:
        return self.env.step(command)

    def __getattr__(self, name: str) -> Any:  # the recording and the model's figures (time_s, trajectory...)
        if name == "env":
            raise AttributeError(name)
        return getattr(self.env, name)


def _ended(transition: Transition, outcome: str, message: str) -> Transition:
    info = dict(transition.info, outcome=outcome, message=message)
    return Transition(transition.observation, False, True, info)


class StuckLimit(Wrapper):
    """No `progress_m` closer to the goal within `window_s` of simulated time: outcome 'stuck'."""

    def __init__(self, env: Env, window_s: float | None = None, progress_m: float | None = None) -> None:
        super().__init__(env)
        self.window_s = env.stuck_window_s if window_s is None else window_s
        self.progress_m = env.stuck_progress_m if progress_m is None else progress_m
        self._last: Observation | None = None
        self._goal = np.zeros(2)  # the goal, set at each reset

    def reset(self, seed: int | None = None) -> tuple[Observation, dict[str, Any]]:
        obs, info = self.env.reset(seed)
        self._goal = np.asarray(self.unwrapped.world.goal)  # once an episode, not at every step
        self._last = obs
        self._best_distance = self._distance(obs)
        self._last_progress_s = 0.0
        return obs, info

    def _distance(self, obs: Observation) -> float:
        return float(np.linalg.norm(self._goal - obs.position_m))

    def step(self, command: Command) -> Transition:
        assert self._last is not None, "reset() first"
        waiting = bool(command.info.get("waiting"))  # standing still on purpose: planning, or looking for a path
        # (the cheap tests first: np.any only for a command that neither drives nor turns)
        if command.linear_m_s == 0 and command.angular_rad_s == 0 and not waiting and not np.any(command.direction):
            return _ended(Transition(self._last, False, False, {}), "stuck",
                          "the planner gave no direction (vanishing force)")
        transition = self.env.step(command)
        self._last = transition.observation
        if transition.terminated or transition.truncated:
            return transition
        distance = self._distance(transition.observation)
        time_s = self.env.time_s
        if distance < self._best_distance - self.progress_m:
            self._best_distance, self._last_progress_s = distance, time_s
        elif time_s - self._last_progress_s > self.window_s:
            return _ended(transition, "stuck",
                          f"no progress of {self.progress_m} m towards the goal in {self.window_s:g} s")
        return transition


class WallTimeLimit(Wrapper):
    """More than `limit_s` of wall-clock time since `started` (perf_counter): outcome 'error'."""

    def __init__(self, env: Env, limit_s: float | None, started: float | None = None) -> None:
        super().__init__(env)
        self.limit_s = math.inf if limit_s is None else limit_s
        self.started = time.perf_counter() if started is None else started

    def step(self, command: Command) -> Transition:
        transition = self.env.step(command)
        if transition.terminated or transition.truncated:
            return transition
        if time.perf_counter() - self.started > self.limit_s:
            return _ended(transition, "error", f"wall-time limit of {self.limit_s:g} s passed")
        return transition
