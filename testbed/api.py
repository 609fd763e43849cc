"""A small API for users' own pytest files: success rates with their confidence interval.

    from testbed.api import success_rate

    def test_my_planner_reaches_the_paper_scenes():
        result = success_rate("apf-tangential", ["fig5a", "fig5b"], seeds=5)
        assert result.interval[0] >= 0.8, result

Episodes go through the same runner as `testbed compare` (the same worker pool when
`workers` > 1), so a rate measured here is the rate a comparison would report.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from testbed.evaluation.metrics import wilson_interval
from testbed.experiments.jobs import error_row, execute, make_jobs
from testbed.experiments.pool import run_jobs
from testbed.scenario.library import resolve_world
from testbed.scenario.robots import get_robot
from testbed.scenario.shapes import check_placement
from testbed.scenario.world import load_world


@dataclass(frozen=True)
class SuccessRate:
    planner: str
    successes: int
    episodes: int
    interval: tuple[float, float]  # 95% Wilson score interval of the rate
    outcomes: dict[str, int] = field(default_factory=dict)
    failures: tuple[tuple[str, int, str], ...] = ()  # (world, seed, outcome) of each failed episode

    @property
    def rate(self) -> float:
        return self.successes / self.episodes if self.episodes else 0.0

    def __str__(self) -> str:
        low, high = self.interval
        return (f"{self.planner}: {self.successes}/{self.episodes} = {self.rate:.0%} "
                f"(95% Wilson {low:.0%}-{high:.0%}); outcomes {dict(self.outcomes)}; failures {list(self.failures)}")


def success_rate(planner: str, worlds: Sequence[str | Path], seeds: int | Iterable[int], *, robot: str = "husky",
                 model: str = "pybullet", params: Sequence[str] = (), workers: int = 1) -> SuccessRate:
    """Run `planner` on every world for every seed (an int n means seeds 0..n-1)."""
    spec = get_robot(robot)
    loaded = [load_world(resolve_world(str(w))) for w in worlds]
    for world in loaded:
        check_placement(world, spec.footprint_radius_m, spec.name)
    seed_list = list(range(seeds)) if isinstance(seeds, int) else list(seeds)
    jobs = make_jobs(loaded, [planner], {planner: tuple(params)}, spec.name, seed_list, model, Path("."), "none")
    if workers <= 1:
        rows = [(job, execute(job)) for job in jobs]
    else:
        rows = [(o.job, o.value if o.ok else error_row(o.job, str(o.value).splitlines()[0]))
                for o in run_jobs(execute, jobs, workers=workers)]
    successes = sum(bool(r["success"]) for _, r in rows)
    failures = tuple(sorted((j.world_name, j.seed, r["outcome"]) for j, r in rows if not r["success"]))
    return SuccessRate(planner, successes, len(rows), wilson_interval(successes, len(rows)),
                       dict(Counter(r["outcome"] for _, r in rows)), failures)
