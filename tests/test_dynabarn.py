"""DynaBARN inside the project: its 60 worlds of moving cylinders, the benchmark's rules, the motion as Gazebo
plays it, and its suites."""

from __future__ import annotations

import csv
import gzip
import io
import math

import pytest

from conftest import REPO
from testbed.cli import main
from testbed.scenario import dynabarn
from testbed.scenario.library import resolve_world, suite_worlds
from testbed.scenario.world import load_world


def test_every_dynabarn_world_loads_with_the_benchmarks_rules():
    placements = {}
    for row in csv.DictReader((REPO / "worlds/dynabarn/worlds.csv").open()):
        placements.setdefault(int(row["world"]), []).append(row["obstacle"])
    for index in (0, 19, 20, 45, 59):
        world = load_world(resolve_world(f"dynabarn:{index}"))
        assert world.start == (11.0, 0.0) and world.goal == (-9.0, 0.0) and world.start_yaw == pytest.approx(math.pi, abs=1e-6)
        assert world.goal_tolerance == 1.0 and world.time_limit_s == 100.0
        assert len(world.obstacles) == 3 + len(placements[index]) and world.movers == tuple(range(3, 3 + len(
            placements[index])))
        assert world.benchmark is not None and world.benchmark.name == "dynabarn" and world.benchmark.index == index
        assert world.benchmark.optimal_time_s == 10.0  # 20 m at 2 m/s, not run.py's -31 m (README)
    counts = [len(placements[i]) for i in range(60)]  # the classes' obstacle counts: 5-14, 15-19, 20-24
    assert (min(counts[:20]), max(counts[:20]), min(counts[20:40]), max(counts[20:40]), min(counts[40:]),
            max(counts[40:])) == (5, 14, 15, 19, 20, 24)


def test_the_motion_is_gazebos_spline_at_the_fraction_of_each_segments_time_and_restarts_at_its_period():
    # easylibobs_51, world 0's first obstacle: keyframes (t, x, y) = (0, -8.67, -10), (1.59, -7.78, -9.33),
    # (5.56, -5.56, -7.67), (9.52, -3.33, -6.00), ..., its period 33.5 s. Tangents 0.5 (P[i+1] - P[i-1]); the
    # first 0.5 (P1 - P0). Half-way through a segment the Hermite weights are 1/2, 1/8, 1/2, -1/8.
    world = load_world(resolve_world("dynabarn:0"))
    motion = world.motions[3]
    p0, p1, p2, p3 = (-8.67, -10.0), (-7.78, -9.33), (-5.56, -7.67), (-3.33, -6.0)
    t0, t1 = (0.5 * (p1[0] - p0[0]), 0.5 * (p1[1] - p0[1])), (0.5 * (p2[0] - p0[0]), 0.5 * (p2[1] - p0[1]))
    t2 = (0.5 * (p3[0] - p1[0]), 0.5 * (p3[1] - p1[1]))

    def half(a, b, ta, tb):
        return tuple(0.5 * a[k] + 0.125 * ta[k] + 0.5 * b[k] - 0.125 * tb[k] for k in range(2))

    assert half(p1, p2, t1, t2) == pytest.approx((-6.75375, -8.5625))  # by hand
    assert motion.position(0.0) == pytest.approx(p0)
    assert motion.position(1.59) == pytest.approx(p1)
    assert motion.position(0.795) == pytest.approx(half(p0, p1, t0, t1))  # (-8.36375, -9.76875)
    assert motion.position(3.575) == pytest.approx((-6.75375, -8.5625))
    period = 33.5
    assert motion.position(period + 3.575) == pytest.approx((-6.75375, -8.5625))  # the animation loops ...
    last = motion.position(period - 1e-6)
    assert motion.position(period) == pytest.approx(p0) and math.dist(last, p0) > 1.0  # ... from its first keyframe
    assert motion.jumps_between(period - 0.05, period + 0.05)


def test_the_data_and_its_licence_ship_with_the_project():
    folder = REPO / "worlds" / "dynabarn"
    assert "MIT License" in (folder / "LICENSE").read_text() and "Zifan Xu" in (folder / "LICENSE").read_text()
    rows = list(csv.DictReader(io.StringIO(gzip.decompress((folder / "trajectories.csv.gz").read_bytes()).decode())))
    assert len(rows) == 4977 and len({r["obstacle"] for r in rows}) == 469
    assert len(dynabarn.trajectories()) == 469 and sum(len(v) for v in dynabarn.placements().values()) == 963


def test_suites_and_classes():
    assert suite_worlds("dynabarn") == [f"dynabarn:{i}" for i in range(60)]
    assert suite_worlds("dynabarn-easy")[-1] == "dynabarn:19" and suite_worlds("dynabarn-medium")[0] == "dynabarn:20"
    assert suite_worlds("dynabarn-hard") == [f"dynabarn:{i}" for i in range(40, 60)]
    assert [dynabarn.difficulty(i) for i in (0, 19, 20, 39, 40, 59)] == ["easy", "easy", "medium", "medium", "hard",
                                                                       "hard"]
    names = {n for i in range(40, 60) for n in dynabarn.placements()[i]}
    assert all(n.startswith("hard") for n in names)


@pytest.mark.parametrize("argv, problem", [
    (["run", "dynabarn:60"], "DynaBARN has worlds 0 to 59, got 60"),
    (["run", "dynabarn:1.5"], "must be a whole number from 0 to 59, got '1.5'"),
])
def test_bad_dynabarn_names_are_one_line_and_exit_2(capsys, argv, problem):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert problem in err and len(err.strip().splitlines()) == 1


def test_worlds_lists_a_dynabarn_suite(capsys):
    assert main(["worlds", "--suite", "dynabarn-hard"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert len(out) == 20 and out[0].startswith("dynabarn:40 ") and "(hard)" in out[0]


# --- importing DynaBARN's own world files ------------------------------------------------------

DATA = REPO / "tests" / "data" / "dynabarn"


@pytest.fixture
def trajectories_csv(tmp_path):
    path = tmp_path / "trajectories.csv"
    path.write_bytes(gzip.decompress((REPO / "worlds/dynabarn/trajectories.csv.gz").read_bytes()))
    return path


def _obstacles(world) -> list[str]:
    """Each obstacle, its shape and its motion, as text, in order of the text (the file's order is not the data's)."""
    return sorted(f"{shape!r} {motion.to_data() if motion is not None else None}"
                  for shape, motion in zip(world.obstacles, world.motions or [None] * len(world.obstacles)))


@pytest.mark.parametrize("index", [0, 45])
def test_an_imported_dynabarn_file_is_the_world_built_from_the_csv(index, trajectories_csv, tmp_path):
    out = tmp_path / f"world_{index}.yaml"
    assert main(["import-sdf", str(DATA / f"world_{index}.world"), "--barn", "--trajectories", str(trajectories_csv),
                 "--out", str(out)]) == 0
    imported, built = load_world(out), load_world(resolve_world(f"dynabarn:{index}"))
    assert _obstacles(imported) == _obstacles(built)
    assert len(imported.movers) == len(dynabarn.placements()[index]) and len(imported.obstacles) == len(
        imported.movers) + 3
    for key in ("start", "goal", "start_yaw", "bounds", "goal_tolerance", "time_limit_s", "benchmark"):
        assert getattr(imported, key) == getattr(built, key), key


def test_own_start_and_goal_with_trajectories_give_bounds_round_the_keyframes(trajectories_csv, tmp_path):
    out = tmp_path / "w.yaml"
    assert main(["import-sdf", str(DATA / "world_0.world"), "--trajectories", str(trajectories_csv), "--start", "11,0",
                 "--goal=-9,0", "--out", str(out)]) == 0
    world = load_world(out)
    assert world.benchmark is None and len(world.movers) == 11
    # the keyframes reach +-10, the walls' faces 10.25, the discs 0.5 beyond; then the importer's 2 m margin
    assert world.bounds == (-12.5, -12.5, 13.0, 12.5)


def test_a_moving_model_without_its_trajectory_is_refused_naming_it(trajectories_csv, tmp_path, capsys):
    out = tmp_path / "w.yaml"
    assert main(["import-sdf", str(DATA / "world_0.world"), "--barn", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert "model 'easylibobs_51': holds a <plugin> ('easylibobs_51'), which may move it" in err
    assert "--trajectories" in err and len(err.splitlines()) == 1 and not out.exists()
    short = tmp_path / "short.csv"
    short.write_text("".join(line for line in trajectories_csv.read_text().splitlines(keepends=True)
                             if not line.startswith("easylibobs_110,")))
    assert main(["import-sdf", str(DATA / "world_0.world"), "--barn", "--trajectories", str(short),
                 "--out", str(out)]) == 2
    assert "model 'easylibobs_110': holds a <plugin> ('easylibobs_110') whose trajectory is not in" in \
        capsys.readouterr().err


def test_a_bad_trajectories_file_names_the_line_and_column(tmp_path, capsys):
    bad = tmp_path / "bad.csv"
    bad.write_text("obstacle,period_s,keyframe,time_s,x_m,y_m\nobs,2,0,0,1,1\nobs,2,1,2,x,1\n")
    assert main(["import-sdf", str(DATA / "world_0.world"), "--barn", "--trajectories", str(bad),
                 "--out", str(tmp_path / "w.yaml")]) == 2
    assert f"{bad}: line 3, x_m: must be a number, got 'x'" in capsys.readouterr().err
    for text, problem in (("obs,2,0,0,1,1\nobs,2,1.5,2,1,1\n", "line 3, keyframe: must be a whole number from 0, got '1.5'"),
                          ("obs,2,0,0,1,1\nobs,2,1,0,1,1\n", "line 3, time_s: 'obs''s keyframe 1 is at 0 s, not after"),
                          ("obs,2,0,1,1,1\nobs,2,1,2,1,1\n", "line 2, time_s: 'obs''s first keyframe must be at 0 s"),
                          (",2,0,0,1,1\n", "line 2, obstacle: is empty")):
        bad.write_text("obstacle,period_s,keyframe,time_s,x_m,y_m\n" + text)
        assert main(["import-sdf", str(DATA / "world_0.world"), "--barn", "--trajectories", str(bad),
                     "--out", str(tmp_path / "w.yaml")]) == 2
        assert problem in capsys.readouterr().err, problem
    bad.write_text("name,t,x,y\n")
    assert main(["import-sdf", str(DATA / "world_0.world"), "--barn", "--trajectories", str(bad),
                 "--out", str(tmp_path / "w.yaml")]) == 2
    assert "header: lacks the column(s) obstacle, keyframe, time_s, x_m, y_m" in capsys.readouterr().err


# --- the report ----------------------------------------------------------------------------


def test_the_answer_and_the_report_take_each_difficulty_class_apart():
    from testbed.reporting.answer import answer_sentences, grouped
    from testbed.reporting.report import _dynabarn_section

    easy, hard = load_world(resolve_world("dynabarn:0")), load_world(resolve_world("dynabarn:45"))

    def row(world, planner, outcome, by=None, danger=0.0, score=None, motion=None):
        return {"world": world.name, "world_sha256": world.content_sha256, "planner": planner, "seed": 0,
                "map": "none", "outcome": outcome, "success": outcome == "goal", "collision_by": by,
                "collision_robot_motion": motion,
                "time_in_danger": danger, "barn_score": score, "barn_score_2022": None if score is None else score / 2,
                "spl": 0.9 if outcome == "goal" else 0.0, "trajectory": None, "message": ""}

    rows = [row(easy, "apf", "goal", score=0.4), row(easy, "dwa", "collision", by="obstacle", danger=0.2, motion="still"),
            row(hard, "apf", "collision", by="robot", danger=0.1, motion="towards"), row(hard, "dwa", "stuck", danger=0.3)]
    groups = grouped(rows, [easy, hard])
    assert list(groups) == ["DynaBARN easy", "DynaBARN hard"]
    text = " ".join(answer_sentences(groups, ["apf", "dwa"]))
    assert text.startswith("On DynaBARN's easy worlds, with only what the lidar has shown, apf reaches the goal most "
                           "often: 1 of 1 episodes")
    assert "On DynaBARN's hard worlds" in text and "apf 1 by the robot and 0 by a mover, 10% of its time" in text
    html = "".join(_dynabarn_section(rows, {w.content_sha256: w.benchmark for w in (easy, hard)}, ["apf", "dwa"]))
    assert html.index("<h3>easy</h3>") < html.index("<h3>hard</h3>") and "<h3>medium</h3>" not in html
    easy_table = html[html.index("<h3>easy</h3>"):html.index("<h3>hard</h3>")]
    # dwa on the easy world: 1 episode, success 0, 0 by the robot, 1 by a mover (standing still), no other failure,
    # danger 0.200
    assert "dwa</td><td>none</td><td>1</td><td>0.000</td><td>0–79%</td><td>0</td><td>1</td><td>1</td><td>0</td>" \
        "<td>0.200</td>" in easy_table
    rows[1]["collision_robot_motion"] = None  # a row from before the column: not known
    html = "".join(_dynabarn_section(rows, {w.content_sha256: w.benchmark for w in (easy, hard)}, ["apf", "dwa"]))
    assert "<td>0</td><td>1</td><td>-</td><td>0</td><td>0.200</td>" in html
    assert "apf</td><td>none</td><td>1</td><td>1.000</td>" in easy_table and "<td>0.2000</td><td>0.4000</td>" in \
        easy_table
    assert "<video" not in html
    filmed = "".join(_dynabarn_section(rows, {w.content_sha256: w.benchmark for w in (easy, hard)}, ["apf", "dwa"],
                                       [(hard, "videos/dynabarn-45__all_planners.webm")]))
    assert filmed.endswith("<figure><video src='videos/dynabarn-45__all_planners.webm' controls muted loop "
                           "preload='metadata' width='900'></video><figcaption>dynabarn-45 (hard): the planners filmed "
                           "there side by side, seed 0</figcaption></figure>")
