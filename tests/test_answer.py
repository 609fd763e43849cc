"""The report's lead: sentences and failure descriptions generated from hand-made rows."""

from __future__ import annotations

import numpy as np

from testbed.reporting.answer import answer_sentences, failure_words, grouped
from testbed.scenario.library import bundled_worlds, resolve_world
from testbed.scenario.world import load_world


def _row(world, planner, outcome, seed=0, score=None, end=(0.0, 0.0, 0.0), map_mode=None):
    trajectory = np.array([[0.0, *world.start, 0.0], [end[0], end[1], end[2], 0.0]])
    map_mode = map_mode or ("known" if planner == "rrtstar" else "none")
    return {"world": world.name, "world_sha256": world.content_sha256, "planner": planner, "seed": seed,
            "map": map_mode,
            "outcome": outcome, "success": outcome == "goal", "barn_score": score,
            "barn_score_2022": None if score is None else min(score, 0.25), "trajectory": trajectory,
            "message": ""}


def test_sentences_name_the_best_planner_the_biggest_gap_and_how_the_paper_method_fails():
    fig1a = load_world(bundled_worlds()["fig1a"])
    fig2 = load_world(bundled_worlds()["fig2"])
    rows = ([_row(fig1a, "rrtstar", "goal", s) for s in range(10)]
            + [_row(fig1a, "apf-tangential", "goal" if s < 3 else "stuck", s) for s in range(10)]
            + [_row(fig2, "apf-tangential", "collision", s) for s in range(2)])
    groups = grouped(rows, [fig1a, fig2])
    assert list(groups) == ["paper scenes"]
    first, second = answer_sentences(groups, ["apf-tangential", "rrtstar"])
    # rrtstar 10/10: Wilson 72-100%; apf-tangential 3/12: 25%, its interval (9%-53%) below rrtstar's.
    assert first == ("On the paper scenes, given the true map, rrtstar reaches the goal most often: 10 of 10 episodes "
                     "(100%, 95% interval 72%–100%); with only what the lidar has shown, apf-tangential does best: 3 "
                     "of 12 episodes (25%, 95% interval 9%–53%). The price of not knowing the map: 75% points of "
                     "success between the best of each group (rrtstar against apf-tangential).")
    assert second == ("The paper's method (apf-tangential) fails 9 of 12 episodes: 7 stuck, 2 collision; most often "
                      "on fig1a (7 times), fig2 (2 times).")


def test_barn_worlds_are_their_own_suite_with_the_best_score():
    barn = load_world(resolve_world("barn:0"))
    rows = [_row(barn, "dwa", "goal", 0, 0.3), _row(barn, "dwa", "collision", 1, 0.0),
            _row(barn, "rrtstar", "goal", 0, 0.2), _row(barn, "rrtstar@map=sensed", "goal", 0, 0.1, map_mode="sensed")]
    (sentence,) = answer_sentences(grouped(rows, [barn]), ["dwa", "rrtstar", "rrtstar@map=sensed"])
    assert sentence.startswith("On BARN, given the true map, rrtstar reaches the goal most often: 1 of 1")
    # Like with like: the sensed map's rrtstar (1 of 1) and dwa (1 of 2) are compared with each other.
    assert "; with only what the lidar has shown, rrtstar@map=sensed does best: 1 of 1 episodes" in sentence
    assert ("The price of not knowing the map: 0% points of success between the best of each group (rrtstar against "
            "rrtstar@map=sensed) and 0.100 of mean BARN score (2022 rule)") in sentence
    assert ("the best mean BARN score is rrtstar's, 0.200 under the benchmark's 2022 rule (time clipped to at least "
            "4x the optimal time), the rule of the published DWA baseline's 0.169 (ROS in Gazebo), and 0.200 under the "
            "current rule (2x)") in sentence
    assert "The biggest difference is rrtstar against dwa" in sentence
    assert "the intervals overlap, so the runs do not yet tell them apart" in sentence


def test_the_best_barn_score_is_judged_under_the_rule_of_the_published_figure_beside_it():
    """Two planners the rules order differently: fast (0.5, 0.0) leads under the current rule (mean 0.25 against
    0.24), steady (0.24, 0.24) under the 2022 rule (0.24 against 0.125), the rule the sentence compares with."""
    barn = load_world(resolve_world("barn:0"))
    rows = [_row(barn, "fast", "goal", 0, 0.5), _row(barn, "fast", "collision", 1, 0.0),
            _row(barn, "steady", "goal", 0, 0.24), _row(barn, "steady", "goal", 1, 0.24)]
    (sentence,) = answer_sentences(grouped(rows, [barn]), ["fast", "steady"])
    assert "the best mean BARN score is steady's, 0.240 under the benchmark's 2022 rule" in sentence
    assert "and 0.240 under the current rule (2x)" in sentence


def test_failures_are_described_with_where_and_when():
    world = load_world(bundled_worlds()["fig5a"])
    gx, gy = world.goal
    row = _row(world, "apf", "collision", end=(3.25, gx - 3.0, gy + 4.0))
    assert failure_words(row, world) == f"collision at t=3.2 s at ({gx - 3.0:.1f}, {gy + 4.0:.1f}), 5.0 m from the goal"
    row["outcome"] = "timeout"
    assert failure_words(row, world).startswith("out of time after 3 s, at (")
    row["outcome"], row["trajectory"], row["message"] = "error", np.zeros((0, 4)), "ValueError: boom"
    assert failure_words(row, world) == "error: ValueError: boom"


def test_moving_worlds_are_their_own_suite_with_collisions_split_by_who_moved(tmp_path):
    from testbed.reporting.answer import mover_meeting

    path = tmp_path / "m.yaml"
    path.write_text("name: m\nbounds: [-3, -6, 12, 6]\nstart: [0, 0]\ngoal: [10, 0]\nobstacles:\n"
                    "  - {type: cylinder, radius: 0.5, motion: {waypoints: [[4, -4], [4, 4]], speed_m_s: 1}}\n")
    world = load_world(path)
    rows = [_row(world, "apf-tangential", "collision", seed=0, end=(4.0, 3.2, 0.0)),
            _row(world, "apf-tangential", "goal", seed=1, end=(9.0, 9.8, 0.0)),
            _row(world, "rrtstar", "collision", seed=0, end=(2.0, 3.0, -2.0))]
    rows[0].update(collision_by="obstacle", collision_robot_motion="away", time_in_danger=0.1)
    rows[1].update(collision_by=None, collision_robot_motion=None, time_in_danger=0.0)
    rows[2].update(collision_by="robot", collision_robot_motion="towards", time_in_danger=0.3)
    groups = grouped(rows, [world])
    assert list(groups) == ["moving worlds"]
    text = " ".join(answer_sentences(groups, ["apf-tangential", "rrtstar"]))
    assert ("Collisions (who moved into whom): apf-tangential 0 by the robot and 1 by a mover (1 with the robot still "
            "or moving away), 5% of its time in danger; rrtstar 1 by the robot and 0 by a mover, 30% of its time in "
            "danger") in text
    assert failure_words(rows[0], world).endswith(", a mover moving into the robot moving away from it")
    assert failure_words(rows[2], world).endswith(", the robot moving into it")
    # By hand: at t = 4 s the mover is at (4, 0), the robot's last row at (3.2, 0): its centre 0.3 m from the surface.
    assert mover_meeting(rows[0], world) == "closest to a mover at t=4.0 s at (3.2, 0.0): the robot's centre 0.30 m " \
                                            "from its surface"
