"""Episodes: the shortest-path baseline, the JSON contract, and exact reproducibility."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest

from conftest import HANG_GUARD_S, REPO
from planners.base import Planner
from planners.geometry import GrownShape, Rectangle
from testbed.cli import main
from testbed.episode.runner import run_episode
from testbed.evaluation.metrics import path_length_m, smoothness
from testbed.evaluation.shortest_path import shortest_path
from testbed.scenario.world import load_world

ONE_CYLINDER = """\
name: one
bounds: [-2, -4, 12, 4]
start: [0, 0]
goal: [10, 0]
time_limit_s: 30
obstacles:
  - {type: cylinder, xy: [5, 0], radius: 1.0}
"""

JSON_KEYS = {"world", "planner", "robot", "seed", "model", "outcome", "success", "time_s", "path_length_m",
             "optimal_length_m", "length_ratio", "min_clearance_m", "collisions", "mean_step_ms", "max_step_ms"}


def test_optimal_length_one_cylinder_is_hand_computed(write_world):
    world = load_world(write_world(ONE_CYLINDER))
    # Robot radius 0.62 (husky): grown radius R = 1.62 at distance d = 5 from start and goal.
    # Two tangents of sqrt(d^2 - R^2) and the arc between the tangent points, R (pi - 2 acos(R/d)).
    R, d = 1.62, 5.0
    # The episode ends on the goal disc the model judges by (the particle: max(0.2 m step, 0.3 m tolerance)),
    # reached along the last tangent, which points at the goal: that much shorter.
    expected = 2 * math.sqrt(d * d - R * R) + R * (math.pi - 2 * math.acos(R / d)) - 0.3
    result = run_episode(world, "apf", robot="husky", model="pointmass")
    assert result.optimal_length_m == pytest.approx(expected, rel=1e-9)


def test_optimal_path_free_line_and_enclosed_goal():
    assert shortest_path((0, 0), (3, 4), []).length_m == pytest.approx(5.0)
    walls = [Rectangle((10, 2), (2, 0.2)), Rectangle((10, -2), (2, 0.2)),
             Rectangle((8, 0), (0.2, 2)), Rectangle((12, 0), (0.2, 2))]
    assert math.isinf(shortest_path((0, 0), (10, 0), [GrownShape(w, 0.3) for w in walls]).length_m)


def test_optimal_path_around_a_box_is_hand_computed():
    # Box [4,6] x [-1,1] grown by 0.5: the path rounds the corner discs at (4,1) and (6,1), r = 0.5.
    grown = [GrownShape(Rectangle((5, 0), (1, 1), 0.0), 0.5)]
    r, c = 0.5, np.array([4.0, 1.0])
    d = float(np.linalg.norm(c))  # from the start (0, 0)
    tangent_angle = (math.atan2(-c[1], -c[0]) % (2 * math.pi)) - math.acos(r / d)  # seen from the centre
    arc = r * (tangent_angle - math.pi / 2)  # from the tangent point up to the top of the disc
    expected = 2 * (math.sqrt(d * d - r * r) + arc) + 2.0  # and the 2 m along the top edge
    assert shortest_path((0, 0), (10, 0), grown).length_m == pytest.approx(expected, rel=1e-9)


def test_path_metrics_hand_computed():
    square = np.array([[0, 0], [1, 0], [1, 1]], dtype=float)
    assert path_length_m(square) == pytest.approx(2.0)
    curvature, turn_per_m = smoothness(square)
    assert turn_per_m == pytest.approx((math.pi / 2) / 2.0, rel=0.05)
    line = np.column_stack([np.linspace(0, 5, 50), np.zeros(50)])
    assert smoothness(line) == (0.0, 0.0)
    t = np.linspace(0, math.pi, 400)
    arc = np.column_stack([2 * np.cos(t), 2 * np.sin(t)])
    assert smoothness(arc)[0] == pytest.approx(0.5, rel=0.02)  # a circle of radius 2


def test_run_json_is_exactly_one_object_with_the_contract_keys(write_world):
    path = write_world(ONE_CYLINDER)
    proc = subprocess.run([sys.executable, "-m", "testbed", "run", str(path), "--planner", "apf", "--json"],
                          capture_output=True, text=True, cwd=REPO, timeout=HANG_GUARD_S)
    assert proc.returncode == 0, proc.stderr
    data = json.loads(proc.stdout)  # the whole of stdout is one JSON object: engine chatter is kept out
    assert JSON_KEYS <= set(data)
    assert data["model"] == "pybullet" and data["robot"] == "husky" and data["planner"] == "apf"
    assert data["outcome"] in ("goal", "collision", "timeout", "stuck", "out_of_bounds", "error")


def test_same_seed_same_result_to_the_last_digit(write_world):
    world = load_world(write_world(ONE_CYLINDER))
    a = run_episode(world, "apf-tangential", robot="compact", seed=7)
    b = run_episode(world, "apf-tangential", robot="compact", seed=7)
    assert a.steps > 20
    assert a.reproducible_dict() == b.reproducible_dict()
    c = run_episode(world, "apf-tangential", robot="compact", seed=8)
    assert c.reproducible_dict()["trajectory"] != a.reproducible_dict()["trajectory"]  # noise is seeded


def test_unknown_planner_robot_and_param_are_usage_errors(write_world, capsys):
    path = str(write_world(ONE_CYLINDER))
    assert main(["run", path, "--planner", "apf-tangental"]) == 2
    assert "did you mean 'apf-tangential'" in capsys.readouterr().err
    assert main(["run", path, "--planner", "apf", "--robot", "jackal"]) == 2
    assert "known: compact, husky" in capsys.readouterr().err
    assert main(["run", path, "--planner", "apf", "--param", "kk=3"]) == 2
    err = capsys.readouterr().err
    assert "unknown parameter" in err and "eta" in err
    assert main(["run", path, "--planner", "apf", "--param", "k=abc"]) == 2
    assert "expected a finite float" in capsys.readouterr().err


class _FailsToPlan(Planner):
    """A planner whose reset raises, as RRT* does when it finds no path."""

    def reset(self, task):
        raise RuntimeError("no path in this world")


def test_a_planner_that_fails_before_the_episode_starts_is_an_error_row_with_metrics(monkeypatch):
    """In PyBullet the env has not been reset when the planner fails: the result still has every metric."""
    from dataclasses import dataclass

    from planners.base import PlannerEntry
    from testbed.episode import runner

    @dataclass(frozen=True)
    class NoParams:
        pass

    monkeypatch.setattr(runner, "resolve_planner",
                        lambda name: PlannerEntry("fails", "raises in reset", NoParams, _FailsToPlan, False))
    from testbed.scenario.library import resolve_world

    result = runner.run_episode(load_world(resolve_world("barn:6")), "fails", robot="compact")
    assert result.outcome == "error" and "no path in this world" in result.message
    assert result.barn_score == 0.0 and result.spl == 0.0 and result.steps == 0


def test_run_films_and_plots_one_episode(tmp_path, capsys):
    import cv2

    from testbed.reporting.video import count_frames

    video, plot = tmp_path / "one.webm", tmp_path / "one.png"
    assert main(["run", "fig5a", "--planner", "apf-tangential", "--json", "--video", str(video),
                 "--plot", str(plot)]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["outcome"] == "goal" and data["video_frames"] > 10
    assert count_frames(video) == data["video_frames"]  # every frame written was read back
    image = cv2.imread(str(plot))
    assert image is not None and image.shape[0] > 300 and image.shape[1] > 400


@pytest.mark.parametrize("argv, message", [
    (["--video", "x.mp4"], "--video x.mp4: the file must end in .webm"),
    (["--plot", "/no/such/folder/x.png"], "--plot /no/such/folder/x.png: the folder /no/such/folder does not exist"),
    (["--video", "x.webm", "--model", "pointmass"], "--video films the pybullet models only"),
])
def test_run_refuses_a_video_or_plot_it_cannot_write(argv, message, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(["run", "fig5a", *argv]) == 2
    assert message in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


def test_a_planners_wall_clock_figures_are_not_part_of_what_must_reproduce():
    """dwa's replanning times (`*_ms`) vary from run to run; its counts do not."""
    from testbed.evaluation.result import EpisodeResult

    stats = {"replans": 3, "mean_replan_ms": 12.5, "planning_s": 0.4, "modes": {"arc": 10}}
    result = EpisodeResult("w", "dwa", "compact", 0, "pybullet", "sensed", "goal", True, "", {}, {}, stats,
                           np.zeros((0, 4)))
    assert result.reproducible_dict()["planner_stats"] == {"replans": 3, "modes": {"arc": 10}}
