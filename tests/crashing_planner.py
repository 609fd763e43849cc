"""Test-only planners, loaded through TESTBED_PLANNER_MODULES: one kills its process, one hangs."""

from __future__ import annotations

import os
import time
from dataclasses import dataclass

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


def entries() -> list[PlannerEntry]:
    return [PlannerEntry("test-kill-worker", "kills its worker process", NoParams, KillsWorker, False),
            PlannerEntry("test-hang", "never returns", NoParams, Hangs, False)]
