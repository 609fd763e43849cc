"""World files: every bundled world loads; every class of bad file gets exit 2 and a clear line."""

from __future__ import annotations

import math
import subprocess
import sys

import pytest

from conftest import REPO
from testbed.cli import main
from testbed.scenario.library import bundled_worlds
from testbed.scenario.obstacles import BoxObstacle, CylinderObstacle
from testbed.scenario.robots import robot_registry
from testbed.scenario.shapes import check_placement
from testbed.scenario.world import load_world

GOOD = """\
name: t1
bounds: [-2, -2, 10, 4]
start: [0, 0]
goal: [8, 0]
obstacles:
  - {type: cylinder, xy: [4, 1.5], radius: 0.3}
"""


def test_bundled_paper_scenes_are_all_there():
    assert set(bundled_worlds()) >= {"fig1a", "fig1b", "fig1c", "fig2", "fig5a", "fig5b", "fig5c", "fig67"}


@pytest.mark.parametrize("name", sorted(bundled_worlds()))
def test_every_bundled_world_loads_and_fits_every_robot(name):
    world = load_world(bundled_worlds()[name])
    assert world.name == name
    assert world.description
    for robot in robot_registry():
        check_placement(world, robot_registry().get(robot).footprint_radius_m, robot)


def test_fig67_is_the_papers_comparative_setup():
    world = load_world(bundled_worlds()["fig67"])
    assert world.start == (0.0, 0.0) and world.goal == (13.5, 12.0)
    assert len(world.obstacles) == 10


def test_defaults_and_parsed_values(write_world):
    world = load_world(write_world(GOOD + "  - {type: box, xy: [6, -1], size: [1, 0.5], yaw: 0.3}\n"))
    assert world.goal_tolerance == 0.3 and world.time_limit_s == 120.0
    assert world.start_yaw == pytest.approx(0.0)  # facing the goal
    assert world.obstacles[0] == CylinderObstacle((4.0, 1.5), 0.3, 1.0)
    assert world.obstacles[1] == BoxObstacle((6.0, -1.0), (1.0, 0.5), 0.3, 1.0)


def test_default_start_yaw_faces_the_goal(write_world):
    world = load_world(write_world(GOOD.replace("goal: [8, 0]", "goal: [0, 3]")))
    assert world.start_yaw == pytest.approx(math.pi / 2)


BAD = [
    ("syntax", GOOD.replace("goal: [8, 0]", "goal: [8, 0"), "", "YAML syntax error at line"),
    ("unknown-top-key", GOOD + "goal_tolerence: 0.5\n", "goal_tolerence", "did you mean 'goal_tolerance'"),
    ("unknown-nested-key", GOOD.replace("radius: 0.3", "radus: 0.3"), "obstacles[0].radus", "did you mean 'radius'"),
    ("missing-key", GOOD.replace("start: [0, 0]\n", ""), "start", "required key is missing"),
    ("missing-nested-key", GOOD.replace(", radius: 0.3", ""), "obstacles[0].radius", "required key is missing"),
    ("type", GOOD.replace("radius: 0.3", "radius: big"), "obstacles[0].radius", "must be a number"),
    ("bool-is-not-number", GOOD.replace("radius: 0.3", "radius: true"), "obstacles[0].radius", "must be a number"),
    ("nan", GOOD.replace("radius: 0.3", "radius: .nan"), "obstacles[0].radius", "finite"),
    ("inf", GOOD.replace("[-2, -2, 10, 4]", "[-2, -2, .inf, 4]"), "bounds[2]", "finite"),
    ("negative-radius", GOOD.replace("radius: 0.3", "radius: -0.3"), "obstacles[0].radius", "must be positive"),
    ("zero-size", GOOD + "  - {type: box, xy: [6, 1], size: [1, 0]}\n", "obstacles[1].size[1]", "must be positive"),
    ("vector-length", GOOD.replace("start: [0, 0]", "start: [0, 0, 0]"), "start", "list of 2 numbers"),
    ("bounds-order", GOOD.replace("[-2, -2, 10, 4]", "[10, -2, -2, 4]"), "bounds", "xmin < xmax"),
    ("start-outside", GOOD.replace("start: [0, 0]", "start: [-5, 0]"), "start", "outside the bounds"),
    ("goal-in-obstacle", GOOD.replace("xy: [4, 1.5]", "xy: [8, 0.5]"), "goal", "inside obstacles[0] grown"),
    ("unknown-type", GOOD.replace("type: cylinder", "type: cylindre"), "obstacles[0].type", "did you mean 'cylinder'"),
    ("obstacle-not-mapping", GOOD + "  - 3\n", "obstacles[1]", "must be a mapping"),
    ("obstacles-not-list", GOOD.split("obstacles:")[0] + "obstacles: 5\n", "obstacles", "must be a list"),
    ("name", GOOD.replace("name: t1", "name: my world"), "name", "letters, digits"),
    ("duplicate-key", GOOD + "goal: [7, 0]\n", "", "duplicate key 'goal'"),
    ("not-a-mapping", "- 1\n- 2\n", "", "must be a mapping"),
    ("empty", "", "", "must be a mapping"),
    ("urdf-escape", GOOD + "  - {type: urdf, path: ../../etc/crate.urdf, xy: [6, 1]}\n", "obstacles[1].path",
     "outside the world file's folder"),
    ("urdf-missing", GOOD + "  - {type: urdf, path: crate.urdf, xy: [6, 1]}\n", "obstacles[1].path", "no such file"),
    ("huge-integer", GOOD.replace("radius: 0.3", "radius: 1" + "0" * 400), "obstacles[0].radius", "finite"),
    ("too-large", GOOD.replace("[-2, -2, 10, 4]", "[-2, -2, 1.0e+308, 4]"), "bounds[2]", "at most 1e+06"),
    ("type-is-a-list", GOOD.replace("type: cylinder", "type: [cylinder]"), "obstacles[0].type", "unknown obstacle type"),
    ("key-is-a-list", GOOD + "? [a, b]\n: 1\n", "", "a key must be a plain name"),
    ("deep-nesting", GOOD.split("obstacles:")[0] + "obstacles: " + "[" * 20000 + "]" * 20000 + "\n", "",
     "nested too deeply"),
    ("nul-in-path", GOOD + '  - {type: urdf, path: "cra\\0te.urdf", xy: [6, 1]}\n', "obstacles[1].path", "NUL"),
    ("name-newline", GOOD.replace("name: t1", 'name: "t1\\n"'), "name", "ASCII letters"),
    ("tolerance-covers-start", GOOD + "goal_tolerance: 9\n", "goal_tolerance", "already within"),
]


@pytest.mark.parametrize("case, text, field, message", BAD, ids=[b[0] for b in BAD])
def test_bad_world_exits_2_with_file_field_and_problem(case, text, field, message, write_world, capsys):
    path = write_world(text)
    status = main(["run", str(path), "--planner", "apf", "--model", "pointmass"])
    err = capsys.readouterr().err
    assert status == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert str(path) in lines[0]
    assert f": {field}: " in lines[0] if field else True
    assert message in lines[0], lines[0]
    assert "Traceback" not in err


def test_urdf_that_pybullet_cannot_load_is_refused_naming_world_and_field(write_world, capsys):
    bad = write_world("<html><body>not a robot</body></html>", "broken.urdf")  # well-formed, not a URDF
    path = write_world(GOOD + f"  - {{type: urdf, path: {bad.name}, xy: [6, 1]}}\n")
    assert main(["run", str(path), "--planner", "apf", "--model", "pointmass"]) == 2
    err = capsys.readouterr().err
    assert f"{path}: obstacles[1].path: {bad}: PyBullet cannot load" in err


def test_yaml_12_numbers_merge_keys_and_anchors_are_read(write_world):
    text = GOOD.replace("radius: 0.3", "radius: 3e-1") + "  - &c {type: cylinder, xy: [6, -1.5], radius: 2E-1}\n"
    text += "  - {<<: *c, xy: [2, 2.5]}\n"
    world = load_world(write_world(text))
    assert world.obstacles[0].radius == 0.3
    assert world.obstacles[2] == CylinderObstacle((2.0, 2.5), 0.2, 1.0)


def test_special_files_are_refused_not_read(tmp_path, capsys):
    import os

    fifo = tmp_path / "pipe.yaml"
    os.mkfifo(fifo)
    assert main(["run", str(fifo), "--planner", "apf"]) == 2
    assert "not a regular file" in capsys.readouterr().err


def test_argparse_errors_are_one_line_exit_2(capsys):
    for argv in (["run", "fig5a", "--seed", "abc"], ["run"], ["frobnicate"], ["run", "fig5a", "--model", "gazebo"]):
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert len(err.strip().splitlines()) == 1, err


def test_negative_seed_is_a_usage_error(capsys):
    assert main(["run", "fig5a", "--planner", "apf", "--seed", "-1"]) == 2
    assert "--seed must be an integer from 0 to" in capsys.readouterr().err


def test_missing_file_and_unknown_bundled_name(capsys):
    assert main(["run", "/nonexistent/w.yaml", "--planner", "apf"]) == 2
    assert "/nonexistent/w.yaml: no such world file" in capsys.readouterr().err
    assert main(["run", "fig5", "--planner", "apf"]) == 2
    assert "did you mean" in capsys.readouterr().err


def test_console_script_reports_bad_world_without_traceback(write_world):
    path = write_world(GOOD.replace("radius: 0.3", "radius: -1"))
    proc = subprocess.run([sys.executable, "-m", "testbed", "run", str(path), "--json"],
                          capture_output=True, text=True, cwd=REPO)
    assert proc.returncode == 2
    assert proc.stdout == ""
    assert proc.stderr.strip() == f"testbed: error: {path}: obstacles[0].radius: must be positive, got -1"


def test_worlds_command_lists_bundled_worlds_with_descriptions(capsys):
    assert main(["worlds"]) == 0
    out = capsys.readouterr().out
    for name in bundled_worlds():
        assert name in out
    assert "GNRON" in out


def test_unresolvable_paths_are_one_line_errors(write_world, tmp_path, capsys):
    import os

    os.symlink(tmp_path / "loop.urdf", tmp_path / "loop.urdf")
    path = write_world(GOOD + "  - {type: urdf, path: loop.urdf, xy: [6, 1]}\n")
    assert main(["run", str(path), "--planner", "apf", "--model", "pointmass"]) == 2
    assert "obstacles[1].path" in capsys.readouterr().err
    path = write_world(GOOD + f"  - {{type: urdf, path: {'x' * 300}.urdf, xy: [6, 1]}}\n")
    assert main(["run", str(path), "--planner", "apf", "--model", "pointmass"]) == 2
    assert "obstacles[1].path" in capsys.readouterr().err
    assert main(["run", str(tmp_path / ("y" * 300 + ".yaml")), "--planner", "apf"]) == 2
    assert "Traceback" not in capsys.readouterr().err
