"""The robots as described agree with their URDFs, and are driven by their wheels."""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET

import pytest

from testbed.scenario.robots import get_robot, robot_registry
from testbed.scenario.world import load_world
from testbed.sim.simulation import Simulation

FLAT = """\
name: flat
bounds: [-5, -5, 30, 5]
start: [0, 0]
start_yaw: 0.0
goal: [25, 0]
obstacles: []
"""


@pytest.fixture
def flat_world(write_world):
    return load_world(write_world(FLAT))


@pytest.mark.parametrize("name", robot_registry().names())
def test_description_matches_urdf(name, flat_world):
    spec = get_robot(name)
    root = ET.parse(spec.urdf_path()).getroot()
    joints = {j.get("name"): j for j in root.findall("joint")}
    links = {link.get("name"): link for link in root.findall("link")}
    ys = []
    for joint in (*spec.left_wheel_joints, *spec.right_wheel_joints):
        child = joints[joint].find("child").get("link")
        cylinder = links[child].find("collision/geometry/cylinder")
        assert float(cylinder.get("radius")) == pytest.approx(spec.wheel_radius_m, abs=1e-4)
        ys.append(float(joints[joint].find("origin").get("xyz").split()[1]))
    assert max(ys) - min(ys) == pytest.approx(spec.track_width_m, abs=1e-3)
    with Simulation(flat_world, spec) as sim:
        measured = sim.collision_footprint()["footprint_radius_m"]
    assert measured <= spec.footprint_radius_m <= measured + 0.05  # described radius covers the body


@pytest.mark.parametrize("name", robot_registry().names())
def test_driven_straight_covers_the_distance_its_wheel_speed_implies(name, flat_world):
    spec = get_robot(name)
    with Simulation(flat_world, spec) as sim:
        wheel_rad_s = 0.5 * spec.max_speed_m_s / spec.wheel_radius_m
        sim.set_wheel_speeds(wheel_rad_s, wheel_rad_s)
        sim.step(240)  # one second to reach speed
        before = sim.pose()
        sim.step(3 * 240)
        after = sim.pose()
        assert sim.wheel_speeds_rad_s() == pytest.approx((wheel_rad_s, wheel_rad_s), rel=0.01)
    expected = 3.0 * wheel_rad_s * spec.wheel_radius_m
    assert math.dist((before.x, before.y), (after.x, after.y)) == pytest.approx(expected, rel=0.02)
    assert abs(after.y - before.y) < 0.02 and abs(after.yaw) < 0.01


def test_robot_does_not_move_without_wheel_command(flat_world):
    with Simulation(flat_world, get_robot("husky")) as sim:
        before = sim.pose()
        sim.step(480)
        after = sim.pose()
    assert math.dist((before.x, before.y), (after.x, after.y)) < 1e-3


@pytest.mark.parametrize("name", robot_registry().names())
@pytest.mark.parametrize("linear_fraction, yaw_rate", [(0.0, 0.5), (0.5, 0.3), (0.5, -0.8)])
def test_unicycle_command_gives_close_to_the_commanded_yaw_rate(name, linear_fraction, yaw_rate, flat_world):
    spec = get_robot(name)
    with Simulation(flat_world, spec) as sim:
        sim.drive(linear_fraction * spec.max_speed_m_s, yaw_rate)
        sim.step(240)
        before = sim.pose()
        sim.step(480)
        after = sim.pose()
    turned = (after.yaw - before.yaw + math.pi) % (2 * math.pi) - math.pi
    # Skid-steer slip costs some of it; measured 0.76-0.94 of the command on both robots.
    assert 0.7 * abs(yaw_rate) <= turned / 2.0 * math.copysign(1, yaw_rate) <= 1.05 * abs(yaw_rate)
