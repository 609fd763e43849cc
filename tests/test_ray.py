"""The Ray backend: the same rows as the local pool; a node lost mid-sweep loses nothing and runs nothing twice."""

from __future__ import annotations

import numpy as np
import pytest

ray = pytest.importorskip("ray")

from testbed.evaluation.metrics import timing_metrics  # noqa: E402
from testbed.experiments.compare import Backend, run_suite  # noqa: E402
from testbed.experiments.jobs import execute, make_jobs  # noqa: E402
from testbed.experiments.ray_backend import run_jobs_ray  # noqa: E402
from testbed.results.store import ResultsDB  # noqa: E402
from testbed.scenario.library import bundled_worlds  # noqa: E402
from testbed.scenario.world import load_world  # noqa: E402

TIMING = {*timing_metrics(), "created_at", "planner_stats"}


def _jobs(tmp_path, seeds=2, model="pybullet"):
    worlds = [load_world(bundled_worlds()[n]) for n in ("fig5a", "fig2")]
    return make_jobs(worlds, ["apf-tangential", "rrtstar"], {"rrtstar": ("iterations=300",)}, "husky", range(seeds),
                     model, tmp_path, "none")


def _stored(db_path):
    with ResultsDB(db_path) as db:
        return {r["key"]: r for r in db.rows()}


def test_the_same_sweep_gives_the_same_rows_with_one_worker_two_workers_and_ray(tmp_path):
    jobs = _jobs(tmp_path)
    with ResultsDB(tmp_path / "local.sqlite") as db:
        run_suite(jobs, db, workers=2)
    some = jobs[::2]  # one worker: half of the episodes, to keep the test short
    with ResultsDB(tmp_path / "one.sqlite") as db:
        run_suite(some, db, workers=1)
    with ResultsDB(tmp_path / "ray.sqlite") as db:
        run_suite(jobs, db, workers=2, backend=Backend("ray"))
    local = _stored(tmp_path / "local.sqlite")
    _same_rows(local, _stored(tmp_path / "ray.sqlite"), {j.key for j in jobs})
    _same_rows({k: local[k] for k in {j.key for j in some}}, _stored(tmp_path / "one.sqlite"), {j.key for j in some})


def _same_rows(local, remote, keys):
    assert set(local) == set(remote) == keys
    for key, row in local.items():
        other = remote[key]
        for column, value in row.items():
            if column in TIMING:
                continue
            if isinstance(value, np.ndarray):
                assert np.array_equal(value, other[column]), (key, column)
            else:
                assert value == other[column], (key, column)


def test_resume_works_on_ray_as_on_the_local_pool(tmp_path):
    jobs = _jobs(tmp_path, model="pointmass")
    with ResultsDB(tmp_path / "r.sqlite") as db:
        first = run_suite(jobs[:3], db, workers=2, backend=Backend("ray"))
        again = run_suite(jobs, db, workers=2, backend=Backend("ray"))
        assert len(first) == 3 and {j.key for j in again} == {j.key for j in jobs[3:]} and db.count() == len(jobs)


def test_a_node_removed_mid_sweep_loses_nothing_and_runs_nothing_twice(tmp_path):
    from ray.cluster_utils import Cluster

    cluster = Cluster(initialize_head=True, head_node_args={"num_cpus": 1})
    worker_node = cluster.add_node(num_cpus=1)
    try:
        ray.init(address=cluster.address, include_dashboard=False, log_to_driver=False, logging_level="ERROR")
        cluster.wait_for_nodes()
        jobs = _jobs(tmp_path, seeds=3)
        outcomes = []
        for outcome in run_jobs_ray(execute, jobs, workers=2, max_retries=3):
            outcomes.append(outcome)
            if len(outcomes) == 1:
                cluster.remove_node(worker_node)  # mid-sweep: its running episode is run again on the head
        keys = [o.job.key for o in outcomes]
        assert sorted(keys) == sorted(j.key for j in jobs) and len(set(keys)) == len(keys)
        assert all(o.ok for o in outcomes), [o.value for o in outcomes if not o.ok]
    finally:
        ray.shutdown()
        cluster.shutdown()


def test_ray_errors_are_outcomes_not_crashes(tmp_path, monkeypatch):
    monkeypatch.setenv("TESTBED_PLANNER_MODULES", "crashing_planner")
    monkeypatch.setenv("PYTHONPATH", str(__import__("pathlib").Path(__file__).parent))
    worlds = [load_world(bundled_worlds()["fig5a"])]
    jobs = make_jobs(worlds, ["test-kill-worker"], {}, "husky", range(1), "pybullet", tmp_path, "none")
    outcomes = list(run_jobs_ray(execute, jobs, workers=1, max_retries=1))
    assert len(outcomes) == 1 and not outcomes[0].ok and "worker died" in outcomes[0].value
