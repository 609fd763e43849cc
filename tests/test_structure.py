"""The project's shape: no import cycles, types and metrics declared once, plugins, discovery."""

from __future__ import annotations

import ast
import json
import os
import sqlite3
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from conftest import REPO
from planners.geometry import Circle, GrownShape, Rectangle
from testbed.cli import main
from testbed.evaluation.metrics import METRICS, EpisodeRecord, compute_metrics, metric_names
from testbed.results.store import ResultsDB
from testbed.scenario.obstacles import obstacle_types
from testbed.scenario.shapes import world_shapes
from testbed.scenario.world import load_world


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(REPO).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _imports(path: Path, modules: set[str]) -> set[str]:
    """Project modules a file imports, at the top or inside functions (`from a import b` may name a module)."""
    found: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names = [node.module] + [f"{node.module}.{a.name}" for a in node.names]
        else:
            continue
        for name in names:
            while name and name not in modules:
                name = name.rpartition(".")[0]
            if name:
                found.add(name)
    return found


def test_no_import_cycles():
    files = [p for top in ("testbed", "planners") for p in (REPO / top).rglob("*.py")]
    modules = {_module_name(p): p for p in files}
    graph = {m: _imports(p, set(modules)) - {m} for m, p in modules.items()}
    # Tarjan's strongly connected components: any component of more than one module is a cycle.
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    cycles: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                cycles.append(sorted(component))

    for v in graph:
        if v not in index:
            visit(v)
    assert len(modules) > 30 and cycles == []


def test_the_cycle_finder_finds_a_cycle(tmp_path):
    (tmp_path / "a.py").write_text("def f():\n    from b import g\n")
    (tmp_path / "b.py").write_text("import a\n")
    modules = {"a", "b"}
    assert _imports(tmp_path / "a.py", modules) == {"b"} and _imports(tmp_path / "b.py", modules) == {"a"}


# --- obstacle types -------------------------------------------------------------------------

ALL_TYPES = """
name: every-type
bounds: [-1, -3, 12, 3]
start: [0, 0]
goal: [10, 0]
obstacles:
  - {type: cylinder, xy: [3, 1.5], radius: 0.4}
  - {type: box, xy: [6, -1.5], size: [1.0, 0.6], yaw: 0.5}
  - {type: urdf, path: crate.urdf, xy: [8, 1.8], yaw: 0.3}
"""

CRATE = """<?xml version="1.0"?>
<robot name="crate"><link name="body">
<inertial><mass value="0"/><inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/></inertial>
<collision><origin xyz="0 0 0.25"/><geometry><box size="0.6 0.4 0.5"/></geometry></collision>
</link></robot>
"""


@pytest.fixture
def every_type_world(tmp_path):
    (tmp_path / "crate.urdf").write_text(CRATE)
    path = tmp_path / "every.yaml"
    path.write_text(ALL_TYPES)
    return load_world(path)


def test_every_obstacle_type_declares_each_part_once(every_type_world):
    types = obstacle_types()
    assert sorted(types) == ["box", "cylinder", "urdf"]
    for obstacle in every_type_world.obstacles:
        cls = types.get(obstacle.kind)
        assert isinstance(obstacle, cls)
        assert Path(obstacle.urdf_path()).is_file()
        assert obstacle.to_data()["type"] == obstacle.kind
    shapes = world_shapes(every_type_world)
    assert shapes[0] == Circle((3.0, 1.5), 0.4)
    assert shapes[1] == Rectangle((6.0, -1.5), (0.5, 0.3), 0.5)
    assert isinstance(shapes[2], Rectangle) and shapes[2].half_extents == pytest.approx((0.3, 0.2), abs=2e-3)  # AABB margin


def test_to_data_writes_a_world_that_loads_back_the_same(every_type_world, tmp_path):
    import yaml

    data = {"name": "again", "bounds": list(every_type_world.bounds), "start": list(every_type_world.start),
            "goal": list(every_type_world.goal), "obstacles": [o.to_data() for o in every_type_world.obstacles]}
    path = tmp_path / "again.yaml"
    path.write_text(yaml.safe_dump(data))
    assert load_world(path).obstacles == every_type_world.obstacles


def test_outlines_lie_on_the_shapes_boundaries():
    from planners.geometry import signed_distance

    for shape in (Circle((1.0, 2.0), 0.5), Rectangle((0.0, 0.0), (1.0, 0.4), 0.7)):
        assert np.max(np.abs(signed_distance(shape, shape.outline()))) < 1e-12
        grown = GrownShape(shape, 0.3)
        assert np.max(np.abs(grown.signed_distance(grown.outline()))) < 1e-12


def test_every_consumer_takes_every_type(every_type_world, tmp_path):
    """The point-mass model, the plots, the top-down view and an episode in PyBullet, on one world of each type."""
    from testbed.episode.runner import run_episode
    from testbed.reporting import plots
    from testbed.reporting.topdown import TopDownRenderer

    result = run_episode(every_type_world, "apf-tangential", robot="compact", model="pointmass")
    assert result.outcome == "goal"
    fig, ax = plots.figure()
    plots.draw_world(ax, every_type_world, 0.34)
    plots.save(fig, tmp_path / "world.png")
    frame = TopDownRenderer(every_type_world).frame((0.0, 0.0, 0.0), 0.34)
    assert frame.shape == (480, 640, 3) and (frame < 128).any()


# --- metrics --------------------------------------------------------------------------------


def _record(**overrides) -> EpisodeRecord:
    trajectory = np.array([[0.0, 0, 0, 0], [1.0, 3, 0, 0], [2.0, 3, 4, 0]])
    values = dict(outcome="goal", trajectory=trajectory, time_s=2.0, collisions=0, min_clearance_m=0.5,
                  optimal_length_m=5.0, step_ms=[1.0, 3.0], control_period_s=0.05, estimate_ms=[2.0],
                  estimation={"centre_errors_m": [0.1, 0.3], "coverage": 0.5},
                  planning_time_s=0.25, wall_time_s=1.5)
    values.update(overrides)
    return EpisodeRecord(**values)


def test_metrics_from_a_hand_made_record():
    m = compute_metrics(_record())
    assert set(m) == set(metric_names())
    assert m["path_length_m"] == pytest.approx(7.0) and m["length_ratio"] == pytest.approx(1.4)
    assert m["steps"] == 2 and m["mean_speed_m_s"] == pytest.approx(3.5)
    assert m["mean_step_ms"] == 2.0 and m["max_step_ms"] == 3.0
    assert m["estimation_error_mean_m"] == pytest.approx(0.2) and m["obstacles_seen"] == 2
    assert m["estimate_coverage"] == 0.5 and m["surface_error_mean_m"] is None
    assert m["spl"] == pytest.approx(5.0 / 7.0) and m["barn_score"] is None
    assert m["barn_score_2022"] is None
    failed = compute_metrics(_record(outcome="collision", optimal_length_m=float("inf")))
    assert failed["length_ratio"] is None and failed["optimal_length_m"] is None and failed["spl"] is None
    assert compute_metrics(_record(outcome="timeout", benchmark_optimal_time_s=1.0))["barn_score"] == 0.0
    assert m["time_ratio"] is None and m["time_in_danger"] is None and m["min_mover_clearance_m"] is None
    assert m["collision_by"] is None


def test_motion_metrics_from_a_hand_made_record():
    # 2 s for a 5 m optimum at 5 m/s (1 s): twice its time. Two of four steps nearer a mover than 0.2 m.
    m = compute_metrics(_record(top_speed_m_s=5.0, mover_clearances_m=[1.0, 0.15, 0.1, 0.5]))
    assert m["time_ratio"] == pytest.approx(2.0)
    assert m["time_in_danger"] == 0.5 and m["min_mover_clearance_m"] == 0.1
    hit = compute_metrics(_record(outcome="collision", collision_by="obstacle", mover_clearances_m=[0.3, -0.01]))
    assert hit["collision_by"] == "obstacle" and hit["time_ratio"] is None and hit["time_in_danger"] == 0.5


# Both BARN rules by hand, the episode taking 2.0 s on BARN's clock (moved 0.1 m at t = 0.5 s, done at 2.5 s):
# (optimal time OT, 2x-rule score, 4x-rule score).
BARN_TRAJECTORY = np.array([[0.0, 0, 0, 0], [0.5, 0.1, 0, 0], [2.5, 3.0, 0, 0]])
BARN_CASES = [
    (2.0, 0.5, 0.25),     # faster than 2 OT (t = 1 OT): clipped up to 2 OT = 4 s -> 0.5; to 4 OT = 8 s -> 0.25
    (0.8, 0.4, 0.25),     # between 2 OT and 4 OT (t = 2.5 OT): 0.8 / 2.0 = 0.4 under the 2x rule; 0.8 / 3.2
    (0.4, 0.2, 0.2),      # between 4 OT and 8 OT (t = 5 OT): both 0.4 / 2.0
    (0.2, 0.125, 0.125),  # slower than 8 OT (t = 10 OT): both clipped down to 8 OT = 1.6 s -> 0.2 / 1.6
]


@pytest.mark.parametrize("optimal_time_s, current, rule_2022", BARN_CASES)
def test_both_barn_scores_by_hand(optimal_time_s, current, rule_2022):
    m = compute_metrics(_record(trajectory=BARN_TRAJECTORY, time_s=2.5, benchmark_optimal_time_s=optimal_time_s))
    assert m["barn_time_s"] == 2.0
    assert m["barn_score"] == pytest.approx(current, abs=1e-12)
    assert m["barn_score_2022"] == pytest.approx(rule_2022, abs=1e-12)
    failed = compute_metrics(_record(outcome="collision", trajectory=BARN_TRAJECTORY, time_s=2.5,
                                     benchmark_optimal_time_s=optimal_time_s))
    assert failed["barn_score"] == 0.0 and failed["barn_score_2022"] == 0.0


def test_barn_clock_starts_when_the_base_has_first_moved_a_tenth_of_a_metre():
    """As the benchmark's run.py: 0.05 m at t = 1 s, 0.1 m at t = 2 s (the clock starts), the end at t = 3 s."""
    trajectory = np.array([[0.0, 0, 0, 0], [1.0, 0.05, 0, 0], [2.0, 0.0, 0.1, 0], [3.0, 1.0, 1.0, 0]])
    m = compute_metrics(_record(trajectory=trajectory, time_s=3.0, benchmark_optimal_time_s=0.4))
    assert m["barn_time_s"] == 1.0
    assert m["barn_score"] == pytest.approx(0.4)  # 0.4 / clip(1.0, 0.8, 3.2)
    assert m["barn_score_2022"] == pytest.approx(0.25)  # 0.4 / clip(1.0, 1.6, 3.2)
    still = compute_metrics(_record(trajectory=trajectory[:2], time_s=1.0, outcome="stuck", benchmark_optimal_time_s=1))
    assert still["barn_time_s"] == 0.0 and still["barn_score"] == 0.0
    assert compute_metrics(_record())["barn_time_s"] is None  # not a benchmark world


def test_the_2022_score_derived_from_the_current_one_is_the_computed_one_to_the_bit():
    """What the store's migration writes into rows stored before the 2022 rule had a column."""
    from testbed.evaluation.metrics import barn_score, barn_score_2022_from_current

    rng = np.random.default_rng(19)
    for optimal, t, ok in zip(rng.uniform(1, 10, 2000), rng.uniform(0.1, 100, 2000), rng.random(2000) < 0.8):
        assert barn_score_2022_from_current(barn_score(ok, t, optimal, 2.0)) == barn_score(ok, t, optimal, 4.0)
    assert barn_score_2022_from_current(None) is None


def test_the_metrics_table_drives_json_store_and_export(tmp_path):
    out = subprocess.run([sys.executable, "-m", "testbed", "run", "fig5a", "--model", "pointmass", "--json"],
                         capture_output=True, text=True, cwd=REPO, check=True)
    data = json.loads(out.stdout)
    assert all(name in data for name in metric_names())
    with ResultsDB(tmp_path / "results.sqlite") as db:
        columns = {row[1] for row in db.conn.execute("PRAGMA table_info(episodes)")}
    assert set(metric_names()) <= columns
    assert {"numpy_version", "opencv_version", "pybullet_version", "ompl_version", "numpy_simd"} <= columns
    report_columns = [m.report for m in METRICS if m.report]
    assert "median length ratio" in report_columns


def test_every_row_records_the_simd_extensions_numpy_dispatches_to_there(tmp_path):
    """Two machines' rows of one seed agree to the bit only where NumPy dispatches to the same SIMD extensions: each
    row says which (a run with one turned off by NumPy's own variable says so too)."""
    from testbed.experiments.compare import run_suite
    from testbed.experiments.jobs import make_jobs, numpy_simd
    from testbed.scenario.library import bundled_worlds

    jobs = make_jobs([load_world(bundled_worlds()["fig1a"])], ["apf"], {}, "husky", [0], "pointmass", tmp_path, "none")
    with ResultsDB(tmp_path / "results.sqlite") as db:
        run_suite(jobs, db, workers=1)
        (row,) = list(db.rows())
    found = numpy_simd().split()
    assert row["numpy_simd"] == " ".join(found)
    if not found:
        pytest.skip("NumPy dispatches to no SIMD extension on this machine")
    code = "from testbed.experiments.jobs import numpy_simd; print(numpy_simd())"
    off = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=REPO, check=True,
                         env={**os.environ, "NPY_DISABLE_CPU_FEATURES": found[-1]}).stdout.split()
    assert found[-1] not in off and set(off) <= set(found)


OLD_SCHEMA = """CREATE TABLE episodes (key TEXT PRIMARY KEY, world_file TEXT, world_sha256 TEXT, project_version TEXT,
pybullet_version TEXT, ompl_version TEXT, video TEXT, created_at TEXT, world, planner, robot, seed, model, outcome,
success, message, time_s, steps, path_length_m, optimal_length_m, length_ratio, min_clearance_m, collisions,
mean_speed_m_s, mean_abs_curvature_per_m, heading_change_rad_per_m, mean_step_ms, max_step_ms, mean_estimate_ms,
estimation_error_mean_m, estimation_error_max_m, obstacles_seen, planning_time_s, wall_time_s, params, planner_stats,
trajectory BLOB, global_path BLOB, video_frames, render_s);
CREATE TABLE meta (name TEXT PRIMARY KEY, value TEXT);
INSERT INTO meta VALUES ('schema_version', '1');
INSERT INTO episodes (key, world, planner, robot, seed, model, outcome, success, message, time_s, params,
planner_stats) VALUES ('k-old', 'fig5a', 'apf', 'husky', 0, 'pointmass', 'goal', 1, '', 13.6, '{}', '{}');
"""


def test_a_database_of_the_previous_schema_is_migrated_and_keeps_its_rows(tmp_path):
    """The schema of the paper-suite release: the columns added since are added, the rows kept."""
    path = tmp_path / "results.sqlite"
    with sqlite3.connect(path) as conn:
        conn.executescript(OLD_SCHEMA)
    with ResultsDB(path) as db:
        # Since then: two version columns and NumPy's SIMD extensions, what the planner knew of the map, and eighteen metrics (SPL, BARN's clock
        # and two scores, surface error, coverage, the 95th-percentile step, the late steps, who moved into whom and
        # what the robot was doing then, the time ratio, the clearance to movers, the time in danger and the four of
        # tracking).
        assert set(db.added_columns) == {"numpy_version", "opencv_version", "numpy_simd", "map", "spl", "barn_time_s",
                                         "barn_score", "barn_score_2022", "surface_error_mean_m", "surface_error_p95_m",
                                         "estimate_coverage", "p95_step_ms", "deadline_misses", "collision_by",
                                         "collision_robot_motion", "time_ratio", "min_mover_clearance_m", "time_in_danger",
                                         "mover_velocity_error_m_s", "track_latency_s", "movers_tracked",
                                         "phantom_fraction"}
        assert db.keys() == {"k-old"}
        assert next(db.rows())["time_s"] == 13.6
        db.insert("k-new", {"world": "fig5a", "outcome": "goal", "success": True, "time_s": 1.0, "params": {},
                            "planner_stats": {}}, {"numpy_version": "2"})
    with ResultsDB(path) as db:
        assert db.added_columns == [] and db.keys() == {"k-old", "k-new"}


BARN_ROWS = [("k-fast", 1, 0.5), ("k-mid", 1, 0.4), ("k-slow", 1, 0.2), ("k-fail", 0, 0.0), ("k-none", 1, None)]


def test_a_database_from_before_the_2022_rule_gets_it_from_its_stored_scores(tmp_path):
    """Rows stored with only the current BARN score get the 2022 one (exactly: the current capped at 0.25), both
    when the database is opened to write (the column added and filled) and when it is only read (an export)."""
    path = tmp_path / "results.sqlite"
    with ResultsDB(path) as db:
        for key, success, score in BARN_ROWS:
            db.insert(key, {"world": "barn:0", "outcome": "goal" if success else "collision", "success": bool(success),
                            "time_s": 5.0, "barn_score": score, "params": {}, "planner_stats": {}}, {})
    with sqlite3.connect(path) as conn:
        conn.execute("ALTER TABLE episodes DROP COLUMN barn_score_2022")  # as a release before it wrote it
    expected = {"k-fast": 0.25, "k-mid": 0.25, "k-slow": 0.2, "k-fail": 0.0, "k-none": None}
    with ResultsDB(path, read_only=True) as db:
        assert {r["key"]: r["barn_score_2022"] for r in db.rows()} == expected
    with sqlite3.connect(path) as conn:  # reading wrote nothing
        assert "barn_score_2022" not in {row[1] for row in conn.execute("PRAGMA table_info(episodes)")}
    with ResultsDB(path) as db:
        assert db.added_columns == ["barn_score_2022"]
    with sqlite3.connect(path) as conn:
        assert dict(conn.execute("SELECT key, barn_score_2022 FROM episodes").fetchall()) == expected


# --- discovery and plugins ------------------------------------------------------------------


def test_planners_robots_and_version(capsys):
    assert main(["planners", "--json"]) == 0
    listed = {p["name"]: p for p in json.loads(capsys.readouterr().out)}
    assert {"apf", "apf-improved", "apf-tangential", "rrtstar"} <= set(listed)
    assert listed["apf-tangential"]["params"]["rho_0_m"] == 1.5 and listed["rrtstar"]["uses_map"]
    assert main(["robots"]) == 0
    assert "compact" in capsys.readouterr().out
    assert main(["--version"]) == 0
    from testbed import __version__

    assert capsys.readouterr().out.strip() == f"testbed {__version__}"
    assert main(["run", "--help"]) == 0
    help_text = capsys.readouterr().out
    assert "apf-tangential" in help_text and "husky, compact" in help_text and "default" in help_text


PLUGIN = '''
from dataclasses import dataclass
from planners.base import Command, Planner, PlannerEntry
import numpy as np

@dataclass(frozen=True)
class P:
    speed: float = 0.5

class Straight(Planner):
    def act(self, obs):
        d = np.asarray(self.task.goal_m) - obs.position_m
        return Command(d / np.linalg.norm(d), self.params.speed, 0.0)

def entries():
    return [PlannerEntry(NAME, "drives straight at the goal", P, Straight, False)]
'''


def _plugin_site(tmp_path: Path, name: str) -> Path:
    """A folder with a plugin module and an installed distribution's metadata naming it as an entry point."""
    site = tmp_path / "site"
    site.mkdir()
    (site / "my_plugin.py").write_text(textwrap.dedent(PLUGIN).replace("NAME", repr(name)))
    info = site / "my_plugin-1.0.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: my-plugin\nVersion: 1.0\n")
    (info / "entry_points.txt").write_text("[testbed.planners]\nstraight = my_plugin\n")
    return site


def _testbed(site: Path, *argv: str, env_modules: str = "") -> subprocess.CompletedProcess:
    import os

    env = dict(os.environ, PYTHONPATH=str(site), TESTBED_PLANNER_MODULES=env_modules)
    return subprocess.run([sys.executable, "-m", "testbed", *argv], capture_output=True, text=True, cwd=REPO, env=env)


def test_a_planner_plugin_through_an_entry_point(tmp_path):
    site = _plugin_site(tmp_path, "straight")
    listed = _testbed(site, "planners")
    assert listed.returncode == 0 and "straight: drives straight at the goal" in listed.stdout
    run = _testbed(site, "run", "fig2", "--planner", "straight", "--model", "pointmass", "--param", "speed=0.7",
                   "--json")
    assert run.returncode in (0, 1), run.stderr
    assert json.loads(run.stdout)["params"] == {"speed": 0.7}


@pytest.mark.parametrize("name, problem", [("apf", "is a built-in planner's"), ("Bad Name!", "must be 1-40 of")])
def test_plugin_names_are_validated(tmp_path, name, problem):
    proc = _testbed(_plugin_site(tmp_path, name), "planners")
    assert proc.returncode == 2 and problem in proc.stderr and "Traceback" not in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1


def test_a_missing_plugin_module_is_one_line(tmp_path):
    site = tmp_path / "empty"
    site.mkdir()
    proc = _testbed(site, "run", "fig2", env_modules="no_such_module")
    assert proc.returncode == 2 and "no_such_module" in proc.stderr and "Traceback" not in proc.stderr


# --- the env contract and its wrappers ------------------------------------------------------


def _pointmass_env(world_name: str = "fig5a"):
    from testbed.episode.envs import PointMassEnv
    from testbed.scenario.library import bundled_worlds
    from testbed.scenario.robots import get_robot

    return PointMassEnv(load_world(bundled_worlds()[world_name]), get_robot("husky"))


def test_reset_and_step_follow_gymnasium_shapes():
    from planners.base import Command

    env = _pointmass_env()
    obs, info = env.reset(seed=3)
    assert isinstance(info, dict) and obs.position_m.tolist() == list(env.world.start)
    obs, terminated, truncated, info = env.step(Command(np.array([1.0, 0.0]), 1.0, 0.0))
    assert not terminated and not truncated and info["outcome"] is None
    assert obs.position_m[0] == pytest.approx(env.world.start[0] + 0.2)


def test_stuck_limit_ends_a_vanishing_force_at_once_and_no_progress_after_its_window():
    from planners.base import Command
    from testbed.episode.wrappers import StuckLimit

    env = StuckLimit(_pointmass_env())
    env.reset(seed=0)
    obs, terminated, truncated, info = env.step(Command(np.zeros(2), 0.0, 0.0))
    assert (terminated, truncated, info["outcome"]) == (False, True, "stuck") and "vanishing" in info["message"]
    assert env.time_s == 0.0  # the inner env was never stepped

    env.reset(seed=0)
    steps = 0
    while True:  # back and forth: the particle moves but never gets nearer the goal
        steps += 1
        direction = np.array([0.0, 1.0]) if steps % 2 else np.array([0.0, -1.0])
        _, terminated, truncated, info = env.step(Command(direction, 1.0, 0.0))
        if terminated or truncated:
            break
    assert info["outcome"] == "stuck" and steps == 26  # the window is 25 steps; the 26th passes it


def test_wall_time_limit_is_a_wrapper():
    from planners.base import Command
    from testbed.episode.wrappers import WallTimeLimit

    env = WallTimeLimit(_pointmass_env(), limit_s=0.0, started=0.0)
    env.reset(seed=0)
    _, terminated, truncated, info = env.step(Command(np.array([1.0, 0.0]), 1.0, 0.0))
    assert truncated and info["outcome"] == "error" and "wall-time limit" in info["message"]


def test_planner_stats_is_on_the_base_class():
    from planners.apf import ApfParams, ClassicApf
    from planners.base import Planner

    assert Planner.stats is ClassicApf.stats and ClassicApf(ApfParams()).stats() == {}


def test_the_top_down_frame_draws_the_field_the_panel_and_the_outcome():
    from testbed.reporting import topdown
    from testbed.scenario.library import bundled_worlds
    from testbed.scenario.world import load_world

    world = load_world(bundled_worlds()["fig5a"])
    renderer = topdown.TopDownRenderer(world, topdown.TopDownView(960, 540, panel_px=230))
    pose = (2.0, 0.5, 0.0)
    forces = np.array([[1.0, 0.0], [0.0, 0.0], [0.0, 0.0], [0.0, 1.0]])  # attraction +x, resultant +y
    plain = renderer.frame(pose, 0.3)
    drawn = renderer.frame(pose, 0.3, forces=forces, outcome=("collision at t=3.0 s", False), time_s=3.0)
    cx, cy = renderer.pixels(np.array([pose[:2]]))[0]
    longest = max(40, int(2.5 * 0.3 * renderer.scale))

    def has(colour, rows, cols):
        patch = drawn[rows, cols].astype(int)
        return bool(np.any(np.abs(patch - np.array(colour)).sum(axis=2) < 60))

    attraction, resultant = topdown.FORCES[0][1], topdown.FORCES[3][1]
    assert has(attraction, slice(cy - 2, cy + 3), slice(cx + longest // 2, cx + longest - 4))  # to the right
    assert has(resultant, slice(cy - longest + 4, cy - longest // 2), slice(cx - 3, cx + 4))  # upwards (y up)
    assert not has(attraction, slice(cy - 2, cy + 3), slice(cx - longest, cx - 8))
    assert has(topdown.FAILED, slice(cy - 10, cy + 11), slice(cx - 10, cx + 11))  # the failure's cross
    panel = slice(960 - 230, 960)
    assert (drawn[:, panel] != plain[:, panel]).any()  # the time and the outcome are written in the panel
    assert (drawn[:, :960 - 230][:, :100] == plain[:, :960 - 230][:, :100]).all()  # nothing over the far map
