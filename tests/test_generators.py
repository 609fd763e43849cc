"""World generators: seeded, valid, solvable for the robot, and every bad input a one-line UsageError."""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest

from planners.geometry import GrownShape, Rectangle, signed_distance
from testbed.errors import UsageError
from testbed.evaluation.shortest_path import shortest_path
from testbed.scenario.generators import (
    CLEARANCE_M,
    MAX_ATTEMPTS,
    describe_params,
    generate,
    generator_registry,
)
from testbed.scenario.robots import get_robot
from testbed.scenario.shapes import check_placement, grown_shapes, shapes_at, world_shapes
from testbed.scenario.world import load_world

KINDS = ("cylinders", "boxes", "walls", "traps", "crossing", "mixed", "wander")
ROBOT = "compact"
RADIUS = get_robot(ROBOT).footprint_radius_m
SEED = 11


@pytest.fixture(scope="module")
def runs(tmp_path_factory) -> dict[str, dict[str, list[Path]]]:
    """Per kind: 3 worlds, the same again into another folder, and 2 of another seed."""
    out: dict[str, dict[str, list[Path]]] = {}
    for kind in KINDS:
        root = tmp_path_factory.mktemp(kind)
        out[kind] = {"first": generate(kind, 3, SEED, ROBOT, root / "a"),
                     "again": generate(kind, 3, SEED, ROBOT, root / "b"),
                     "other": generate(kind, 2, SEED + 1, ROBOT, root / "c")}
    return out


def fenced_path_length(world, radius: float) -> float:
    """Shortest path that keeps the centre inside the bounds: boxes outside them, grown to end at them."""
    xmin, ymin, xmax, ymax = world.bounds
    big = 100.0
    fence = [Rectangle(((xmin + xmax) / 2, ymax + radius + 1), (big, 1)),
             Rectangle(((xmin + xmax) / 2, ymin - radius - 1), (big, 1)),
             Rectangle((xmax + radius + 1, (ymin + ymax) / 2), (1, big)),
             Rectangle((xmin - radius - 1, (ymin + ymax) / 2), (1, big))]
    grown = list(grown_shapes(world, radius)) + [GrownShape(r, radius) for r in fence]
    return shortest_path(world.start, world.goal, grown).length_m


@pytest.mark.parametrize("kind", KINDS)
def test_worlds_are_valid_solvable_and_named(runs, kind):
    paths = runs[kind]["first"]
    assert [p.name for p in paths] == [f"{kind}-{SEED}-{i:03d}.yaml" for i in range(3)]
    for path in paths:
        world = load_world(path)
        assert world.name == path.stem
        assert world.obstacles and world.description
        check_placement(world, RADIUS, ROBOT)
        for point in (world.start, world.goal):
            assert world.inside_bounds(*point)
            for shape in world_shapes(world):
                assert float(signed_distance(shape, np.array(point))) >= RADIUS + CLEARANCE_M - 1e-6
        assert math.isfinite(shortest_path(world.start, world.goal, grown_shapes(world, RADIUS)).length_m)
        assert math.isfinite(fenced_path_length(world, RADIUS))
        start_yaw_to_goal = math.atan2(world.goal[1] - world.start[1], world.goal[0] - world.start[0])
        assert world.start_yaw == pytest.approx(start_yaw_to_goal)
        header = path.read_text().splitlines()[:3]
        assert all(line.startswith("# ") for line in header)
        assert f"kind {kind}, seed {SEED}, world index {paths.index(path)}, robot {ROBOT}" in header[0]


@pytest.mark.parametrize("kind", KINDS)
def test_the_same_seed_writes_the_same_bytes_and_another_seed_other_ones(runs, kind):
    first, again, other = runs[kind]["first"], runs[kind]["again"], runs[kind]["other"]
    assert [p.read_bytes() for p in first] == [p.read_bytes() for p in again]
    assert first[0].parent != again[0].parent
    assert len({p.read_bytes() for p in first}) == 3  # the worlds of one run differ too
    for mine, theirs in zip(first, other):
        assert load_world(mine).obstacles != load_world(theirs).obstacles
    assert not [p for p in first[0].parent.iterdir() if p.suffix != ".yaml"]  # no temporary files left


@pytest.mark.parametrize("kind", ["crossing", "mixed"])
def test_movers_keep_off_start_and_goal_and_out_of_the_static_obstacles(runs, kind):
    for path in runs[kind]["first"]:
        world = load_world(path)
        assert len(world.movers) == (8 if kind == "crossing" else 5)
        static = [s for i, s in enumerate(world_shapes(world)) if i not in world.movers]
        assert (len(static) > 0) == (kind == "mixed")
        speeds = set()
        for t in np.arange(0.0, 40.0, 0.1):
            placed = shapes_at(world, float(t))
            for i in world.movers:
                for point in (world.start, world.goal):
                    assert float(signed_distance(placed[i], np.array(point))) >= RADIUS + CLEARANCE_M - 1e-6
                for other in static:  # never through a static cylinder (movers pass through one another)
                    gap = math.dist(placed[i].centre, other.centre) - placed[i].radius - other.radius
                    assert gap > 0, (path.name, i, t)
                speeds.add(round(math.hypot(*world.motions[i].velocity(float(t))), 6))
        assert all(0.5 - 1e-6 <= v <= 1.5 + 1e-6 for v in speeds) and len(speeds) > 3


def test_wanderers_loop_through_random_waypoints_on_the_spline_as_dynabarns_do(runs):
    for path in runs["wander"]["first"]:
        world = load_world(path)
        assert len(world.movers) == 20 and len(world.obstacles) == 20  # nothing static
        for i in world.movers:
            m = world.motions[i]
            assert (m.kind, m.interpolation, m.repeat, len(m.points), m.times_s[0]) == ("keyframes", "spline", "loop",
                                                                                      11, 0.0)
            legs = np.diff(np.array(m.points), axis=0)
            length = np.hypot(legs[:, 0], legs[:, 1])
            speeds = length / np.diff(m.times_s)  # DynaBARN's measure: straight line over time, per leg
            assert np.all(length >= 1.0 - 1e-6) and np.all((0.5 - 1e-4 <= speeds) & (speeds <= 1.95 + 1e-4))
            assert len(set(np.round(speeds, 3))) > 5
            centres = np.array(m.points)
            assert np.all(centres[:, 0] >= 1.5 - 1e-6) and np.all(centres[:, 0] <= 20.5 + 1e-6)  # 1 m past the start
            assert np.all(np.abs(centres[:, 1]) <= 9.5 + 1e-6)
            swing = m.path_points(m.period_s)
            assert np.all(swing[:, 0] >= 1.0 - 1e-6) and np.all(np.abs(swing[:, 1]) <= 10.0 + 1e-6)
            assert m.jumps_between(m.period_s - 0.01, m.period_s + 0.01)  # it starts again from its first point
            assert m.position(m.period_s + 1e-3) == pytest.approx(m.position(1e-3), abs=1e-9)
            for t in np.arange(0.0, 3.0 + 1e-9, 0.05):
                for point in (world.start, world.goal):
                    assert math.dist(m.position(float(t)), point) >= RADIUS + CLEARANCE_M + 0.5 - 1e-6


def test_a_file_depends_only_on_its_index_not_on_the_count(runs, tmp_path):
    single = generate("cylinders", 1, SEED, ROBOT, tmp_path)
    assert single[0].read_bytes() == runs["cylinders"]["first"][0].read_bytes()


def test_parameters_change_the_output(tmp_path):
    sparse = load_world(generate("cylinders", 1, 5, ROBOT, tmp_path / "s", ["density=0.05"])[0])
    dense = load_world(generate("cylinders", 1, 5, ROBOT, tmp_path / "d", ["density=0.2"])[0])
    assert len(dense.obstacles) > 2 * len(sparse.obstacles)
    sparse_area = sum(math.pi * o.radius ** 2 for o in sparse.obstacles) / 60
    assert 0.05 <= sparse_area < 0.08  # the share of the 10 x 6 m field covered
    two = load_world(generate("walls", 1, 5, ROBOT, tmp_path / "w", ["walls=2"])[0])
    assert len(two.obstacles) == 4 and two.goal == (9.0, 0.0)
    big = load_world(generate("boxes", 1, 5, ROBOT, tmp_path / "b", ["min_size_m=0.9", "max_size_m=1.0"])[0])
    assert all(0.9 <= side <= 1.0 for o in big.obstacles for side in o.size)


def wall_gaps(world) -> dict[float, list[tuple[float, float]]]:
    """Per wall (its x), the free intervals of y between the bounds."""
    _, ymin, _, ymax = world.bounds
    walls: dict[float, list[tuple[float, float]]] = {}
    for o in world.obstacles:
        assert o.yaw == 0.0
        walls.setdefault(o.xy[0], []).append((o.xy[1] - o.size[1] / 2, o.xy[1] + o.size[1] / 2))
    gaps = {}
    for x, pieces in walls.items():
        free, edge = [], ymin
        for lo, hi in sorted(pieces):
            if lo > edge + 1e-9:
                free.append((edge, lo))
            edge = max(edge, hi)
        if edge < ymax - 1e-9:
            free.append((edge, ymax))
        gaps[x] = free
    return gaps


@pytest.mark.parametrize("margin", [None, 0.8])
def test_every_wall_has_one_gap_at_least_gap_m_wide(runs, tmp_path, margin):
    if margin is None:
        paths, gap_m, count = runs["walls"]["first"], 2 * RADIUS + 0.3, 3
    else:
        paths = generate("walls", 2, 3, ROBOT, tmp_path, [f"gap_margin_m={margin}", "walls=4"])
        gap_m, count = 2 * RADIUS + margin, 4
    centres = []
    for path in paths:
        world = load_world(path)
        gaps = wall_gaps(world)
        assert len(gaps) == count
        for free in gaps.values():
            assert len(free) == 1  # one gap, and the wall reaches both bounds
            lo, hi = free[0]
            assert hi - lo >= gap_m - 1e-5
            assert world.bounds[1] < lo and hi < world.bounds[3]
            centres.append((lo + hi) / 2)
    assert len({round(c, 3) for c in centres}) == len(centres)  # the gaps are at random places


def ray_hits(shapes, origin: tuple[float, float], direction: float, length: float) -> bool:
    """Whether the ray from origin toward `direction` meets any obstacle within `length` (1 cm steps)."""
    t = np.linspace(0.0, length, int(length / 0.01) + 1)[:, None]
    pts = np.array(origin) + t * np.array([math.cos(direction), math.sin(direction)])
    return any(bool((signed_distance(s, pts) <= 0).any()) for s in shapes)


def test_trap_openings_face_the_stated_angles(runs):
    size, thickness = 1.5, 0.15
    reach = size / 2 + thickness
    angles = []
    for path in runs["traps"]["first"]:
        world = load_world(path)
        shapes = world_shapes(world)
        stated = [tuple(map(float, m)) for m in re.findall(r"\[(-?[\d.]+), (-?[\d.]+), (-?[\d.]+)\]",
                                                           world.description)]
        assert len(stated) == 3 and len(world.obstacles) == 9
        for k, (x, y, angle) in enumerate(stated):
            angles.append(angle)
            for box in world.obstacles[3 * k:3 * k + 3]:  # each trap's boxes turn with its opening
                assert math.sin(box.yaw - angle) == pytest.approx(0.0, abs=1e-4)
            assert not ray_hits(shapes, (x, y), angle, reach + 0.1), f"trap {k} of {path.name}: closed at its angle"
            for turn in (math.pi / 2, math.pi, -math.pi / 2):
                assert ray_hits(shapes, (x, y), angle + turn, reach), f"trap {k} of {path.name}: open at {turn:+.2f}"
    assert len({round(a, 2) for a in angles}) == len(angles)


@pytest.mark.parametrize("kwargs, expected", [
    ({"kind": "cylinder"}, "unknown generator 'cylinder' (did you mean 'cylinders'?); known: boxes, crossing, cylinders, mixed, traps, walls, wander"),
    ({"count": 0}, "count must be a whole number from 1 to 10000, got 0"),
    ({"count": 10_001}, "count must be a whole number from 1 to 10000"),
    ({"count": 2.0}, "count must be a whole number"),
    ({"seed": -1}, "seed must be a whole number >= 0, got -1"),
    ({"robot": "huskie"}, "unknown robot 'huskie'"),
    ({"assignments": ["dens=0.1"]}, "unknown parameter for generator 'cylinders'; known: density, length_m"),
    ({"assignments": ["density=lots"]}, "density='lots': expected a finite float"),
    ({"assignments": ["density"]}, "expected NAME=VALUE"),
    ({"assignments": ["density=0.5"]}, "density must be from 0 to 0.35, got 0.5"),
    ({"assignments": ["min_radius_m=0.6", "max_radius_m=0.4"]}, "max_radius_m must be from 0.6 to 2"),
    ({"assignments": ["density=0.3", "length_m=40", "width_m=40"]}, "more than 64"),
    ({"kind": "walls", "assignments": ["walls=2.5"]}, "walls='2.5': expected a finite int"),
    ({"kind": "walls", "assignments": ["walls=0"]}, "generator 'walls': --param: walls must be from 1 to 8"),
    ({"kind": "walls", "robot": "husky", "assignments": ["width_m=2"]}, "too narrow for a 1.54 m gap"),
    ({"kind": "traps", "assignments": ["size_m=4", "width_m=6"]}, "must fit inside the 12 x 6 m field"),
    ({"kind": "wander", "assignments": ["waypoints=2"]}, "generator 'wander': --param: waypoints must be from 3 to 30"),
    ({"kind": "traps", "assignments": ["traps=8", "length_m=8", "width_m=6"]},
     f"could not make a solvable world in {MAX_ATTEMPTS} attempts"),
])
def test_bad_input_is_one_line(tmp_path, kwargs, expected):
    args = {"kind": "cylinders", "count": 1, "seed": 0, "robot": ROBOT, "out_dir": tmp_path / "out",
            "assignments": (), **kwargs}
    with pytest.raises(UsageError) as info:
        generate(**args)
    message = str(info.value)
    assert expected in message and "\n" not in message
    out = tmp_path / "out"
    assert not out.exists() or not any(out.iterdir())  # nothing written, not even a temporary file


def test_the_failure_to_solve_names_kind_parameters_and_remedy(tmp_path):
    with pytest.raises(UsageError, match=r"generator 'traps' \(traps=8 size_m=1.5 .*lower the density"):
        generate("traps", 1, 0, ROBOT, tmp_path, ["traps=8", "length_m=8", "width_m=6"])


def test_an_output_folder_that_is_a_file_is_refused(tmp_path):
    taken = tmp_path / "taken"
    taken.write_text("x")
    with pytest.raises(UsageError, match="output folder .*taken is an existing file"):
        generate("walls", 1, 0, ROBOT, taken)


def test_registry_and_parameter_help():
    registry = generator_registry()
    assert registry.names() == list(KINDS)
    for kind in KINDS:
        generator = registry.get(kind)
        assert generator.name == kind and generator.description
        text = describe_params(kind)
        lines = text.splitlines()
        assert len(lines) >= 4
        for line in lines:
            assert re.fullmatch(r"[a-z_]+=[\d.]+ +\S.*", line), line
    assert "density=0.1 " in describe_params("cylinders")
    assert "gap_margin_m=0.3 " in describe_params("walls")
    with pytest.raises(UsageError, match="unknown generator 'tunnels'"):
        describe_params("tunnels")
