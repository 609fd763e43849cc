"""Lidar ranges against hand-computed geometry, and the obstacle estimator."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from testbed.scenario.robots import get_robot
from testbed.scenario.world import load_world
from testbed.sensing.estimation import ObstacleMap, fit_circle
from testbed.sim.simulation import LidarScan, Pose2D, Simulation

WORLD = """\
name: rays
bounds: [-6, -6, 6, 6]
start: [0, 0]
start_yaw: 0.0
goal: [-4, -4]
obstacles:
  - {type: box, xy: [3, 0], size: [1, 1]}
  - {type: cylinder, xy: [0, 4], radius: 0.5}
"""


def _ray_circle(origin, angle, centre, radius):
    d = np.array([math.cos(angle), math.sin(angle)])
    f = np.asarray(origin) - np.asarray(centre)
    b = f @ d
    disc = b * b - (f @ f - radius * radius)
    return -b - math.sqrt(disc)


@pytest.fixture(scope="module")
def noiseless_scan():
    husky = get_robot("husky")
    robot = replace(husky, lidar=replace(husky.lidar, noise_std_m=0.0))
    import pathlib
    import tempfile

    with tempfile.TemporaryDirectory() as folder:
        path = pathlib.Path(folder) / "rays.yaml"
        path.write_text(WORLD)
        with Simulation(load_world(path), robot) as sim:
            yield sim.scan(np.random.default_rng(0)), sim.pose()


def test_ray_against_box_face_has_hand_computed_range(noiseless_scan):
    scan, pose = noiseless_scan
    i = int(np.argmin(np.abs(scan.angles_rad)))  # the ray straight ahead
    angle = scan.angles_rad[i] + pose.yaw
    expected = (2.5 - pose.x) / math.cos(angle)  # the box's face is the plane x = 2.5
    assert scan.ranges_m[i] == pytest.approx(expected, abs=1e-3)


@pytest.mark.parametrize("angle_deg", [90.0, 85.0, 95.0])
def test_ray_against_cylinder_has_hand_computed_range(noiseless_scan, angle_deg):
    scan, pose = noiseless_scan
    i = int(np.argmin(np.abs(scan.angles_rad - math.radians(angle_deg))))
    expected = _ray_circle((pose.x, pose.y), scan.angles_rad[i] + pose.yaw, (0.0, 4.0), 0.5)
    assert scan.ranges_m[i] == pytest.approx(expected, abs=2e-3)  # Bullet's collision margin


def test_rays_that_miss_are_inf_and_robot_body_is_never_hit(noiseless_scan):
    scan, pose = noiseless_scan
    i = int(np.argmin(np.abs(scan.angles_rad - math.pi * 0.75)))  # up and to the left: nothing there
    assert math.isinf(scan.ranges_m[i])
    assert np.nanmin(np.where(np.isfinite(scan.ranges_m), scan.ranges_m, np.nan)) > 1.5  # nothing at the robot


def _synthetic_scan(origin, centre, radius, rng, noise=0.01, rays=360, max_range=10.0):
    angles = np.linspace(-math.pi, math.pi, rays, endpoint=False)
    ranges = np.full(rays, np.inf)
    f = np.asarray(origin[:2]) - np.asarray(centre)
    for i, a in enumerate(angles + origin[2]):
        d = np.array([math.cos(a), math.sin(a)])
        b = f @ d
        disc = b * b - (f @ f - radius * radius)
        if disc >= 0 and -b - math.sqrt(disc) > 0:
            ranges[i] = -b - math.sqrt(disc) + rng.normal(0, noise)
    return LidarScan(Pose2D(*origin), angles, ranges, max_range)


def test_estimator_recovers_cylinder_centre_from_one_noisy_scan():
    rng = np.random.default_rng(3)
    m = ObstacleMap()
    m.update(_synthetic_scan((0.0, 0.0, 0.0), (4.0, 1.0), 0.5, rng))
    assert len(m.tracks) == 1
    centres, radii = m.circles()
    assert np.linalg.norm(centres[0] - [4.0, 1.0]) < 0.05  # stated tolerance: 5 cm from one view
    assert radii[0] == pytest.approx(0.5, abs=0.05)


def test_estimator_keeps_one_obstacle_across_scans_and_improves():
    rng = np.random.default_rng(4)
    m = ObstacleMap()
    for origin in [(0.0, 0.0, 0.0), (1.0, -1.5, 0.3), (2.0, 3.0, -0.5), (6.0, 2.5, 2.0)]:
        m.update(_synthetic_scan(origin, (4.0, 1.0), 0.5, rng))
    assert len(m.tracks) == 1
    centres, radii = m.circles()
    assert np.linalg.norm(centres[0] - [4.0, 1.0]) < 0.01  # seen from all round: 1 cm
    nearest = m.nearest_points(np.array([4.0, -1.0]))[0]
    assert np.linalg.norm(nearest - [4.0, 0.5]) < 0.075  # samples are kept on a 5 cm grid


def test_two_separate_obstacles_are_two_tracks():
    rng = np.random.default_rng(5)
    m = ObstacleMap()
    m.update(_synthetic_scan((0.0, 0.0, 0.0), (4.0, 1.0), 0.5, rng))
    m.update(_synthetic_scan((0.0, 0.0, 0.0), (-3.0, 2.0), 0.4, rng))
    assert len(m.tracks) == 2


def test_circle_fit_is_exact_on_exact_points():
    t = np.linspace(0, 1.2, 15)
    pts = np.column_stack([2 + 0.7 * np.cos(t), -1 + 0.7 * np.sin(t)])
    centre, radius = fit_circle(pts, 3.0)
    assert np.allclose(centre, [2, -1]) and radius == pytest.approx(0.7)


def _grazing(origin, angle, shapes, tolerance_m=0.005) -> bool:
    """Does the ray pass within `tolerance_m` of a circle's rim, or near a box corner (where casts disagree)?"""
    from planners.geometry import Circle

    direction = np.array([math.cos(angle), math.sin(angle)])
    for s in shapes:
        points = [np.asarray(s.centre)] if isinstance(s, Circle) else list(s.corners())
        for p in points:
            offset = p - np.asarray(origin)
            across = abs(offset[0] * direction[1] - offset[1] * direction[0])
            rim = s.radius if isinstance(s, Circle) else 0.0
            if offset @ direction > 0 and abs(across - rim) < tolerance_m:
                return True
    return False


@pytest.mark.parametrize("world_name, robot", [("barn:60", "compact"), ("fig5c", "compact"), ("fig67", "husky")])
def test_closed_form_rays_agree_with_bullets(world_name, robot):
    """Cylinders and boxes are cast in closed form; Bullet's convex cast agrees to 1 cm except on grazing rays."""
    from testbed.scenario.library import resolve_world
    from testbed.scenario.shapes import world_shapes

    world = load_world(resolve_world(world_name))
    spec = get_robot(robot)
    spec = replace(spec, lidar=replace(spec.lidar, noise_std_m=0.0))
    shapes = world_shapes(world)
    compared = 0
    with Simulation(world, spec) as ours, Simulation(world, spec, engine_rays_only=True) as bullet:
        for _ in range(4):
            for sim in (ours, bullet):
                sim.drive(0.8 * spec.max_speed_m_s, 0.4)
                sim.step(60)
            a, b = ours.scan(np.random.default_rng(0)), bullet.scan(np.random.default_rng(0))
            assert a.origin == b.origin
            for i in range(len(a.angles_rad)):
                ra, rb = a.ranges_m[i], b.ranges_m[i]
                same = (math.isinf(ra) and math.isinf(rb)) or abs(ra - rb) <= 0.01
                if not same:
                    assert _grazing((a.origin.x, a.origin.y), a.angles_rad[i] + a.origin.yaw, shapes), (i, ra, rb)
                compared += 1
    assert compared > 1000


def _naive_range(origin, angle, shapes, max_range):
    """March along the ray in 1 mm steps: the first point inside a shape (a reference, slow and plain)."""
    from planners.geometry import signed_distance

    direction = np.array([math.cos(angle), math.sin(angle)])
    t = 0.0
    while t <= max_range:
        p = np.asarray(origin) + t * direction
        d = min(float(signed_distance(s, p)) for s in shapes)
        if d <= 0:
            return t
        t += max(d, 1e-3)  # sphere tracing: never steps over a surface
    return math.inf


def test_planar_rays_against_a_naive_ray_march():
    from planners.geometry import Circle, Rectangle
    from testbed.sim.raycast import PlanarRayCaster

    shapes = [Circle((3.0, 0.5), 0.4), Circle((-2.0, -2.0), 1.0), Rectangle((0.0, 3.0), (1.5, 0.3), 0.4),
              Rectangle((0.6, -0.2), (0.5, 0.5), 0.0)]  # the origin is inside the last box's bounding circle
    caster = PlanarRayCaster(shapes)
    origin = np.array([0.0, 0.0])
    for angles in (np.linspace(-math.pi, math.pi, 360, endpoint=False) + 0.3,  # a lidar's: uniform
                   np.random.default_rng(2).uniform(-math.pi, math.pi, 50)):  # any angles
        ours = caster.ranges(origin, angles, 10.0)
        reference = np.array([_naive_range(origin, a, shapes, 10.0) for a in angles])
        finite = np.isfinite(reference)
        assert np.array_equal(np.isfinite(ours), finite)
        assert np.max(np.abs(ours[finite] - reference[finite])) < 2e-3


def _pair_circles(origin, directions, centres, radii):
    """The numpy expression the compiled caster replaced: entry distance of ray k into circle k, inf where it misses."""
    offset = centres - origin
    along = np.einsum("ij,ij->i", directions, offset)
    inside_sq = radii**2 - (np.einsum("ij,ij->i", offset, offset) - along * along)
    with np.errstate(invalid="ignore"):
        t = along - np.sqrt(inside_sq)
    return np.where((inside_sq >= 0) & (t >= 0), t, np.inf)


def _pair_boxes(origin, directions, centres, half, cos, sin):
    """... and into box k: the slab test in the box's frame."""
    rel = origin[None, :] - centres
    o = np.column_stack([cos * rel[:, 0] + sin * rel[:, 1], -sin * rel[:, 0] + cos * rel[:, 1]])
    d = np.column_stack([cos * directions[:, 0] + sin * directions[:, 1],
                         -sin * directions[:, 0] + cos * directions[:, 1]])
    t_near, t_far = np.full(len(o), -np.inf), np.full(len(o), np.inf)
    for axis in range(2):
        with np.errstate(divide="ignore", invalid="ignore"):
            t1 = (-half[:, axis] - o[:, axis]) / d[:, axis]
            t2 = (half[:, axis] - o[:, axis]) / d[:, axis]
        parallel = np.abs(d[:, axis]) < 1e-15
        inside = np.abs(o[:, axis]) <= half[:, axis]
        t_near = np.maximum(t_near, np.where(parallel, np.where(inside, -np.inf, np.inf), np.minimum(t1, t2)))
        t_far = np.minimum(t_far, np.where(parallel, np.where(inside, np.inf, -np.inf), np.maximum(t1, t2)))
    return np.where((t_near <= t_far) & (t_near >= 0), t_near, np.inf)


def test_compiled_planar_rays_give_the_numpy_expressions_ranges_to_the_bit():
    """Every ray against every shape by the numpy pair expressions, the least per ray: the caster's compiled runs
    (only the rays each shape's bounding circle subtends) give the same floats, axis-parallel rays included."""
    from planners.geometry import Circle, Rectangle
    from testbed.sim.raycast import PlanarRayCaster

    rng = np.random.default_rng(11)
    rays = 0
    for _ in range(60):
        shapes = [Circle(tuple(rng.uniform(-8, 8, 2)), float(rng.uniform(0.1, 1.0))) if rng.random() < 0.5 else
                  Rectangle(tuple(rng.uniform(-8, 8, 2)), tuple(rng.uniform(0.05, 1.5, 2)),
                            float(rng.choice([0.0, rng.uniform(-3, 3)]))) for _ in range(rng.integers(1, 25))]
        origin = rng.uniform(-3, 3, 2)
        angles = np.linspace(-math.pi, math.pi, int(rng.choice([360, 720])), endpoint=False)
        angles = angles + float(rng.choice([0.0, rng.uniform(-3, 3)]))  # 0: rays along the axes, exactly
        ours = PlanarRayCaster(shapes).ranges(origin, angles, 10.0)
        directions = np.column_stack([np.cos(angles), np.sin(angles)])
        best = np.full(len(angles), np.inf)
        for shape in shapes:
            each = np.repeat(np.array([shape.centre], dtype=float), len(angles), axis=0)
            if isinstance(shape, Circle):
                t = _pair_circles(origin, directions, each, np.full(len(angles), shape.radius))
            else:
                t = _pair_boxes(origin, directions, each, np.repeat(np.array([shape.half_extents]), len(angles), axis=0),
                                np.full(len(angles), math.cos(shape.yaw)), np.full(len(angles), math.sin(shape.yaw)))
            best = np.minimum(best, t)
        best[best > 10.0] = np.inf
        assert np.array_equal(ours, best)
        rays += int(np.isfinite(best).sum())
    assert rays > 5000


def test_a_translated_caster_casts_as_one_built_from_the_moved_shapes():
    from planners.geometry import Circle, Rectangle
    from testbed.scenario.motion import moved
    from testbed.sim.raycast import PlanarRayCaster

    shapes = [Rectangle((2.0, 1.0), (0.4, 0.2), 0.3), Circle((3.0, -1.0), 0.5), Circle((-2.0, 0.0), 0.3)]
    offsets = np.array([[0.5, -0.25], [-1.0, 0.75], [0.0, 2.0]])
    angles = np.linspace(-math.pi, math.pi, 720, endpoint=False)
    rebuilt = PlanarRayCaster([moved(s, dx, dy) for s, (dx, dy) in zip(shapes, offsets.tolist())])
    translated = PlanarRayCaster(shapes).translated(offsets)
    assert np.array_equal(translated.ranges(np.zeros(2), angles, 10.0), rebuilt.ranges(np.zeros(2), angles, 10.0))
    assert np.isfinite(translated.ranges(np.zeros(2), angles, 10.0)).sum() > 50


def test_translated_lowering_is_the_translated_casters():
    """`lower_translated` (no caster built) lowers ranges as `translated(offsets).lower` does, to the bit."""
    from planners.geometry import Circle, Rectangle
    from testbed.sim.raycast import PlanarRayCaster

    rng = np.random.default_rng(5)
    for boxes in (0, 3):
        shapes = [Circle(tuple(rng.uniform(-5, 5, 2)), 0.3) for _ in range(8)]
        shapes += [Rectangle(tuple(rng.uniform(-5, 5, 2)), (0.4, 0.2), float(rng.uniform(-3, 3))) for _ in range(boxes)]
        caster = PlanarRayCaster(shapes)
        for _ in range(20):
            offsets = rng.uniform(-2, 2, (len(shapes), 2))
            origin = rng.uniform(-1, 1, 2)
            angles = np.linspace(-2.3, 2.3, 720) + float(rng.uniform(-3, 3))
            cos_rays, sin_rays = np.cos(angles), np.sin(angles)
            ours, theirs = np.full(720, 7.0), np.full(720, 7.0)
            caster.lower_translated(ours, origin, angles, cos_rays, sin_rays, 10.0, offsets)
            caster.translated(offsets).lower(theirs, origin, angles, cos_rays, sin_rays, 10.0)
            assert np.array_equal(ours, theirs) and (ours < 7.0).any()


def test_the_compiled_range_cut_and_noise_are_numpys():
    """`_cut_ranges` and `_add_noise` against the numpy they replaced (`ranges[ranges > r] = inf`; the finite
    ones plus their noise, clipped to [0, r]), to the bit: ranges at, under and over the range, noise that
    clips at both ends."""
    from testbed.sim.simulation import _kernels as _sim_kernels

    rng = np.random.default_rng(6)
    for _ in range(200):
        ranges = rng.uniform(0.0, 31.0, 720)
        special = rng.random(720) < 0.2
        ranges[special] = rng.choice([np.inf, 30.0, 0.0, 0.005], int(special.sum()))
        ours, theirs = ranges.copy(), ranges.copy()
        theirs[theirs > 30.0] = np.inf
        hit = np.isfinite(theirs)
        assert _sim_kernels().cut(ours, 30.0) == int(hit.sum())
        assert np.array_equal(ours, theirs)
        noise = rng.normal(0.0, float(rng.choice([0.01, 1.0])), size=int(hit.sum()))
        theirs[hit] = np.clip(theirs[hit] + noise, 0.0, 30.0)
        _sim_kernels().add_noise(ours, noise, 30.0)
        assert np.array_equal(ours, theirs)


def test_planar_rays_find_a_shape_straddling_a_full_circle_lidars_seam():
    """The first ray points at -pi: a shape just behind the robot spans both ends of the scan."""
    from planners.geometry import Circle
    from testbed.sim.raycast import PlanarRayCaster

    shapes = [Circle((-3.0, -0.3), 0.5), Circle((-3.0, 0.3), 0.5)]
    angles = np.linspace(-math.pi, math.pi, 720, endpoint=False)
    ours = PlanarRayCaster(shapes).ranges(np.zeros(2), angles, 10.0)
    reference = np.array([_naive_range(np.zeros(2), a, shapes, 10.0) for a in angles])
    assert np.array_equal(np.isfinite(ours), np.isfinite(reference))
    assert np.max(np.abs(ours[np.isfinite(ours)] - reference[np.isfinite(reference)])) < 2e-3


# --- The estimator against a plain numpy reference ------------------------------------------------------------------
# _Reference is the association written with numpy only and brute force: each group in scan order joins every
# tracked obstacle that has a sample within association_m of one of its points (the whole distance matrix), or whose
# fitted circle one of its points lies on (within association_m / 2), merged into the earliest; otherwise it starts
# a new one; cells absorbed by np.unique and np.bincount; the circle fit is the estimator's own. The estimator,
# whose loops are compiled, must give the same tracks: the same cells, sums, counts and boxes, in the same order.

REF_CELL_M = 0.05
REF_KEY_OFFSET = 2**31


def _ref_cell_keys(points):
    cells = np.floor(points / REF_CELL_M).astype(np.int64)
    return (cells[:, 0] << 32) + (cells[:, 1] + REF_KEY_OFFSET)


class _RefTrack:
    def __init__(self, max_radius_m):
        self.keys = np.zeros(0, dtype=np.int64)
        self.sums = np.zeros((0, 2))
        self.counts = np.zeros(0)
        self.lo, self.hi = np.full(2, np.inf), np.full(2, -np.inf)
        self.max_radius_m = max_radius_m
        self.circle = None

    @property
    def points(self):
        return self.sums / self.counts[:, None]

    def fitted(self):
        if self.circle is None:
            self.circle = fit_circle(self.points, self.max_radius_m)  # tested on its own above
        return self.circle

    def absorb(self, keys, sums, counts):
        unique, inverse = np.unique(keys, return_inverse=True)
        add_sums = np.column_stack([np.bincount(inverse, weights=sums[:, i], minlength=len(unique)) for i in range(2)])
        add_counts = np.bincount(inverse, weights=counts, minlength=len(unique))
        at = np.searchsorted(self.keys, unique)
        held = at < len(self.keys)
        held[held] = self.keys[at[held]] == unique[held]
        self.sums[at[held]] += add_sums[held]
        self.counts[at[held]] += add_counts[held]
        new = ~held
        if new.any():
            self.keys = np.insert(self.keys, at[new], unique[new])
            self.sums = np.insert(self.sums, at[new], add_sums[new], axis=0)
            self.counts = np.insert(self.counts, at[new], add_counts[new])
        self.circle = None


class _Reference:
    """The per-group estimator; `events` counts what the scans exercised."""

    def __init__(self, params):
        self.params = params
        self.tracks = []
        self.events = dict(joined_near=0, joined_on_circle=0, merged=0, joined_same_scan=0, started=0)

    def segment(self, scan):
        """Ray by ray: a hit starts a new group after a missed ray or a jump beyond the breakpoint."""
        points = scan.hit_points()
        rays = np.flatnonzero(np.isfinite(scan.ranges_m))
        spacing = float(np.mean(np.diff(scan.angles_rad))) if len(scan.angles_rad) > 1 else 0.0
        groups = []
        for k, ray in enumerate(rays):
            if k == 0 or ray != rays[k - 1] + 1 or math.dist(points[k], points[k - 1]) > self._limit(
                    scan.ranges_m[rays[k - 1]], spacing):
                groups.append([])
            groups[-1].append(points[k])
        groups = [np.array(g) for g in groups]
        full_circle = abs(scan.angles_rad[-1] - scan.angles_rad[0] + spacing - 2 * np.pi) < 1e-6
        wraps = len(groups) > 1 and rays[0] == 0 and rays[-1] == len(scan.ranges_m) - 1
        if full_circle and wraps and math.dist(points[0], points[-1]) <= self._limit(scan.ranges_m[rays[-1]], spacing):
            groups[0] = np.concatenate([groups.pop(), groups[0]])
        return groups

    def _limit(self, range_m, spacing_rad):
        return float(self._breakpoint(np.array([range_m]), spacing_rad)[0])

    def _breakpoint(self, ranges, spacing_rad):
        p = self.params
        adaptive = ranges * np.sin(spacing_rad) / np.sin(p.worst_incidence_rad - spacing_rad) + 3 * p.range_noise_m
        return np.maximum(p.split_distance_m, adaptive)

    def update(self, scan):
        touched = set()
        for group in self.segment(scan):
            touched.add(id(self._associate(group, touched)))

    def _associate(self, group, touched):
        reach = self.params.association_m
        lo, hi = group.min(axis=0) - reach, group.max(axis=0) + reach
        matched = []
        for i, t in enumerate(self.tracks):
            if not (np.all(t.lo <= hi) and np.all(lo <= t.hi)):
                continue
            if self._near(group, t, reach):
                self.events["joined_near"] += 1
            elif self._on_circle(group, *t.fitted(), reach / 2):
                self.events["joined_on_circle"] += 1
            else:
                continue
            self.events["joined_same_scan"] += id(t) in touched
            matched.append(i)
        if not matched:
            self.tracks.append(_RefTrack(self.params.max_circle_radius_m))
            matched = [len(self.tracks) - 1]
            self.events["started"] += 1
        keep = self.tracks[matched[0]]
        for i in matched[1:]:
            other = self.tracks[i]
            keep.absorb(other.keys, other.sums, other.counts)
            keep.lo, keep.hi = np.minimum(keep.lo, other.lo), np.maximum(keep.hi, other.hi)
            self.events["merged"] += 1
        keep.absorb(_ref_cell_keys(group), group, np.ones(len(group)))
        keep.lo, keep.hi = np.minimum(keep.lo, group.min(axis=0)), np.maximum(keep.hi, group.max(axis=0))
        for i in reversed(matched[1:]):
            del self.tracks[i]
        return keep

    @staticmethod
    def _on_circle(points, centre, radius, tolerance_m):
        return bool(np.any(np.abs(np.linalg.norm(points - centre, axis=1) - radius) < tolerance_m))

    @staticmethod
    def _near(group, track, reach_m):
        """Brute force: any sample closer than reach_m to a point of the group."""
        if len(track.keys) == 0:
            return False
        d2 = np.sum((group[:, None, :] - track.points[None, :, :]) ** 2, axis=2)
        return float(np.sqrt(d2.min())) < reach_m

    def nearest_points(self, position):
        if not self.tracks:
            return np.zeros((0, 2))
        return np.array([t.points[np.argmin(np.sum((t.points - position) ** 2, axis=1))] for t in self.tracks])


def _assert_same_tracks(ours, reference, where):
    assert len(ours.tracks) == len(reference.tracks), where
    for i, (a, b) in enumerate(zip(ours.tracks, reference.tracks)):
        for name in ("keys", "sums", "counts"):
            assert np.array_equal(getattr(a, name), getattr(b, name)), (where, i, name)
        assert np.array_equal(np.array(a.box), np.concatenate([b.lo, b.hi])), (where, i, "box")
        assert np.array_equal(a.points, b.points), (where, i)


def _replay_and_compare(scans, params=None):
    from testbed.sensing.estimation import EstimatorParams

    params = params or EstimatorParams()
    ours, reference = ObstacleMap(params), _Reference(params)
    for k, scan in enumerate(scans):
        ours_groups, reference_groups = ours.segment(scan), reference.segment(scan)
        assert len(ours_groups) == len(reference_groups), k
        assert all(np.array_equal(a, b) for a, b in zip(ours_groups, reference_groups)), k
        ours.update(scan)
        reference.update(scan)
        _assert_same_tracks(ours, reference, k)
        here = np.array([scan.origin.x, scan.origin.y])
        assert np.array_equal(ours.nearest_points(here), reference.nearest_points(here)), k
    centres, radii = ours.circles()
    for t, centre, radius in zip(reference.tracks, centres, radii):
        assert np.array_equal(t.fitted()[0], centre) and t.fitted()[1] == radius
    return reference.events


def _driven_scans(world_name, robot, count=80):
    """Lidar scans (with the robot's noise, seeded) of a drive weaving through the world."""
    from testbed.scenario.library import resolve_world

    world = load_world(resolve_world(world_name))
    spec = get_robot(robot)
    rng = np.random.default_rng(0)
    scans = []
    with Simulation(world, spec) as sim:
        for k in range(count):
            sim.drive(0.8 * spec.max_speed_m_s, 0.9 * spec.max_yaw_rate_rad_s * math.sin(0.15 * k))
            sim.step(30)
            scans.append(sim.scan(rng))
    return scans


@pytest.mark.parametrize("world_name, robot", [("fig67", "husky"), ("barn:60", "compact"), ("barn:0", "compact")])
def test_the_estimator_gives_the_reference_tracks_on_driven_scans(world_name, robot):
    events = _replay_and_compare(_driven_scans(world_name, robot))
    assert events["started"] > 3 and events["joined_near"] > 100  # the recorded scans exercised the association
    if world_name != "fig67":  # BARN's walls: obstacles merged, joins by circle, and groups joining this scan's tracks
        assert events["merged"] and events["joined_on_circle"] and events["joined_same_scan"], events


def _scene_scan(rng, origin, circles, rays, fov, dropout):
    """A lidar scan of circles (ranges in closed form, noise 1 cm, a fraction of rays lost)."""
    angles = np.linspace(-fov / 2, fov / 2, rays, endpoint=fov < 2 * math.pi - 1e-9)
    if fov >= 2 * math.pi - 1e-9:
        angles = np.linspace(-math.pi, math.pi, rays, endpoint=False)
    world = angles + origin[2]
    d = np.column_stack([np.cos(world), np.sin(world)])
    ranges = np.full(rays, np.inf)
    for (cx, cy), r in circles:
        f = np.asarray(origin[:2]) - (cx, cy)
        b = d @ f
        disc = b * b - (f @ f - r * r)
        t = -b - np.sqrt(np.where(disc >= 0, disc, 0.0))
        ok = (disc >= 0) & (t > 0)
        ranges = np.where(ok & (t < ranges), t, ranges)
    ranges = ranges + rng.normal(0, 0.01, rays)
    ranges[(ranges > 8.0) | (rng.random(rays) < dropout)] = np.inf
    return LidarScan(Pose2D(*origin), angles, ranges, 8.0)


def test_the_estimator_gives_the_reference_tracks_on_seeded_scenes():
    """Dense random scenes: touching and overlapping cylinders, lost rays, full-circle seams, partial fields of view."""
    from testbed.sensing.estimation import EstimatorParams

    rng = np.random.default_rng(42)
    totals: dict[str, int] = {}
    for scene in range(12):
        circles = [((rng.uniform(-4, 4), rng.uniform(-4, 4)), rng.uniform(0.1, 0.9)) for _ in range(rng.integers(4, 14))]
        rays, fov = int(rng.choice([180, 360, 720])), float(rng.choice([2 * math.pi, math.radians(270)]))
        scans = [_scene_scan(rng, (rng.uniform(-3, 3), rng.uniform(-3, 3), rng.uniform(-math.pi, math.pi)), circles,
                             rays, fov, dropout=float(rng.choice([0.0, 0.05, 0.3]))) for _ in range(12)]
        params = EstimatorParams(association_m=float(rng.choice([0.25, 0.4, 0.12])))
        for name, n in _replay_and_compare(scans, params).items():
            totals[name] = totals.get(name, 0) + n
    assert all(totals.values()), totals


def test_a_group_joining_one_obstacle_is_merged_as_the_whole_stack_written_out_again():
    """`join_one` (blocks copied, the group's cells merged; its cells all held already, or some new, before, among
    and after the held ones) against `merge_joined`, which writes every row out again: the same arrays to the bit."""
    from testbed.sensing import map_kernels
    from testbed.sensing.estimation import CELL_M, KEY_OFFSET

    rng = np.random.default_rng(5)
    tried = {"all held": 0, "some new": 0}
    for _ in range(60):
        keys, sums, counts = np.zeros(0, dtype=np.int64), np.zeros((0, 2)), np.zeros(0)
        starts, boxes = [], []
        for centre in rng.uniform(-5, 5, (int(rng.integers(1, 5)), 2)):  # obstacles, each its own sorted cells
            samples = centre + rng.normal(0, 0.3, (int(rng.integers(5, 80)), 2))
            k, sm, c, _ = map_kernels.absorb_points(np.zeros(0, dtype=np.int64), np.zeros((0, 2)), np.zeros(0),
                                                    samples, CELL_M, KEY_OFFSET)
            starts.append(len(keys))
            boxes.append([*samples.min(axis=0), *samples.max(axis=0)])
            keys, sums, counts = np.concatenate([keys, k]), np.vstack([sums, sm]), np.concatenate([counts, c])
        points = sums / counts[:, None]
        starts_a, boxes_a = np.array(starts, dtype=np.int64), np.array(boxes)
        k = int(rng.integers(len(starts)))
        stop = starts_a[k + 1] if k + 1 < len(starts) else len(keys)
        held = points[starts_a[k]:stop]
        if rng.random() < 0.5:  # on k's own cells only
            group = held[rng.integers(len(held), size=int(rng.integers(1, 30)))] + rng.uniform(-1e-3, 1e-3, (1, 2))
        else:
            group = held[rng.integers(len(held))] + rng.normal(0, 0.6, (int(rng.integers(1, 30)), 2))
        lo, hi = group.min(axis=0), group.max(axis=0)
        args = (keys, sums, counts, points, starts_a, boxes_a)
        tail = (group, lo[0], lo[1], hi[0], hi[1], CELL_M, KEY_OFFSET)
        ours = map_kernels.join_one(*args, k, *tail)
        theirs = map_kernels.merge_joined(*args, np.array([k], dtype=np.int64), *tail)
        assert all(np.array_equal(a, b) for a, b in zip(ours, theirs))
        tried["all held" if len(ours[0]) == len(keys) else "some new"] += 1
    assert min(tried.values()) > 10, tried


def test_loading_the_estimators_kernels_leaves_nothing_to_compile_at_the_first_scan():
    from testbed.sensing.estimation import _kernels, load_kernels

    names = ("add_groups", "forget_cells", "nearest_per_run", "edges")
    load_kernels()
    before = {name: len(getattr(_kernels(), name).signatures) for name in names}
    rng = np.random.default_rng(3)
    estimate = ObstacleMap()
    for _ in range(3):
        estimate.update(_scene_scan(rng, (0.0, 0.0, 0.0), [((1.5, 0.2), 0.3), ((-1.0, 2.0), 0.5)], 360, 2 * math.pi, 0.0))
    assert len(estimate.tracks) == 2
    assert {name: len(getattr(_kernels(), name).signatures) for name in names} == before == dict.fromkeys(names, 1)


def test_nearest_in_runs_is_each_runs_first_nearest_row():
    """Against np.argmin per run: the first of equally near rows wins, as argmin's."""
    from testbed.sensing.estimation import nearest_in_runs

    rng = np.random.default_rng(3)
    points = np.round(rng.uniform(-2, 2, (60, 2)), 1)  # coarse: ties happen
    starts = np.array([0, 7, 8, 30, 59])
    here = np.array([0.3, -0.2])
    runs = np.split(points, starts[1:])
    expected = [start + int(np.argmin(np.sum((run - here) ** 2, axis=1))) for start, run in zip(starts, runs)]
    assert nearest_in_runs(points, starts, here).tolist() == expected


def test_keeping_cells_gives_what_indexing_dividing_and_reducing_gave():
    """TrackedObstacle.keep in one compiled pass: the cells, their points and box as numpy's expressions give them."""
    from testbed.sensing.estimation import TrackedObstacle

    rng = np.random.default_rng(4)
    for _ in range(50):
        track = TrackedObstacle(1.0)
        points = rng.uniform(-3, 3, (int(rng.integers(1, 80)), 2))
        track.add_points(points, (*points.min(axis=0).tolist(), *points.max(axis=0).tolist()))
        mask = rng.random(len(track.keys)) < float(rng.choice([0.0, 0.5, 1.0]))
        keys, sums, counts = track.keys[mask], track.sums[mask], track.counts[mask]
        track.keep(mask)
        assert np.array_equal(track.keys, keys) and np.array_equal(track.sums, sums)
        assert np.array_equal(track.counts, counts) and np.array_equal(track.points, sums / counts[:, None])
        if mask.any():
            mine = sums / counts[:, None]
            assert track.box == (*mine.min(axis=0).tolist(), *mine.max(axis=0).tolist())
        else:
            assert track.box == (np.inf, np.inf, -np.inf, -np.inf)


def test_forgetting_gives_each_obstacle_what_dropping_its_cells_gives():
    """ObstacleMap.forget keeps the obstacles' cells in one stack: each obstacle's cells, points and box as
    TrackedObstacle.drop gives them (the others' untouched), those left with none gone, and the stack the kept
    obstacles' samples laid end to end; after new scans, a whole obstacle dropped and every one."""
    from testbed.sensing.estimation import run_starts

    rng = np.random.default_rng(8)
    estimate = ObstacleMap()
    scene = [((1.5, 0.2), 0.3), ((-1.0, 2.0), 0.5), ((2.5, -2.0), 0.4)]
    for _ in range(4):
        estimate.update(_scene_scan(rng, (0.0, 0.0, 0.0), scene, 360, 2 * math.pi, 0.0))
    assert len(estimate.tracks) == 3

    def forget_and_compare(cleared: np.ndarray) -> None:
        expected = []
        starts = estimate.surface_runs()[1]
        for k, track in enumerate(estimate.tracks):
            if cleared[starts[k]:starts[k] + len(track.keys)].any():
                track.drop(cleared, int(starts[k]))
            if len(track.keys):
                expected.append(track)
        estimate.forget(cleared)
        got = estimate.tracks
        assert len(got) == len(expected)
        for a, b in zip(got, expected):
            assert np.array_equal(a.keys, b.keys) and np.array_equal(a.sums, b.sums)
            assert np.array_equal(a.counts, b.counts) and np.array_equal(a.points, b.points) and a.box == b.box
            assert np.array_equal(a.centre, b.centre) and a.radius == b.radius
        points, starts = estimate.surface_runs()
        if expected:
            assert np.array_equal(points, np.concatenate([t.points for t in expected]))
            assert np.array_equal(starts, run_starts([len(t.keys) for t in expected]))
        else:
            assert not len(points) and not len(starts)

    for share in (0.3, 0.5):
        forget_and_compare(rng.random(len(estimate.surface_points())) < share)
        estimate.update(_scene_scan(rng, (0.0, 0.0, 0.0), [*scene, ((3.0, 3.0), 0.4)], 360, 2 * math.pi, 0.0))
    first = np.zeros(len(estimate.surface_points()), dtype=bool)
    first[: len(estimate.tracks[0].keys)] = True
    count = len(estimate.tracks)
    forget_and_compare(first)
    assert len(estimate.tracks) == count - 1
    forget_and_compare(np.ones(len(estimate.surface_points()), dtype=bool))
    assert not estimate.tracks and estimate.track_count == 0


def test_segment_splits_where_the_numpy_expression_did():
    """The groups' edges in one compiled pass: where the gap between neighbouring hits passes the breakpoint
    at the first one's range, or a ray between them saw nothing, as the numpy expression put them."""
    rng = np.random.default_rng(3)
    estimate, groups = ObstacleMap(), 0
    p = estimate.params
    for _ in range(200):
        count = int(rng.choice([360, 720]))
        angles = np.linspace(-math.pi, math.pi, count, endpoint=False)
        base = 3 + 1.5 * np.sin(angles * rng.integers(1, 8)) + np.repeat(rng.uniform(0, 3, count // 20), 20)
        ranges = np.where(rng.random(count) < 0.05, np.inf, base + rng.normal(0, 0.01, count))
        scan = LidarScan(Pose2D(*rng.uniform(-2, 2, 2), float(rng.uniform(-3, 3))), angles, ranges, 30.0)
        hit = np.isfinite(ranges)
        points, index, spacing = scan.hit_points(), np.flatnonzero(hit), float(np.mean(np.diff(angles)))
        breakpoint_m = np.maximum(p.split_distance_m, ranges[hit][:-1] * np.sin(spacing)
                                  / np.sin(p.worst_incidence_rad - spacing) + 3 * p.range_noise_m)
        gap = np.linalg.norm(np.diff(points, axis=0), axis=1)
        breaks = np.flatnonzero((np.diff(index) != 1) | (gap > breakpoint_m)) + 1
        expected = np.split(points, breaks)
        seam_m = max(p.split_distance_m, ranges[hit][-1] * np.sin(spacing) / np.sin(p.worst_incidence_rad - spacing)
                     + 3 * p.range_noise_m)
        if hit[0] and hit[-1] and len(expected) > 1 and np.linalg.norm(points[0] - points[-1]) <= seam_m:
            expected[0] = np.concatenate([expected.pop(), expected[0]])  # one group across the seam
        ours = estimate.segment(scan)
        assert len(ours) == len(expected) and all(np.array_equal(a, b) for a, b in zip(ours, expected))
        groups += len(ours)
    assert groups > 2000


def test_the_compiled_movers_arrays_are_numpys_expressions():
    """`carried_runs` and `near_points` (the local surface) against the numpy expressions they replaced, to the bit: runs carried
    on by their velocities (or not), each run's first nearest point, the points within a radius and their runs."""
    from planners.arcs import near_points
    from testbed.sensing.estimation import carried_runs, nearest_in_runs, run_starts

    rng = np.random.default_rng(5)
    for _ in range(300):
        sizes = rng.integers(1, 30, int(rng.integers(1, 12)))
        runs = [np.round(rng.uniform(-6, 6, (size, 2)), int(rng.choice([1, 8]))) for size in sizes]
        velocities = rng.uniform(-2, 2, (len(runs), 2))
        carried_s = np.where(rng.random(len(runs)) < 0.5, np.nan, rng.uniform(0.05, 1.0, len(runs)))
        position = np.round(rng.uniform(-3, 3, 2), 1)
        moved = [r if np.isnan(dt) else r + v * dt for r, v, dt in zip(runs, velocities, carried_s)]
        stacked = np.vstack(moved)
        offset = stacked - position
        local = np.einsum("ij,ij->i", offset, offset) <= 3.0 * 3.0
        expected_nearest = stacked[nearest_in_runs(stacked, run_starts(sizes), position)]
        out, nearest, within, owner = carried_runs(np.vstack(runs), run_starts(sizes), velocities, carried_s,
                                                   position, 3.0)
        assert np.array_equal(out, stacked) and np.array_equal(nearest, expected_nearest)
        assert np.array_equal(within, stacked[local])
        assert np.array_equal(owner, np.repeat(np.arange(len(runs)), sizes)[local])
        assert np.array_equal(near_points(stacked, position, 3.0), stacked[local])


def test_the_compiled_circle_system_and_hit_points_are_numpys():
    """fit_circle's mean and least-squares system, and a scan's hit points and ray ends, as numpy's expressions gave them."""
    from testbed.sensing.estimation import _kernels

    rng = np.random.default_rng(6)
    for _ in range(300):
        points = rng.normal(rng.uniform(-40, 40, 2), rng.uniform(0.01, 3), (int(rng.integers(1, 400)), 2))
        centroid, a, b = _kernels().circle_system(points)
        local = points - points.mean(axis=0)
        assert np.array_equal(centroid, points.mean(axis=0))
        assert np.array_equal(a, np.column_stack([local, np.ones(len(local))]))
        assert np.array_equal(b, np.sum(local**2, axis=1))
        assert _kernels().enclosing_radius(points, centroid) == float(np.max(np.linalg.norm(points - centroid, axis=1)))
        angles = np.linspace(-2.3, 2.3, int(rng.integers(2, 900)))
        ranges = np.where(rng.random(len(angles)) < 0.3, np.inf, rng.uniform(0.1, 30, len(angles)))
        scan = LidarScan(Pose2D(*rng.uniform(-20, 20, 2), float(rng.uniform(-3, 3))), angles, ranges, 30.0)
        hit = np.isfinite(ranges)
        cos_rays, sin_rays = scan.directions
        expected = np.column_stack([scan.origin.x + ranges[hit] * cos_rays[hit],
                                    scan.origin.y + ranges[hit] * sin_rays[hit]])
        assert np.array_equal(scan.hit_points(), expected)
        assert scan.spacing_rad == float(np.mean(np.diff(angles)))
        reach = np.where(hit, ranges, 30.0)
        ends = np.array([scan.origin.x, scan.origin.y]) + reach[:, None] * np.column_stack(scan.directions)
        assert scan.ray_ends().tobytes() == ends.tobytes()
