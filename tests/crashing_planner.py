"""Test-only planners, loaded through TESTBED_PLANNER_MODULES: they kill their process, hang, raise, or
return commands that are not finite."""

from __future__ import annotations

import os
import time
from dataclasses import dataclass

import numpy as np

from planners.base import Command, Observation, Planner, PlannerEntry


@dataclass(frozen=True)
class NoParams:
    pass


class KillsWorker(Planner):
    name = "test-kill-worker"
    Params = NoParams

    def act(self, obs: Observation) -> Command:
        os._exit(3)  # as a segfaulting native library would: no exception, no cleanup


class Hangs(Planner):
    name = "test-hang"
    Params = NoParams

    def act(self, obs: Observation) -> Command:
        time.sleep(3600)
        raise AssertionError("unreachable")


class NonFinite(Planner):
    """Drives sensibly for a few steps, then returns a NaN or an infinite command."""

    name = "test-nan"
    Params = NoParams
    bad = float("nan")

    def __init__(self, params: NoParams) -> None:
        super().__init__(params)
        self.steps = 0

    def act(self, obs: Observation) -> Command:
        self.steps += 1
        value = self.bad if self.steps > 5 else 0.3
        return Command(np.array([1.0, 0.0]), value, 0.0)


class Infinite(NonFinite):
    name = "test-inf"
    bad = float("inf")


class Raises(Planner):
    name = "test-raise"
    Params = NoParams

    def act(self, obs: Observation) -> Command:
        raise ZeroDivisionError("the plugin divided by zero")


def entries() -> list[PlannerEntry]:
    return [PlannerEntry("test-kill-worker", "kills its worker process", NoParams, KillsWorker, False),
            PlannerEntry("test-hang", "never returns", NoParams, Hangs, False),
            PlannerEntry("test-nan", "a NaN command after five steps", NoParams, NonFinite, False),
            PlannerEntry("test-inf", "an infinite command after five steps", NoParams, Infinite, False),
            PlannerEntry("test-raise", "raises on its first step", NoParams, Raises, False)]
