"""The paper's claims as behaviour: where classic APF fails, and where the paper's method succeeds."""

from __future__ import annotations

import pytest

from testbed.episode.runner import run_episode
from testbed.scenario.library import PAPER_SCENES as SCENES
from testbed.scenario.library import bundled_worlds
from testbed.scenario.world import load_world


def _run(scene: str, planner: str, **kw):
    return run_episode(load_world(bundled_worlds()[scene]), planner, robot="husky", **kw)


@pytest.mark.parametrize("scene", ["fig1a", "fig2", "fig1b", "fig1c"])
def test_pointmass_classic_fails_where_the_paper_says(scene):
    # GNRON (1a, 2), collinear local minimum (1b), goal among obstacles (1c).
    result = _run(scene, "apf", model="pointmass")
    assert result.outcome == "stuck", result.outcome


@pytest.mark.parametrize("scene", SCENES)
def test_pointmass_tangential_reaches_every_paper_scene(scene):
    result = _run(scene, "apf-tangential", model="pointmass")
    assert result.outcome == "goal"
    assert result.collisions == 0


@pytest.mark.parametrize("scene", ["fig1a", "fig2"])
def test_pointmass_improved_field_fixes_gnron(scene):
    assert _run(scene, "apf-improved", model="pointmass").outcome == "goal"


def test_pointmass_improved_field_alone_is_trapped_by_the_collinear_minimum():
    assert _run("fig1b", "apf-improved", model="pointmass").outcome == "stuck"


def test_pointmass_fig67_with_the_papers_gains():
    # k = 100, eta = 5 as in the paper's comparative experiment: classic fails, the method arrives.
    assert _run("fig67", "apf", model="pointmass", params=["k=100", "eta=5"]).outcome != "goal"
    assert _run("fig67", "apf-tangential", model="pointmass", params=["k=100", "eta=5"]).outcome == "goal"


def test_pointmass_classic_local_minimum_is_detected_not_run_to_the_limit():
    result = _run("fig1b", "apf", model="pointmass")
    assert result.outcome == "stuck" and result.steps < 200


# Measured with the Husky and the lidar estimate (seeds 0-4, before this test was written):
# apf-tangential reached the goal 40 times in 40 runs (8 scenes x 5 seeds), with no collision.
# The threshold leaves room for one unlucky seed in 24 runs; a collision anywhere fails.
PYBULLET_SEEDS = (0, 1, 2)
MIN_SUCCESSES = 23  # of 24


@pytest.mark.slow
def test_pybullet_tangential_reaches_paper_scenes_over_seeds():
    outcomes = {(scene, seed): _run(scene, "apf-tangential", seed=seed) for scene in SCENES for seed in PYBULLET_SEEDS}
    successes = sum(r.success for r in outcomes.values())
    failures = {k: r.outcome for k, r in outcomes.items() if not r.success}
    assert successes >= MIN_SUCCESSES, failures
    assert all(r.collisions == 0 for r in outcomes.values()), failures


def test_reproduce_runs_through_the_pool_into_its_own_database_and_resumes(tmp_path, monkeypatch):
    import io
    import sqlite3

    from testbed.experiments.reproduce import Reproduction

    cells = [("fig1a", "apf", "pointmass", "defaults", ()), ("fig1a", "apf-tangential", "pybullet", "defaults", ())]
    monkeypatch.setattr(Reproduction, "jobs", lambda self: cells)
    lines: list[str] = []
    first = Reproduction(tmp_path, "husky", 1, log=lines.append)
    progress = io.StringIO()
    assert first.run(workers=2, progress_stream=progress) == 2
    assert lines[0].startswith("2 episodes, 0 already in") and progress.getvalue().count("\n") == 2
    assert first.cell("fig1a", "apf", "pointmass").results[0].outcome == "stuck"  # the paper's GNRON failure
    assert first.cell("fig1a", "apf-tangential", "pybullet").results[0].params["safety"] == "off"  # the raw method
    with sqlite3.connect(tmp_path / "results.sqlite") as conn:
        assert conn.execute("SELECT COUNT(*) FROM episodes").fetchone()[0] == 2
    again = Reproduction(tmp_path, "husky", 1, log=lines.append)
    assert again.run(workers=2) == 0  # resumed: nothing left to run
    for key in [("fig1a", "apf", "pointmass"), ("fig1a", "apf-tangential", "pybullet")]:
        a, b = first.cell(*key).results[0], again.cell(*key).results[0]
        assert (a.outcome, a.metrics["time_s"], a.metrics["path_length_m"]) == (
            b.outcome, b.metrics["time_s"], b.metrics["path_length_m"])
