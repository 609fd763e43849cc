"""BARN inside the project, suites, the optimum to the goal region, and estimation quality."""

from __future__ import annotations

import csv
import math
import subprocess
import sys

import numpy as np
import pytest

from conftest import REPO
from planners.geometry import Circle, GrownShape
from testbed.cli import main
from testbed.evaluation import shortest_path as sp
from testbed.scenario import barn
from testbed.scenario.library import resolve_world, suite_worlds
from testbed.scenario.world import load_world
from testbed.sensing.quality import estimate_quality


def test_every_barn_world_loads_with_the_benchmarks_rules():
    reference = {int(r["world"]): r for r in csv.DictReader((REPO / "worlds/barn/reference.csv").open())}
    for index in (0, 1, 150, 299):
        world = load_world(resolve_world(f"barn:{index}"))
        assert world.start == (-2.25, 3.0) and world.goal == (-2.25, 13.0)
        assert world.goal_tolerance == 1.0 and world.time_limit_s == 100.0 and world.start_yaw == 1.57
        assert len(world.obstacles) == int(reference[index]["n_cylinders"])
        assert world.benchmark is not None and world.benchmark.index == index
        assert world.benchmark.optimal_time_s == float(reference[index]["optimal_time_s"])
    counts = [len(barn.world_data(i)["obstacles"]) for i in range(barn.WORLD_COUNT)]
    assert counts == [int(reference[i]["n_cylinders"]) for i in range(barn.WORLD_COUNT)]


def test_the_same_barn_world_is_the_same_file():
    assert resolve_world("barn:12") == resolve_world("barn:12")
    assert load_world(resolve_world("barn:12")).content_sha256 != load_world(resolve_world("barn:13")).content_sha256


def test_the_data_and_its_licence_ship_with_the_project_and_nothing_reads_shared():
    folder = REPO / "worlds" / "barn"
    assert "MIT License" in (folder / "LICENSE").read_text() and "Zifan Xu" in (folder / "LICENSE").read_text()
    assert (folder / "obstacles.csv.gz").stat().st_size < 400_000
    code = [p for top in ("testbed", "planners") for p in (REPO / top).rglob("*.py")]
    assert not [p for p in code if "../" + "shared" in p.read_text() or "shared/" + "benchmarks" in p.read_text()]


def test_suites():
    test, tune, everything = suite_worlds("barn-test"), suite_worlds("barn-tune"), suite_worlds("barn")
    assert len(test) == 50 and test[:3] == ["barn:0", "barn:6", "barn:12"] and test[-1] == "barn:294"
    assert len(tune) == 100 and all(int(w[5:]) % 6 in (1, 2) for w in tune)
    assert not set(test) & set(tune) and len(everything) == 300
    assert suite_worlds("paper")[0] == "fig1a"


@pytest.mark.parametrize("argv, problem", [
    (["run", "barn:300"], "BARN has worlds 0 to 299, got 300"),
    (["run", "barn:-1"], "must be a whole number"),
    (["run", "barn:x1"], "must be a whole number from 0 to 299, got 'x1'"),
    (["worlds", "--suite", "barn-train"], "invalid choice"),
])
def test_bad_barn_names_are_one_line_and_exit_2(capsys, argv, problem):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert problem in err and len(err.strip().splitlines()) == 1


def test_worlds_lists_a_suite():
    out = subprocess.run([sys.executable, "-m", "testbed", "worlds", "--suite", "barn-test"], capture_output=True,
                         text=True, cwd=REPO, check=True).stdout.splitlines()
    assert len(out) == 50 and out[0].startswith("barn:0 ") and "209 cylinders" in out[0]


# --- the optimum to the goal region ---------------------------------------------------------


def test_the_optimum_to_a_goal_disc_by_hand():
    free = sp.shortest_path((0, 0), (10, 0), [], goal_radius_m=1.0)
    assert free.length_m == pytest.approx(9.0) and free.waypoints[-1] == pytest.approx([9.0, 0.0])
    disc = [GrownShape(Circle((5.0, 0.0), 0.5), 0.5)]  # radius 1 grown, centred between
    to_point = sp.shortest_path((0, 0), (10, 0), disc).length_m
    tangent, arc = math.sqrt(25 - 1), 1.0 * (math.pi - 2 * math.acos(1 / 5))
    assert to_point == pytest.approx(2 * tangent + arc, rel=1e-9)
    assert sp.shortest_path((0, 0), (10, 0), disc, goal_radius_m=2.0).length_m == pytest.approx(to_point - 2.0)
    assert sp.shortest_path((0, 0), (1, 0), disc, goal_radius_m=1.5).length_m == 0.0  # the start is inside it


def test_the_goal_disc_seen_past_an_obstacle():
    """A wall hides the goal's centre, not all of its disc: the path ends on the disc's visible edge."""
    wall = [GrownShape(Circle((5.0, 0.0), 1.0), 0.0)]
    length = sp.shortest_path((5.0, -3.0), (5.0, 3.0), wall, goal_radius_m=2.5).length_m
    # From (5, -3) the straight line to (5, 3) is blocked, but the disc of 2.5 about (5, 3) is reached by a
    # segment that only grazes the obstacle: shorter than going around to the centre, and longer than 6 - 2.5.
    around = sp.shortest_path((5.0, -3.0), (5.0, 3.0), wall).length_m
    assert 3.5 < length < around - 2.5 + 1e-9


def test_the_optimum_is_cached_on_disk_across_processes(monkeypatch):
    world = load_world(resolve_world("barn:6"))
    first = sp.optimal_path(world, 0.34, 1.0)
    sp._optimal.cache_clear()  # a new process: only the disk cache is left

    def no_compute(*args, **kwargs):
        raise AssertionError("computed again instead of read from the cache")

    monkeypatch.setattr(sp, "shortest_path", no_compute)
    again = sp.optimal_path(world, 0.34, 1.0)
    assert again.length_m == first.length_m and np.allclose(again.waypoints, first.waypoints)


@pytest.mark.slow
def test_no_successful_point_mass_episode_beats_the_optimum():
    from testbed.episode.runner import run_episode

    worlds = [load_world(resolve_world(w)) for w in (*suite_worlds("paper"), "trap", "barn:0", "barn:60")]
    ratios = []
    for world in worlds:
        for planner in ("apf", "apf-improved", "apf-tangential", "rrtstar"):
            if planner == "rrtstar" and world.benchmark is not None:
                continue  # planning in BARN's clutter costs seconds; the paper scenes and the trap cover it
            result = run_episode(world, planner, robot="compact" if world.benchmark else "husky", model="pointmass",
                                 params=["iterations=1500"] if planner == "rrtstar" else ())
            if result.success:
                ratios.append((world.name, planner, result.length_ratio))
    assert len(ratios) > 20
    assert min(r for _, _, r in ratios) >= 1 - 1e-9, sorted(ratios, key=lambda r: r[2])[:3]


# --- estimation quality ---------------------------------------------------------------------


def test_estimation_quality_by_hand():
    circle = Circle((0.0, 0.0), 1.0)
    angles = np.linspace(-np.pi / 2, np.pi / 2, 200)
    right_half = np.column_stack([np.cos(angles), np.sin(angles)])
    trajectory = np.array([[5.0, 0.0]])  # the robot only ever saw the circle from the right
    exact = estimate_quality(right_half, [circle], trajectory, range_m=10.0)
    assert exact["surface_error_mean_m"] == pytest.approx(0.0, abs=1e-12)
    assert exact["coverage"] > 0.97  # facing the robot is the right half, less the grazing edges
    offset = estimate_quality(1.05 * right_half, [circle], trajectory, range_m=10.0)
    assert offset["surface_error_mean_m"] == pytest.approx(0.05) and offset["surface_error_p95_m"] == pytest.approx(0.05)
    assert estimate_quality(right_half[:100], [circle], trajectory, 10.0)["coverage"] == pytest.approx(0.5, abs=0.05)
    assert estimate_quality(np.zeros((0, 2)), [circle], trajectory, 10.0)["coverage"] == 0.0
    assert estimate_quality(right_half, [circle], trajectory, range_m=3.0)["coverage"] is None  # out of range


def test_coverage_ignores_surfaces_inside_a_wall_of_touching_cylinders():
    wall = [Circle((0.15 * i, 0.0), 0.075) for i in range(10)]
    trajectory = np.array([[0.7, 3.0]])  # above the wall: only its top side faces the robot
    top = np.array([[0.15 * i + dx, 0.075] for i in range(10) for dx in np.linspace(-0.05, 0.05, 5)])
    quality = estimate_quality(top, wall, trajectory, range_m=30.0)
    assert quality["coverage"] > 0.6 and quality["surface_error_p95_m"] < 0.03


def test_a_goal_disc_that_overlaps_an_obstacle_is_reached_along_its_arc():
    """The path follows the obstacle's boundary to where it crosses the goal circle (checked by brute force)."""
    disc = [GrownShape(Circle((0.0, 0.0), 1.0), 0.0)]
    exact = sp.shortest_path((-3.0, 0.0), (1.5, 0.0), disc, goal_radius_m=1.2).length_m
    targets = [(1.5 + 1.2 * math.cos(t), 1.2 * math.sin(t)) for t in np.linspace(0, 2 * math.pi, 720)]
    brute = min(sp.shortest_path((-3.0, 0.0), p, disc).length_m for p in targets if math.hypot(*p) >= 1.0)
    assert exact == pytest.approx(brute, abs=2e-3) and exact <= brute + 1e-9


# --- BARN's two score rules, end to end -----------------------------------------------------------


@pytest.fixture(scope="module")
def barn_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("barn")
    assert main(["compare", "barn:0", "barn:6", "--planners", "apf-tangential,shortest", "--model", "pointmass",
                 "--robot", "compact", "--seeds", "1", "--video", "none", "--out", str(out)]) == 0
    return out


def test_both_scores_are_in_the_store_csv_dataframe_and_ompl_log(barn_run, tmp_path):
    from testbed.results import load_results

    frame = load_results(barn_run)
    assert len(frame) == 4 and frame["barn_score"].notna().all() and frame["barn_time_s"].notna().all()
    assert (frame["barn_score_2022"] == frame["barn_score"].clip(upper=0.25)).all()
    assert (frame["barn_score"] > frame["barn_score_2022"]).any()  # a fast success: the rules differ here
    assert main(["export", str(barn_run), "--csv", str(tmp_path / "all.csv"), "--ompl-log",
                 str(tmp_path / "b.log")]) == 0
    rows = list(csv.DictReader((tmp_path / "all.csv").open()))
    by_key = frame.set_index("key")
    for row in rows:
        assert float(row["barn_score_2022"]) == by_key.loc[row["key"], "barn_score_2022"]
        assert float(row["barn_score"]) == by_key.loc[row["key"], "barn_score"]
    log = (tmp_path / "b-barn-000.log").read_text()
    assert "\nbarn_score REAL\n" in log and "\nbarn_score_2022 REAL\n" in log and "\nbarn_time_s REAL\n" in log


def test_the_report_sets_the_published_dwa_beside_the_2022_rule_only(barn_run):
    text = (barn_run / "index.html").read_text()
    table = text[text.index("<h2>BARN</h2>"):]
    table = table[:table.index("</table>")]
    headings = [h.split("</th>")[0] for h in table.split("<th")[1:]]
    headings = [h.split(">", 1)[1] for h in headings]
    reference = table[table.index("<tr class='reference'>"):]
    cells = [c.split("</td>")[0].split(">", 1)[1] for c in reference.split("<td")[1:]]
    assert cells[headings.index("mean score, 2022 rule (4x)")] == "0.1693"
    assert cells[headings.index("mean score, current rule (2x)")] == "–"
    assert "the rule of the published DWA baseline" in text and "0.1 m from its start" in text


def test_a_barn_json_line_has_both_scores_under_the_benchmarks_clock(capsys):
    assert main(["run", "barn:0", "--planner", "shortest", "--model", "pointmass", "--robot", "compact",
                 "--json", "--trajectory"]) == 0
    import json

    data = json.loads(capsys.readouterr().out)
    trajectory = np.array(data["trajectory"])
    moved = np.hypot(*(trajectory[:, 1:3] - trajectory[0, 1:3]).T) >= 0.1
    started = trajectory[int(np.argmax(moved)), 0]
    assert started > 0 and data["barn_time_s"] == pytest.approx(data["time_s"] - started, abs=1e-12)
    optimal = barn.reference_times()[0]
    assert data["barn_score"] == pytest.approx(optimal / np.clip(data["barn_time_s"], 2 * optimal, 8 * optimal))
    assert data["barn_score_2022"] == pytest.approx(optimal / np.clip(data["barn_time_s"], 4 * optimal, 8 * optimal))
