"""The SDF importer: BARN's real Gazebo files give exactly the CSV's cylinders; the unrepresentable is refused."""

from __future__ import annotations

import csv
import math
from pathlib import Path

import pytest

from conftest import REPO
from testbed.errors import WorldError
from testbed.scenario.barn import GOAL, START, world_data
from testbed.scenario.obstacles import BoxObstacle, CylinderObstacle
from testbed.scenario.sdf import barn_index, import_sdf, read_sdf_obstacles, sdf_world_data
from testbed.scenario.world import load_world

DATA = REPO / "tests" / "data" / "barn"  # three of BARN's original SDF files and their CSV rows (MIT, LICENSE there)
BARN_WORLDS = (0, 150, 299)


@pytest.fixture(scope="module")
def barn_csv() -> dict[int, list[tuple[float, float, float, float]]]:
    """The benchmark's own cylinder list for the three worlds (the test's reference, not the module's data)."""
    out: dict[int, list[tuple[float, float, float, float]]] = {}
    with open(DATA / "obstacles_0_150_299.csv", newline="") as f:
        for row in csv.DictReader(f):
            out.setdefault(int(row["world"]), []).append(
                (float(row["x"]), float(row["y"]), float(row["radius"]), float(row["height"])))
    return out


def sdf_file(index: int) -> Path:
    return DATA / f"world_{index}.world"


def assert_same_cylinders(got: list[tuple[float, ...]], expected: list[tuple[float, ...]]) -> None:
    assert len(got) == len(expected)
    for g, e in zip(sorted(got), sorted(expected)):
        assert g == pytest.approx(e, abs=1e-6)


# --- the real files ------------------------------------------------------------------------


@pytest.mark.parametrize("index", BARN_WORLDS)
def test_real_barn_sdf_gives_the_csv_cylinders(barn_csv, index):
    obstacles = read_sdf_obstacles(sdf_file(index))
    assert {o["type"] for o in obstacles} == {"cylinder"}
    assert_same_cylinders([(o["xy"][0], o["xy"][1], o["radius"], o["height"]) for o in obstacles], barn_csv[index])


def test_real_barn_files_have_a_state_block_that_agrees(barn_csv):
    """The saved worlds carry a <state> whose model poses are what is read; here they equal the models' own."""
    text = sdf_file(0).read_text()
    assert "<state world_name='default'>" in text
    assert len(read_sdf_obstacles(sdf_file(0))) == len(barn_csv[0]) == 209


@pytest.mark.parametrize("index", BARN_WORLDS)
def test_imported_barn_world_loads_with_the_benchmarks_rules(barn_csv, tmp_path, index):
    out = import_sdf(sdf_file(index), tmp_path / "w.yaml", barn=True)
    assert out == tmp_path / "w.yaml"
    world = load_world(out)
    assert all(isinstance(o, CylinderObstacle) for o in world.obstacles)
    assert_same_cylinders([(*o.xy, o.radius, o.height) for o in world.obstacles], barn_csv[index])
    assert world.start == START == (-2.25, 3.0) and world.goal == GOAL == (-2.25, 13.0)
    assert world.goal_tolerance == 1.0 and world.time_limit_s == 100.0
    assert world.name == f"world_{index}"
    text = out.read_text()
    assert f"benchmark: {{name: barn, index: {index}," in text
    assert text.startswith(f"# Imported by testbed from the Gazebo SDF file world_{index}.world\n")
    assert str(DATA) not in text  # the file name only
    # the same world as the bundled BARN data, obstacle for obstacle
    assert [o.to_data() for o in world.obstacles] == world_data(index)["obstacles"]


def test_import_is_deterministic_and_leaves_no_temporary_files(tmp_path):
    first = import_sdf(sdf_file(0), tmp_path / "a.yaml", barn=True).read_bytes()
    second = import_sdf(sdf_file(0), tmp_path / "a.yaml", barn=True).read_bytes()
    assert first == second
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.yaml"]


def test_own_start_and_goal_give_bounds_around_everything(tmp_path):
    data = sdf_world_data(sdf_file(150), start=(-2.25, 3.0), goal=(10.0, 20.0))
    xs = [o["xy"][0] for o in data["obstacles"]]
    ys = [o["xy"][1] for o in data["obstacles"]]
    assert data["bounds"] == pytest.approx([min(xs) - 0.075 - 2, min(ys) - 0.075 - 2, 10.0 + 2, 20.0 + 2])
    assert data["name"] == "world_150" and "benchmark" not in data
    assert data["description"] == "Imported from the Gazebo SDF file world_150.world: 292 cylinders."
    world = load_world(import_sdf(sdf_file(150), tmp_path / "mine.yaml", start=(-2.25, 3.0), goal=(10.0, 20.0)))
    assert world.goal == (10.0, 20.0) and world.goal_tolerance == 0.3  # the world-file defaults


def test_barn_index_from_the_file_name():
    assert barn_index(Path("x/world_12.world")) == 12
    assert barn_index(Path("world_12.sdf")) is None and barn_index(Path("other.world")) is None


def test_the_module_never_reads_the_shared_folder():
    assert "/" + "work/shared" not in (REPO / "testbed" / "scenario" / "sdf.py").read_text()


def test_no_test_reads_a_path_outside_the_repository():
    """A test that needs a file another machine lacks checks nothing there: inputs live in tests/data."""
    outside = ("/" + "work/", "../" + "shared", "shared/" + "benchmarks", "/" + "home/")
    offenders = [f"{p.name}: {word}" for p in sorted((REPO / "tests").glob("*.py")) for word in outside
                 if word in p.read_text()]
    assert not offenders, offenders
    assert sorted(p.name for p in DATA.iterdir()) == ["LICENSE", "README.md", "obstacles_0_150_299.csv",
                                                      "world_0.world", "world_150.world", "world_299.world"]


# --- hand-written SDF ------------------------------------------------------------------------


def sdf(models: str, state: str = "") -> str:
    return f"""<?xml version="1.0"?>
<sdf version="1.6">
  <world name="default">
    <light name="sun" type="directional"><pose>0 0 10 0 0 0</pose></light>
    <model name="ground_plane"><static>1</static><link name="link">
      <collision name="collision"><geometry><plane><normal>0 0 1</normal><size>100 100</size></plane></geometry></collision>
    </link></model>
    {models}
    {state}
  </world>
</sdf>
"""


def model(name: str, geometry: str, *, pose: str = "0 0 0 0 0 0", link_pose: str = "", collision_pose: str = "",
          static: str = "<static>1</static>") -> str:
    link_pose = f"<pose>{link_pose}</pose>" if link_pose else ""
    collision_pose = f"<pose>{collision_pose}</pose>" if collision_pose else ""
    return (f'<model name="{name}">{static}<pose frame="">{pose}</pose><link name="link">{link_pose}'
            f'<collision name="collision">{collision_pose}<geometry>{geometry}</geometry></collision>'
            f'<visual name="visual"><geometry>{geometry}</geometry></visual></link></model>')


CYLINDER = "<cylinder><radius>0.2</radius><length>1.5</length></cylinder>"
BOX = "<box><size>2 1 0.5</size></box>"


@pytest.fixture
def write_sdf(write_world):
    """conftest's `write_world`, with an SDF file's name."""
    return lambda text, name="small.world": write_world(text, name)


def test_box_pose_composes_model_link_and_collision(write_sdf):
    # model at (1, 2) turned +90 deg; link 1 m ahead of it, turned another +90 deg, so at (1, 3) facing -x;
    # collision 0.5 m ahead of the link (so 0.5 m towards -x: (0.5, 3)), turned back by 0.25 rad.
    path = write_sdf(sdf(model("crate", BOX, pose=f"1 2 0 0 0 {math.pi / 2!r}", link_pose=f"1 0 0 0 0 {math.pi / 2!r}",
                               collision_pose="0.5 0 0.25 0 0 -0.25")))
    [box] = read_sdf_obstacles(path)
    assert box["type"] == "box" and box["size"] == [2.0, 1.0] and box["height"] == 0.5
    assert box["xy"] == pytest.approx([0.5, 3.0], abs=1e-12)
    assert box["yaw"] == pytest.approx(math.pi - 0.25, abs=1e-12)


def test_box_with_model_yaw_and_link_offset_loads_as_a_box(write_sdf, tmp_path):
    path = write_sdf(sdf(model("crate", BOX, pose="3 0 0 0 0 0.5", link_pose="0 2 0 0 0 0")))
    out = import_sdf(path, tmp_path / "small.yaml", start=(0.0, 0.0), goal=(8.0, 0.0))
    [box] = load_world(out).obstacles
    # (3, 0) + rot(0.5) (0, 2) = (3 - 2 sin 0.5, 2 cos 0.5)
    assert box == BoxObstacle((pytest.approx(3 - 2 * math.sin(0.5), abs=1e-6), pytest.approx(2 * math.cos(0.5), abs=1e-6)),
                              (2.0, 1.0), pytest.approx(0.5), 0.5)


def test_cylinder_fields_order_and_skips(write_sdf):
    lamp = '<model name="lamp"><static>1</static><link name="link"><visual name="v"><geometry><sphere><radius>1</radius></sphere></geometry></visual></link></model>'
    path = write_sdf(sdf(model("b", CYLINDER, pose="1 2 0.75 0 0 3") + lamp + model("a", BOX, pose="4 5 0 0 0 0")))
    obstacles = read_sdf_obstacles(path)  # ground plane, light and the visual-only model are not obstacles
    assert obstacles == [{"type": "cylinder", "xy": [1.0, 2.0], "radius": 0.2, "height": 1.5},
                         {"type": "box", "xy": [4.0, 5.0], "size": [2.0, 1.0], "yaw": 0.0, "height": 0.5}]


def test_state_model_pose_overrides_the_models_own(write_sdf):
    state = ('<state world_name="default"><model name="post"><pose frame="">5 6 0 0 0 0</pose><scale>1 1 1</scale>'
             '<link name="link"><pose frame="">5 6 0 0 0 0</pose></link></model></state>')
    [cylinder] = read_sdf_obstacles(write_sdf(sdf(model("post", CYLINDER, pose="1 1 0 0 0 0"), state)))
    assert cylinder["xy"] == [5.0, 6.0]


def test_name_and_description(write_sdf):
    data = sdf_world_data(write_sdf(sdf(model("p", CYLINDER)), name="my world.v2.world"), start=(-3, 0), goal=(3, 0))
    assert data["name"] == "my-world-v2"
    assert data["description"] == "Imported from the Gazebo SDF file my world.v2.world: 1 cylinder."
    assert data["bounds"] == [-5.0, -2.2, 5.0, 2.2]
    with pytest.raises(WorldError, match="name"):
        sdf_world_data(write_sdf(sdf(model("p", CYLINDER))), start=(-3, 0), goal=(3, 0), name="a b")


def test_without_barn_start_and_goal_are_required(write_sdf):
    path = write_sdf(sdf(model("p", CYLINDER)))
    with pytest.raises(WorldError, match=r": start: is required"):
        sdf_world_data(path, goal=(3, 0))
    with pytest.raises(WorldError, match=r": goal: must be two finite numbers"):
        sdf_world_data(path, start=(0, 0), goal=(math.nan, 1))


def test_barn_rules_without_an_index_in_the_name(write_sdf):
    data = sdf_world_data(write_sdf(sdf(model("p", CYLINDER, pose="0 8 0 0 0 0"))), barn=True)
    assert data["start"] == [-2.25, 3.0] and data["goal"] == [-2.25, 13.0] and "benchmark" not in data


MODEL_ERRORS = [
    ("non-static", model("crate", BOX, static=""), "is not static"),
    ("static-false", model("crate", BOX, static="<static>false</static>"), "is not static"),
    ("mesh", model("crate", "<mesh><uri>model://crate/mesh.dae</uri></mesh>"), "a <mesh> geometry cannot be imported"),
    ("sphere", model("crate", "<sphere><radius>1</radius></sphere>"), "a <sphere> geometry cannot be imported"),
    ("plane-beside-box", model("crate", BOX).replace("</link>", '<collision name="c2"><geometry><plane/></geometry></collision></link>'),
     "collision 'c2': a <plane> geometry cannot be imported"),
    ("roll", model("crate", BOX, pose="0 0 0 0.1 0 0"), "tilted (roll 0.1"),
    ("link-pitch", model("crate", BOX, link_pose="0 0 0 0 0.2 0"), "link 'link' <pose> is tilted"),
    ("nan", model("crate", "<cylinder><radius>nan</radius><length>1</length></cylinder>"), "<radius> must hold finite numbers, got 'nan'"),
    ("inf-pose", model("crate", BOX, pose="inf 0 0 0 0 0"), "<pose> must hold finite numbers"),
    ("not-a-number", model("crate", "<box><size>2 x 1</size></box>"), "<size> must hold numbers, got 'x'"),
    ("short-pose", model("crate", BOX, pose="1 2 3"), "<pose> must hold 6 numbers"),
    ("zero-radius", model("crate", "<cylinder><radius>0</radius><length>1</length></cylinder>"), "<radius> must be positive"),
    ("bad-static", model("crate", BOX, static="<static>yes</static>"), "<static> must be 1, 0, true or false"),
    ("no-shape", model("crate", ""), "<geometry> must hold one shape, got 0"),
]


@pytest.mark.parametrize("label, models, message", MODEL_ERRORS, ids=[e[0] for e in MODEL_ERRORS])
def test_unrepresentable_models_are_refused_naming_the_model(write_sdf, label, models, message):
    path = write_sdf(sdf(model("fine", CYLINDER) + models))
    with pytest.raises(WorldError) as caught:
        read_sdf_obstacles(path)
    error = caught.value
    assert error.source == str(path) and error.field == "model 'crate'"
    assert message in error.problem
    assert "\n" not in str(error) and str(error).startswith(f"{path}: model 'crate': ")


def test_a_tiny_roll_is_rounding_not_a_tilt(write_sdf):
    [box] = read_sdf_obstacles(write_sdf(sdf(model("crate", BOX, pose="0 0 0 1e-12 -0 6.283185307179586"))))
    assert box["yaw"] == pytest.approx(0.0, abs=1e-12)


def test_degrees_and_quaternion_poses(write_sdf):
    degrees = model("d", BOX).replace('<pose frame="">0 0 0 0 0 0</pose>', '<pose degrees="true">1 0 0 0 0 90</pose>')
    quaternion = model("q", BOX).replace('<pose frame="">0 0 0 0 0 0</pose>',
                                         f'<pose rotation_format="quat_xyzw">0 1 0 0 0 {math.sin(0.3)!r} {math.cos(0.3)!r}</pose>')
    first, second = read_sdf_obstacles(write_sdf(sdf(degrees + quaternion)))
    assert first["xy"] == [1.0, 0.0] and first["yaw"] == pytest.approx(math.pi / 2)
    assert second["xy"] == [0.0, 1.0] and second["yaw"] == pytest.approx(0.6)
    tilted = quaternion.replace('name="q"', 'name="t"').replace("0 1 0 0 0 ", "0 1 0 0.1 0 ")
    with pytest.raises(WorldError, match=r"model 't': <pose> is tilted \(quaternion x 0.1"):
        read_sdf_obstacles(write_sdf(sdf(tilted)))


def test_an_include_cannot_be_resolved(write_sdf):
    with pytest.raises(WorldError, match=r"include 'model://cafe': included models cannot be imported"):
        read_sdf_obstacles(write_sdf(sdf("<include><uri>model://cafe</uri></include>")))


def test_a_state_link_pose_that_disagrees_is_refused(write_sdf):
    state = ('<state world_name="default"><model name="post"><pose>5 6 0 0 0 0</pose>'
             '<link name="link"><pose>1 1 0 0 0 0</pose></link></model></state>')
    with pytest.raises(WorldError, match=r"model 'post': <state> puts link 'link' at"):
        read_sdf_obstacles(write_sdf(sdf(model("post", CYLINDER), state)))


FILE_ERRORS = [
    ("malformed", "<sdf><world><model name='a'></world></sdf>", "malformed XML at line 1"),
    ("not-sdf", "<robot name='r'><link name='l'/></robot>", "is not an SDF file: its root element is <robot>"),
    ("model-file", "<sdf version='1.6'><model name='a'/></sdf>", "is not an SDF world file"),
    ("empty", "", "malformed XML"),
    ("entity", "<!DOCTYPE sdf [<!ENTITY a 'b'>]><sdf><world/></sdf>", "<!DOCTYPE>"),
]


@pytest.mark.parametrize("label, text, message", FILE_ERRORS, ids=[e[0] for e in FILE_ERRORS])
def test_files_that_are_not_sdf_worlds_are_refused(write_sdf, label, text, message):
    path = write_sdf(text)
    with pytest.raises(WorldError) as caught:
        read_sdf_obstacles(path)
    assert caught.value.field == "" and message in caught.value.problem and "\n" not in str(caught.value)


def test_missing_file_and_folder(tmp_path):
    with pytest.raises(WorldError, match="no such SDF file"):
        read_sdf_obstacles(tmp_path / "nope.world")
    with pytest.raises(WorldError, match="is a folder, not an SDF file"):
        read_sdf_obstacles(tmp_path)


def test_out_must_not_be_a_folder(write_sdf, tmp_path):
    path = write_sdf(sdf(model("p", CYLINDER)))
    (tmp_path / "dir").mkdir()
    with pytest.raises(WorldError) as caught:
        import_sdf(path, tmp_path / "dir", start=(-3, 0), goal=(3, 0))
    assert caught.value.field == "--out" and "is a folder" in caught.value.problem
    assert list((tmp_path / "dir").iterdir()) == []
    with pytest.raises(WorldError, match="--out: is the SDF file being imported"):
        import_sdf(path, path, start=(-3, 0), goal=(3, 0))


def test_a_world_that_does_not_load_leaves_the_earlier_output_alone(write_sdf, tmp_path):
    path = write_sdf(sdf(model("p", CYLINDER)))
    out = tmp_path / "w.yaml"
    out.write_text("earlier\n")
    with pytest.raises(WorldError) as caught:  # the start is already within the goal tolerance: load_world refuses it
        import_sdf(path, out, start=(-3, 0), goal=(-2.9, 0))
    assert caught.value.source == str(out) and caught.value.field == "goal_tolerance"
    assert out.read_text() == "earlier\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["small.world", "w.yaml"]
