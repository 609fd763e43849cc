"""Property-based tests of what users type and write: the world loader and the command line.

Whatever the input, the answer is a world or one line naming the problem (exit 2): never a
traceback, never a hang. Example counts are bounded so `make test` keeps its time.
"""

from __future__ import annotations

import copy
import signal
from contextlib import contextmanager
from pathlib import Path

import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from testbed import errors
from testbed.cli import main
from testbed.scenario.library import bundled_worlds
from testbed.scenario.world import load_world

FUZZ = settings(max_examples=60, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.function_scoped_fixture])
FEW = settings(max_examples=20, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.function_scoped_fixture])


@contextmanager
def within(seconds: int):
    """Fail, instead of hanging, past `seconds`: a hang guard, set 10x or more above what an example takes on a
    quiet machine, so that a loaded one never fails a correct example."""
    def alarm(signum, frame):
        raise AssertionError(f"no answer within {seconds} s: a hang")

    previous = signal.signal(signal.SIGALRM, alarm)
    signal.alarm(seconds)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)


scalars = st.one_of(st.none(), st.booleans(), st.integers(-10**12, 10**12),
                    st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=40))
documents = st.recursive(scalars, lambda inner: st.one_of(st.lists(inner, max_size=5),
                                                          st.dictionaries(st.text(max_size=12), inner, max_size=6)),
                         max_leaves=25)


def _load(path: Path) -> None:
    try:
        load_world(path)
    except errors.TestbedError as exc:
        message = str(exc)
        assert "\n" not in message and str(path) in message, message


@FUZZ
@given(documents)
def test_any_yaml_document_is_a_world_or_one_line_naming_the_file(tmp_path, document):
    path = tmp_path / "w.yaml"
    path.write_text(yaml.safe_dump(document))
    with within(120):
        _load(path)


@FUZZ
@given(st.binary(max_size=400))
def test_any_bytes_are_a_world_or_one_line_naming_the_file(tmp_path, data):
    path = tmp_path / "w.yaml"
    path.write_bytes(data)
    with within(120):
        _load(path)


def _valid() -> dict:
    return yaml.safe_load(bundled_worlds()["fig5b"].read_text())


MOVING = {"name": "moving", "bounds": [-5, -5, 12, 5], "start": [0, 0], "goal": [10, 0], "obstacles": [
    {"type": "cylinder", "xy": [6, 2], "radius": 0.5},
    {"type": "cylinder", "radius": 0.3, "motion": {"keyframes": [[0, 3, -3], [2.5, 3, 3], [4, 5, 0], [6, 3, -3]],
                                                   "interpolation": "spline", "repeat": "loop"}},
    {"type": "box", "xy": [8, -2], "size": [0.5, 0.8], "motion": {"velocity": [0.4, 0.9], "bounce": True}},
    {"type": "cylinder", "radius": 0.3, "motion": {"waypoints": [[5, -4], [5, 4], [7, 4]], "speed_m_s": 1.2}},
]}


def _paths(node, prefix=()):
    """Every (path, value) in a nested document."""
    yield prefix, node
    if isinstance(node, dict):
        for k, v in node.items():
            yield from _paths(v, (*prefix, k))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            yield from _paths(v, (*prefix, i))


REPLACEMENTS = st.one_of(st.sampled_from([None, True, "", "x" * 5000, "ü€𝄞" * 300,
                                          1e308, -1e308, float("nan"), float("inf"), -1.0, 0, -5, 10**30, [], {},
                                          [1, 2, 3], {"type": "cylinder"}, "\x00\x01\x02", "../../../etc/passwd"]),
                         scalars)


@st.composite
def mutated_worlds(draw, base=None):
    world = copy.deepcopy(base) if base is not None else _valid()
    for _ in range(draw(st.integers(1, 3))):
        paths = [p for p, _ in _paths(world) if p]
        if not paths:
            break
        path = draw(st.sampled_from(paths))
        parent = world
        for key in path[:-1]:
            parent = parent[key]
        if draw(st.booleans()) and isinstance(parent, dict):
            del parent[path[-1]]  # a key dropped
        else:
            parent[path[-1]] = copy.deepcopy(draw(REPLACEMENTS))  # a type swapped, a number made huge, NaN...
    return world


@FUZZ
@given(mutated_worlds())
def test_a_mutated_world_loads_or_is_refused_in_one_line(tmp_path, world):
    path = tmp_path / "w.yaml"
    path.write_text(yaml.safe_dump(world, allow_unicode=True))
    with within(120):
        _load(path)


@FUZZ
@given(mutated_worlds(MOVING))
def test_a_mutated_moving_world_loads_or_is_refused_in_one_line(tmp_path, world):
    """The motion keys mutated too: times, forms, speeds, repeats, points dropped or swapped for junk."""
    path = tmp_path / "w.yaml"
    path.write_text(yaml.safe_dump(world, allow_unicode=True))
    with within(120):
        _load(path)


@FEW
@given(mutated_worlds())
def test_a_mutated_world_runs_or_is_refused_from_the_command_line(tmp_path, capsys, world):
    path = tmp_path / "w.yaml"
    path.write_text(yaml.safe_dump(world, allow_unicode=True))
    with within(900):
        status = main(["run", str(path), "--model", "pointmass", "--json"])
    captured = capsys.readouterr()
    assert status in (0, 1, 2), status  # 1: the episode ran and the planner failed with an error outcome
    assert "Traceback" not in captured.err
    if status == 2:
        assert captured.err.count("\n") == 1 and captured.err.startswith("testbed: error: "), captured.err


COMMANDS = ["worlds", "planners", "robots", "run", "export", "bench", "generate", "import-sdf", "compare"]
TOKENS = st.one_of(st.sampled_from(["--planner", "--robot", "--seed", "--model", "--param", "--json", "--out",
                                    "--suite", "--seeds", "--workers", "--csv", "--count", "--kind", "--video",
                                    "--plot", "--backend", "--address", "--soak", "--scaling", "fig5a", "barn:9999",
                                    "nowhere.yaml", "-1", "0", "nan", "1e400", "k=", "=", "apf", "dwa@k=2",
                                    "--help-me", "x" * 300, "husky", "compact", "pointmass", "\x00"]),
                   st.text(max_size=15))


@FEW
@given(st.sampled_from(COMMANDS), st.lists(TOKENS, max_size=6))
def test_random_argument_lists_exit_0_or_2_without_a_traceback(tmp_path, capsys, monkeypatch, command, rest):
    monkeypatch.chdir(tmp_path)
    argv = [command, *rest]
    if command in ("compare", "bench", "run") and not any(t.startswith("--") for t in rest):
        argv.append("--bogus")  # never a full sweep or benchmark: the point is the parsing and the checks
    with within(900):
        try:
            status = main(argv)
        except SystemExit as exc:  # argparse's --help
            status = exc.code
    err = capsys.readouterr().err
    assert status in (0, 1, 2), (argv, status)
    assert "Traceback" not in err, (argv, err)


@pytest.mark.parametrize("kind, words", [
    ("malformed", "is not well-formed XML"), ("missing mesh", "mesh 'meshes/none.obj': no such file"),
    ("escaping mesh", "mesh '../../../../etc/passwd' resolves outside the world file's folder"),
    ("huge mesh", "mesh 'huge.obj' is 65 MiB, over the 64 MiB a mesh may be"),
    ("no collision", "this URDF has no collision shape")])
def test_a_bad_urdf_obstacle_is_one_line(tmp_path, capsys, kind, words):
    mesh = {"missing mesh": "meshes/none.obj", "escaping mesh": "../../../../etc/passwd",
            "huge mesh": "huge.obj"}.get(kind, "")
    if kind == "huge mesh":
        with open(tmp_path / "huge.obj", "wb") as f:
            f.truncate(65 * 2**20)  # sparse: costs no disk
    text = {"malformed": "<robot name='x'><link name='a'>",
            "no collision": "<robot name='x'><link name='a'><visual><geometry><box size='1 1 1'/></geometry>"
                            "</visual></link></robot>"}.get(
        kind, f"<robot name='x'><link name='a'><collision><geometry><mesh filename='{mesh}'/></geometry>"
              "</collision></link></robot>")
    (tmp_path / "thing.urdf").write_text(text)
    world = _valid()
    world["obstacles"] = [{"type": "urdf", "path": "thing.urdf", "xy": [5, 1]}]
    path = tmp_path / "w.yaml"
    path.write_text(yaml.safe_dump(world))
    with within(600):
        status = main(["run", str(path), "--model", "pointmass"])
    err = capsys.readouterr().err
    assert status == 2 and err.count("\n") == 1 and "thing.urdf" in err and "Traceback" not in err, err
    assert words in err, err
