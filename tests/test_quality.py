"""The per-scan metrics' compiled loops and shortcuts against the plain numpy they replaced, to the bit."""

from pathlib import Path

import numpy as np

from planners.geometry import Circle, signed_distance
from testbed.scenario.robots import get_robot
from testbed.scenario.world import load_world
from testbed.sensing.quality import MATCH_M, PHANTOM_M, _kernels, load_kernels
from testbed.sim.simulation import CLEARANCE_QUERY_M, Simulation

CROSSING = Path(__file__).parent / "data" / "crossing_movers.yaml"  # also tests/test_movers.py's


def _reference_match(positions, centres):
    """What TrackingQuality computed in numpy: each track's nearest mover if within MATCH_M (else -1), and per
    mover whether a track is."""
    gaps = np.linalg.norm(positions[:, None, :] - centres[None, :, :], axis=-1)
    closest = np.argmin(gaps, axis=1)
    matched = gaps[np.arange(len(positions)), closest] < MATCH_M
    return np.where(matched, closest, -1), np.any(gaps < MATCH_M, axis=0)


def test_the_match_kernel_is_the_numpy_it_replaced():
    load_kernels()
    rng = np.random.default_rng(3)
    for _ in range(300):
        positions = rng.uniform(-3, 3, (rng.integers(1, 15), 2))
        centres = rng.uniform(-3, 3, (rng.integers(1, 25), 2))
        centres[rng.integers(len(centres))] = centres[0]  # equal distances: the first of equals, as argmin
        rows, near = _kernels().match(positions, centres, MATCH_M)
        ref_rows, ref_near = _reference_match(positions, centres)
        assert np.array_equal(rows, ref_rows) and np.array_equal(near, ref_near)


def test_the_disc_kernels_are_signed_distance():
    rng = np.random.default_rng(4)
    for _ in range(200):
        centres = rng.uniform(-3, 3, (rng.integers(0, 20), 2))
        radii = rng.uniform(0.1, 0.6, len(centres))
        points = rng.uniform(-3.5, 3.5, (rng.integers(1, 400), 2))
        distances = np.array([signed_distance(Circle(tuple(c), float(r)), points) for c, r in zip(centres, radii)])
        distances = distances.reshape(len(centres), len(points))
        assert np.array_equal(_kernels().discs_hit(points, centres.reshape(-1, 2), radii, PHANTOM_M),
                              np.any(np.abs(distances) < PHANTOM_M, axis=1))
        far = _kernels().far_from_discs(points, centres.reshape(-1, 2), radii, PHANTOM_M)
        assert np.array_equal(far, np.all(np.abs(distances) > PHANTOM_M, axis=0))


def test_movers_xy_are_the_motions_own(tmp_path):
    """As placed at this step (the same values as the motions give), and from the motions at any other time."""
    world = load_world(CROSSING)
    with Simulation(world, get_robot("compact")) as sim:
        for _ in range(30):
            for time_s in (sim.time_s, sim.time_s + 0.01):
                expected = np.array([world.obstacle_xy(i, time_s) for i in world.movers], dtype=float)
                assert np.array_equal(sim.movers_xy(time_s), expected)
            sim.step(7, check_contacts=False)


def test_clearances_are_the_least_exact_distance(tmp_path):
    """Against every obstacle asked exactly (within CLEARANCE_QUERY_M) and the bounding circles' gap beyond."""
    world = load_world(CROSSING)
    with Simulation(world, get_robot("compact")) as sim:
        client, robot = sim._client, sim._robot_id
        sim.drive(0.6, 0.3)
        seen = set()
        for _ in range(80):
            sim.step(9, check_contacts=False)
            pose = sim.pose()
            per_obstacle = []
            for k, body in enumerate(sim._obstacle_ids):
                gap = float(np.linalg.norm(sim._centres[k] - pose.xy) - sim._radii[k]
                            - sim.robot.footprint_radius_m)
                exact = min((p[8] for p in client.getClosestPoints(robot, body, CLEARANCE_QUERY_M)),
                            default=CLEARANCE_QUERY_M)
                per_obstacle.append(exact if gap < CLEARANCE_QUERY_M else gap)
            movers = min(per_obstacle[i] for i in world.movers)
            both, mover = sim.clearances_m()
            assert mover == movers
            assert both == min(per_obstacle)
            seen.add(both < CLEARANCE_QUERY_M)
    assert seen == {True, False}  # near (exact queries) and far (bounding circles)

