"""Success-rate checks through the public API (testbed.api), as a user's own test file would do.

BARN checks run on held-out worlds (index 3 modulo 6: neither the challenge's test split nor the
tuning split any default was tuned on), compact robot, seed 0. Measured before they were written:
rrtstar, shortest, dwa and apf-guided 4/4; apf-tangential 3/4 (barn:111 stuck) with no collision,
and raw (safety=off) 1/4 with 3 collisions.

Thresholds are compared with the lower end of the 95% Wilson interval, so a planner passes
only if its rate is credibly above the threshold, not just lucky on a few seeds.
Measured before these were written (Husky, PyBullet, seeds 0-4 on the 8 paper scenes):
apf-tangential 40/40 and rrtstar 40/40 reached the goal; in the point-mass model classic APF
reached 2 of the 8 scenes (fig5a, fig67).
"""

from __future__ import annotations

import pytest

from testbed.api import SuccessRate, success_rate
from testbed.scenario.library import PAPER_SCENES

# 16 episodes each; one failure gives a Wilson lower bound of 0.72, two give 0.64.
THRESHOLDS = {"apf-tangential": 0.7, "rrtstar": 0.7}


@pytest.mark.slow
@pytest.mark.parametrize("planner", sorted(THRESHOLDS))
def test_success_rate_lower_bound_on_the_paper_scenes(planner):
    result = success_rate(planner, PAPER_SCENES, seeds=2, robot="husky", workers=2)
    assert result.episodes == 16
    assert result.interval[0] >= THRESHOLDS[planner], str(result)


BARN_HELD_OUT = ["barn:3", "barn:39", "barn:75", "barn:111"]
# 4 episodes each: 4/4 gives a Wilson lower bound of 0.51, 3/4 gives 0.30.
BARN_THRESHOLDS = {"rrtstar": 0.5, "shortest": 0.5, "dwa": 0.5, "apf-guided": 0.5}


@pytest.mark.slow
@pytest.mark.parametrize("planner", sorted(BARN_THRESHOLDS))
def test_success_rate_lower_bound_on_held_out_barn_worlds(planner):
    result = success_rate(planner, BARN_HELD_OUT, seeds=1, robot="compact", workers=2)
    assert result.episodes == 4
    assert result.interval[0] >= BARN_THRESHOLDS[planner], str(result)
    assert not [f for f in result.failures if f[2] == "collision"], str(result)


@pytest.mark.slow
def test_the_safety_layer_takes_the_collisions_out_of_the_papers_method_on_barn():
    safe = success_rate("apf-tangential", BARN_HELD_OUT, seeds=1, robot="compact", workers=2)
    raw = success_rate("apf-tangential@safety=off", BARN_HELD_OUT, seeds=1, robot="compact", workers=2)
    assert not [f for f in safe.failures if f[2] == "collision"], str(safe)
    assert [f for f in raw.failures if f[2] == "collision"], str(raw)
    assert safe.successes >= 2, str(safe)


def test_classic_apf_success_rate_upper_bound_in_the_papers_model():
    # The paper's point: classic APF fails on most of its scenes. The particle has no noise: one seed.
    result = success_rate("apf", PAPER_SCENES, seeds=1, model="pointmass")
    assert result.successes == 2 and result.interval[1] < 0.65, str(result)
    assert {w for w, _, _ in result.failures} == set(PAPER_SCENES) - {"fig5a", "fig67"}


def test_wilson_interval_by_hand():
    rate = SuccessRate("x", 8, 10, (0.0, 0.0))
    assert rate.rate == 0.8
    from testbed.evaluation.metrics import wilson_interval

    low, high = wilson_interval(8, 10)
    # p = 0.8, n = 10, z = 1.96: centre (0.8 + 0.19208) / 1.38416, half 1.96 sqrt(0.016 + 0.009604) / 1.38416.
    assert low == pytest.approx(0.4902, abs=1e-4) and high == pytest.approx(0.9433, abs=1e-4)
    assert wilson_interval(0, 5)[0] == 0.0 and wilson_interval(5, 5)[1] == 1.0
