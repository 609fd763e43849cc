"""Gazebo SDF worlds to world files: the static cylinders and boxes of a `.world`, nothing guessed.

Only what a world file can hold is imported: static models whose collision geometry is a
vertical cylinder or a box turned about the vertical axis. Anything else (a mesh, a sphere, a
tilted pose, a model that moves) is refused with a WorldError naming the model rather than
dropped, so an imported world never silently differs from the one Gazebo simulates. Heights
above the ground (pose z) are not kept: every world-file obstacle stands on the ground.

A model with a `<plugin>` may be moved by it (DynaBARN's obstacles are, each by an animation
plugin compiled from its keyframes), so it is refused, unless the trajectories are given
(`trajectories`: DynaBARN's `trajectories.csv`, `obstacle,period_s,keyframe,time_s,x_m,y_m`): a
model whose plugin's name is a trajectory's becomes a mover on those keyframes, played as Gazebo's
PoseAnimation plays them (a looping spline, testbed.scenario.motion); its own <pose> is not used
(the animation sets the world pose). DynaBARN's files write `<pose frame=>`, which is not XML (an
attribute without a value): that one pattern is read as `frame=''`, as Gazebo's own parser takes it.
Standard library only (xml.etree); the file is read once, nothing is cached.
"""

from __future__ import annotations

import csv
import hashlib
import io
import math
import os
import re
import tempfile
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NoReturn

from testbed.errors import WorldError
from testbed.scenario import dynabarn
from testbed.scenario.barn import rules as barn_rules
from testbed.scenario.checks import MAX_MAGNITUDE, read_source, short
from testbed.scenario.world import NAME_PATTERN, load_world
from testbed.scenario.writer import dump_world

TILT_TOLERANCE_RAD = 1e-9  # a roll or pitch beyond this cannot be represented
STATE_TOLERANCE = 1e-6  # metres and radians: how far a <state> link pose may differ from the composed one
BOUNDS_MARGIN_M = 2.0
BARN_FILE_NAME = re.compile(r"world_(\d+)\.world")
SHAPES = ("cylinder", "box")
# Gazebo's own models that hold nothing an obstacle needs: the infinite ground plane (a world file has its
# floor) and the sun (a light). Any other <include> is refused: its model's shapes are not in the file.
HARMLESS_INCLUDES = ("model://ground_plane", "model://sun")

Pose = tuple[float, float, float]  # x, y, yaw: all that survives of an SDF pose in the ground plane
ZERO: Pose = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class _Model:
    """Where an error is: every problem inside a model names it (one line, via repr)."""

    path: Path
    name: str

    def fail(self, problem: str) -> NoReturn:
        raise WorldError(self.path, f"model {self.name!r}", problem)


# --- reading the file -------------------------------------------------------------------


def _read_world(path: Path) -> ET.Element:
    """The one <world> element of an SDF file, or a WorldError on the file as a whole."""
    data = read_source(path, "SDF file", "an SDF file")
    if b"<!DOCTYPE" in data or b"<!ENTITY" in data:  # SDF never needs them; refusing them rules out entity bombs
        raise WorldError(path, "", "holds a <!DOCTYPE> or <!ENTITY> declaration, which SDF files do not use")
    data = data.replace(b"<pose frame=>", b"<pose frame=''>")  # DynaBARN's files (module docstring)
    try:
        root = ET.fromstring(data)
    except ET.ParseError as exc:
        line, column = exc.position
        reason = re.sub(r": line \d+, column \d+$", "", str(exc))
        raise WorldError(path, "", f"malformed XML at line {line}, column {column + 1}: {reason}") from None
    if root.tag != "sdf":
        raise WorldError(path, "", f"is not an SDF file: its root element is <{short(root.tag)[1:-1]}>, not <sdf>")
    worlds = root.findall("world")
    if len(worlds) != 1:
        what = "no <world> (a model file?)" if not worlds else f"{len(worlds)} <world> elements"
        raise WorldError(path, "", f"is not an SDF world file: <sdf> holds {what}; it must hold exactly one")
    return worlds[0]


def _number(where: _Model, text: str, tag: str, prefix: str) -> float:
    try:
        value = float(text)
    except ValueError:
        where.fail(f"{prefix}<{tag}> must hold numbers, got {short(text)}")
    if not math.isfinite(value):
        where.fail(f"{prefix}<{tag}> must hold finite numbers, got {short(text)}")
    if abs(value) > MAX_MAGNITUDE:
        where.fail(f"{prefix}<{tag}> must hold numbers at most {MAX_MAGNITUDE:g} in magnitude, got {short(text)}")
    return value


def _numbers(where: _Model, element: ET.Element, tag: str, count: int, prefix: str = "") -> list[float]:
    parts = (element.text or "").split()
    if len(parts) != count:
        where.fail(f"{prefix}<{tag}> must hold {count} numbers, got {short((element.text or '').strip())}")
    return [_number(where, part, tag, prefix) for part in parts]


def _positive(where: _Model, value: float, tag: str, prefix: str) -> float:
    if value <= 0:
        where.fail(f"{prefix}<{tag}> must be positive, got {value!r}")
    return value


def _angle(value: float) -> float:
    """An angle in [-pi, pi]; -0.0 becomes 0.0 so the written file has no '-0'."""
    return math.remainder(value, math.tau) + 0.0


def _pose(where: _Model, owner: ET.Element, prefix: str, frames: set[str]) -> Pose:
    """The <pose> child of `owner` in the plane; refuses tilts, which a ground-plane obstacle cannot have.

    `frames` are the `relative_to` values that mean the parent's frame (the default); the SDF 1.6
    `frame` attribute is ignored (BARN's files all say frame='').
    """
    element = owner.find("pose")
    if element is None or not (element.text or "").strip():
        return ZERO
    relative = element.get("relative_to", "")
    if relative not in frames:
        where.fail(f"{prefix}<pose relative_to={relative!r}> cannot be imported: only poses relative to the parent")
    rotation = element.get("rotation_format", "euler_rpy")
    if rotation == "euler_rpy":
        x, y, _z, roll, pitch, yaw = _numbers(where, element, "pose", 6, prefix)
        if element.get("degrees", "false").strip().lower() in ("true", "1"):
            roll, pitch, yaw = math.radians(roll), math.radians(pitch), math.radians(yaw)
        tilted = abs(_angle(roll)) > TILT_TOLERANCE_RAD or abs(_angle(pitch)) > TILT_TOLERANCE_RAD
        tilt = f"roll {roll!r}, pitch {pitch!r}"
    elif rotation == "quat_xyzw":
        x, y, _z, qx, qy, qz, qw = _numbers(where, element, "pose", 7, prefix)
        norm = math.sqrt(qx * qx + qy * qy + qz * qz + qw * qw)
        if norm == 0:
            where.fail(f"{prefix}<pose> has a zero quaternion")
        yaw = 2 * math.atan2(qz, qw)
        tilted = abs(qx / norm) > TILT_TOLERANCE_RAD or abs(qy / norm) > TILT_TOLERANCE_RAD
        tilt = f"quaternion x {qx!r}, y {qy!r}"
    else:
        where.fail(f"{prefix}<pose rotation_format={rotation!r}> is unknown (euler_rpy or quat_xyzw)")
    if tilted:
        where.fail(f"{prefix}<pose> is tilted ({tilt}): only rotations about the vertical axis (yaw) can be imported")
    return x, y, _angle(yaw)


def _compose(outer: Pose, inner: Pose) -> Pose:
    """`inner` (in the frame of `outer`) in the frame `outer` is given in."""
    x, y, yaw = outer
    c, s = math.cos(yaw), math.sin(yaw)
    return x + c * inner[0] - s * inner[1], y + s * inner[0] + c * inner[1], _angle(yaw + inner[2])


def _static(where: _Model, model: ET.Element) -> bool:
    element = model.find("static")
    if element is None:
        return False  # SDF's default
    text = (element.text or "").strip().lower()
    if text not in ("1", "true", "0", "false"):
        where.fail(f"<static> must be 1, 0, true or false, got {short(text)}")
    return text in ("1", "true")


def _shape(where: _Model, collision: ET.Element, prefix: str) -> ET.Element:
    geometry = collision.find("geometry")
    if geometry is None:
        where.fail(f"{prefix}has no <geometry>")
    shapes = list(geometry)
    if len(shapes) != 1:
        where.fail(f"{prefix}<geometry> must hold one shape, got {len(shapes)}")
    return shapes[0]


def _collisions(model: ET.Element) -> list[tuple[ET.Element, ET.Element]]:
    return [(link, collision) for link in model.findall("link") for collision in link.findall("collision")]


def _is_ground(model: ET.Element) -> bool:
    """A ground_plane-like model: collision geometry, all of it infinite planes (the world has its own floor)."""
    geometries = [collision.find("geometry") for _, collision in _collisions(model)]
    return bool(geometries) and all(g is not None and [child.tag for child in g] == ["plane"] for g in geometries)


# --- the <state> block -------------------------------------------------------------------


def _states(path: Path, world: ET.Element) -> dict[str, ET.Element]:
    """The <state> model entries by name: Gazebo applies the world's first <state> over the models' poses."""
    state = world.find("state")
    if state is None:
        return {}
    for tag in ("insertions", "deletions"):
        if state.find(tag) is not None:
            raise WorldError(path, "state", f"holds <{tag}>: models added or removed by a saved state cannot be "
                                            "imported (save the world again in Gazebo)")
    entries: dict[str, ET.Element] = {}
    for entry in state.findall("model"):
        entries.setdefault(entry.get("name", ""), entry)
    return entries


def _state_pose(where: _Model, entry: ET.Element) -> Pose | None:
    """The model's pose as saved in <state> (None if it gives none); a scaled model cannot be imported."""
    scale = entry.find("scale")
    text = "" if scale is None else (scale.text or "").strip()
    if scale is not None and text:
        if any(abs(v - 1.0) > STATE_TOLERANCE for v in _numbers(where, scale, "scale", 3, "<state> ")):
            where.fail(f"<state> scales the model by {short(text)}: only scale 1 1 1 can be imported")
    if entry.find("pose") is None:
        return None
    return _pose(where, entry, "<state> ", {"", "world"})


def _check_state_link(where: _Model, entry: ET.Element | None, link: str, expected: Pose) -> None:
    """A <state> link pose (world frame) must agree with model pose and link pose: else which one holds is unclear."""
    if entry is None:
        return
    for state_link in entry.findall("link"):
        if state_link.get("name", "") != link or state_link.find("pose") is None:
            continue
        got = _pose(where, state_link, f"<state> link {link!r} ", {"", "world"})
        if (math.dist(got[:2], expected[:2]) > STATE_TOLERANCE
                or abs(_angle(got[2] - expected[2])) > STATE_TOLERANCE):
            where.fail(f"<state> puts link {link!r} at x, y, yaw = {_triple(got)} but the model and link poses put it "
                       f"at {_triple(expected)}")


def _triple(pose: Pose) -> str:
    return ", ".join(f"{v:.6g}" for v in pose)


# --- obstacles ---------------------------------------------------------------------------


def _obstacle(where: _Model, shape: ET.Element, pose: Pose, prefix: str) -> dict[str, Any]:
    x, y, yaw = pose
    xy = [x + 0.0, y + 0.0]
    if shape.tag == "cylinder":  # SDF's defaults: radius 1, length 1
        radius_element, length_element = shape.find("radius"), shape.find("length")
        radius = 1.0 if radius_element is None else _numbers(where, radius_element, "radius", 1, prefix)[0]
        length = 1.0 if length_element is None else _numbers(where, length_element, "length", 1, prefix)[0]
        return {"type": "cylinder", "xy": xy, "radius": _positive(where, radius, "radius", prefix),
                "height": _positive(where, length, "length", prefix)}
    if shape.tag == "box":  # SDF's default: size 1 1 1
        size_element = shape.find("size")
        size = [1.0, 1.0, 1.0] if size_element is None else _numbers(where, size_element, "size", 3, prefix)
        sx, sy, sz = (_positive(where, v, "size", prefix) for v in size)
        return {"type": "box", "xy": xy, "size": [sx, sy], "yaw": yaw, "height": sz}
    where.fail(f"{prefix}a <{short(shape.tag)[1:-1]}> geometry cannot be imported (only <cylinder> and <box>)")


Keyframes = list[list[float]]  # [t, x, y] rows, as a world file's `motion.keyframes`


def _mover(where: _Model, model: ET.Element, keyframes: Keyframes) -> dict[str, Any]:
    """A model its plugin animates on `keyframes`: its one collision shape, on them (its pose is the animation's)."""
    collisions = _collisions(model)
    if len(collisions) != 1:
        where.fail(f"is animated by its plugin but has {len(collisions)} collision shapes: only a model of one "
                   "can be imported as a mover")
    link, collision = collisions[0]
    link_name = link.get("name", "")
    prefix = f"link {link_name!r} collision {collision.get('name', '')!r}: "
    if (_pose(where, link, f"link {link_name!r} ", {"", "__model__", where.name}) != ZERO
            or _pose(where, collision, prefix, {"", link_name}) != ZERO):
        where.fail(f"{prefix}sits off its model's origin: a mover's shape must be at the origin its animation moves")
    obstacle = _obstacle(where, _shape(where, collision, prefix), ZERO, prefix)
    del obstacle["xy"]  # where its motion starts
    obstacle.pop("yaw", None)
    obstacle["motion"] = {"keyframes": keyframes, "interpolation": "spline", "repeat": "loop"}
    return obstacle


def _plugin_trajectory(where: _Model, model: ET.Element, trajectories: dict[str, Keyframes] | None) -> Keyframes | None:
    """The keyframes of the plugin that animates the model (None: it has no plugin); a plugin without a
    trajectory is a WorldError."""
    plugins = model.findall("plugin")
    if not plugins:
        return None
    names = [(p.get("name", ""), Path(p.get("filename", "")).stem.removeprefix("lib")) for p in plugins]
    if trajectories is None:
        where.fail(f"holds a <plugin> ({names[0][1] or names[0][0]!r}), which may move it: give its trajectory "
                   "(--trajectories) to import it as a mover")
    for name, stem in names:
        for key in (name, stem):
            if key in trajectories:
                return trajectories[key]
    where.fail(f"holds a <plugin> ({names[0][1] or names[0][0]!r}) whose trajectory is not in the trajectories file")


def _model_obstacles(where: _Model, model: ET.Element, state: ET.Element | None,
                     trajectories: dict[str, Keyframes] | None = None) -> list[dict[str, Any]]:
    for tag in ("model", "include"):
        nested = model.find(tag)
        if nested is not None and (tag == "include" or nested.find(".//collision") is not None):
            where.fail(f"holds a nested <{tag}>, which cannot be imported")
    collisions = _collisions(model)
    if not collisions:
        return []
    keyframes = _plugin_trajectory(where, model, trajectories)
    if keyframes is not None:
        return [_mover(where, model, keyframes)]
    if not _static(where, model):
        where.fail("is not static (<static>1</static>) but has collision geometry: a moving obstacle cannot be "
                   "imported")
    saved = _state_pose(where, state) if state is not None else None
    model_pose = saved if saved is not None else _pose(where, model, "", {"", "world"})
    obstacles = []
    for link, collision in collisions:
        link_name, collision_name = link.get("name", ""), collision.get("name", "")
        link_prefix = f"link {link_name!r} "
        link_pose = _compose(model_pose, _pose(where, link, link_prefix, {"", "__model__", where.name}))
        _check_state_link(where, state, link_name, link_pose)
        prefix = f"{link_prefix}collision {collision_name!r}: "
        pose = _compose(link_pose, _pose(where, collision, prefix, {"", link_name}))
        obstacles.append(_obstacle(where, _shape(where, collision, prefix), pose, prefix))
    return obstacles


def read_trajectories(path: Path) -> dict[str, Keyframes]:
    """DynaBARN's trajectories file: each obstacle's keyframes [t, x, y], in keyframe order (WorldError naming the
    row and field where it is not that)."""
    path = Path(path)
    text = read_source(path, "trajectories file", "a CSV file").decode("utf-8", errors="replace")
    reader = csv.DictReader(io.StringIO(text))
    columns = ("obstacle", "keyframe", "time_s", "x_m", "y_m")
    missing = [c for c in columns if c not in (reader.fieldnames or [])]
    if missing:
        raise WorldError(path, "header", f"lacks the column(s) {', '.join(missing)} (expected "
                                         "obstacle,period_s,keyframe,time_s,x_m,y_m)")
    rows: dict[str, list[tuple[int, int, list[float]]]] = {}
    for line, row in enumerate(reader, start=2):
        name = (row["obstacle"] or "").strip()
        if not name:
            raise WorldError(path, f"line {line}, obstacle", "is empty")
        values = []
        for column in columns[1:]:
            try:
                value = float(row[column] or "")
            except ValueError:
                problem = f"must be a number, got {short(row[column])}"
                raise WorldError(path, f"line {line}, {column}", problem) from None
            if not math.isfinite(value):
                raise WorldError(path, f"line {line}, {column}", f"must be finite, got {short(row[column])}")
            values.append(value)
        if values[0] != int(values[0]) or values[0] < 0:
            problem = f"must be a whole number from 0, got {short(row['keyframe'])}"
            raise WorldError(path, f"line {line}, keyframe", problem)
        rows.setdefault(name, []).append((int(values[0]), line, values[1:]))
    if not rows:
        raise WorldError(path, "", "holds no trajectory")
    out: dict[str, Keyframes] = {}
    for name, frames in rows.items():
        frames.sort(key=lambda f: f[0])
        for (k0, _, (t0, *_)), (k1, line, (t1, *_)) in zip(frames, frames[1:]):
            if k1 == k0:
                raise WorldError(path, f"line {line}, keyframe", f"{name!r} has keyframe {k1} twice")
            if t1 <= t0:
                raise WorldError(path, f"line {line}, time_s", f"{name!r}'s keyframe {k1} is at {t1:g} s, not after "
                                                               f"its keyframe {k0} ({t0:g} s)")
        if frames[0][2][0] != 0:
            raise WorldError(path, f"line {frames[0][1]}, time_s", f"{name!r}'s first keyframe must be at 0 s, got "
                                                                   f"{frames[0][2][0]:g}")
        out[name] = [frame for *_, frame in frames]
    return out


def read_sdf_obstacles(path: Path, trajectories: dict[str, Keyframes] | None = None) -> list[dict[str, Any]]:
    """The obstacles of an SDF world as world-file data, in the order of the file's models.

    One obstacle per <collision>; ground planes and models without collision are skipped; a model a plugin
    animates is a mover on its trajectory (given `trajectories`); anything a world file cannot hold is a
    WorldError naming the model.
    """
    path = Path(path)
    world = _read_world(path)
    states = _states(path, world)
    for include in world.findall("include"):
        uri = (include.findtext("uri") or "").strip()
        if uri in HARMLESS_INCLUDES:
            continue
        raise WorldError(path, f"include {uri!r}", "included models cannot be imported: save the world from Gazebo "
                                                  "so its models are written out in full")
    obstacles: list[dict[str, Any]] = []
    for model in world.findall("model"):
        name = model.get("name", "")
        if _is_ground(model):
            continue
        obstacles.extend(_model_obstacles(_Model(path, name), model, states.get(name), trajectories))
    return obstacles


# --- world data and the world file --------------------------------------------------------


def _point(path: Path, field: str, value: Any) -> list[float]:
    if value is None:
        raise WorldError(path, field, "is required (or import with barn=True for BARN's start and goal)")
    try:
        point = [float(v) for v in value]
    except (TypeError, ValueError):
        raise WorldError(path, field, f"must be two numbers x, y, got {short(value)}") from None
    if len(point) != 2 or not all(math.isfinite(v) for v in point):
        raise WorldError(path, field, f"must be two finite numbers x, y, got {short(value)}")
    return point


def _extent(obstacle: dict[str, Any]) -> tuple[float, float, float, float]:
    if "motion" in obstacle:  # a mover: its keyframes, grown by its footprint (a spline's swing is in the margin)
        frames = obstacle["motion"]["keyframes"]
        reach = obstacle["radius"] if obstacle["type"] == "cylinder" else math.hypot(*obstacle["size"]) / 2
        xs, ys = [f[1] for f in frames], [f[2] for f in frames]
        return min(xs) - reach, min(ys) - reach, max(xs) + reach, max(ys) + reach
    (x, y), yaw = obstacle["xy"], obstacle.get("yaw", 0.0)
    if obstacle["type"] == "cylinder":
        hx = hy = obstacle["radius"]
    else:
        c, s, (sx, sy) = abs(math.cos(yaw)), abs(math.sin(yaw)), obstacle["size"]
        hx, hy = (c * sx + s * sy) / 2, (s * sx + c * sy) / 2
    return x - hx, y - hy, x + hx, y + hy


def _bounds(obstacles: list[dict[str, Any]], points: list[list[float]]) -> list[float]:
    boxes = [_extent(o) for o in obstacles] + [(p[0], p[1], p[0], p[1]) for p in points]
    m = BOUNDS_MARGIN_M
    return [min(b[0] for b in boxes) - m, min(b[1] for b in boxes) - m,
            max(b[2] for b in boxes) + m, max(b[3] for b in boxes) + m]


def _counted(obstacles: list[dict[str, Any]]) -> str:
    counts = [(sum(o["type"] == kind for o in obstacles), kind) for kind in SHAPES]
    parts = [f"{n} {kind}{'' if n == 1 else 'es' if kind.endswith('x') else 's'}" for n, kind in counts if n]
    return ", ".join(parts) or "no obstacles"


def barn_index(path: Path) -> int | None:
    """BARN's world index from a file name like `world_12.world`, else None."""
    match = BARN_FILE_NAME.fullmatch(Path(path).name)
    return int(match.group(1)) if match else None


def sdf_world_data(path: Path, *, barn: bool = False, start: tuple[float, float] | None = None,
                   goal: tuple[float, float] | None = None, name: str | None = None,
                   trajectories: Path | None = None) -> dict[str, Any]:
    """World data for `dump_world`: the SDF's obstacles with BARN's rules (DynaBARN's, given its `trajectories`),
    or with a start and goal of one's own."""
    path = Path(path)
    obstacles = read_sdf_obstacles(path, read_trajectories(trajectories) if trajectories is not None else None)
    world_name = name if name is not None else re.sub(r"[^A-Za-z0-9_-]", "-", path.stem)
    if not NAME_PATTERN.fullmatch(world_name):
        raise WorldError(path, "name", f"{short(world_name)} may hold only ASCII letters, digits, '-' and '_'")
    description = f"Imported from the Gazebo SDF file {path.name}: {_counted(obstacles)}"
    if barn:
        for field, value in (("start", start), ("goal", goal)):
            if value is not None:
                raise WorldError(path, field, "is BARN's own with barn=True; give a start and goal only without it")
        index = barn_index(path)
        benchmark = "DynaBARN" if trajectories is not None else "BARN"
        which = f"{benchmark} world {index}" if index is not None else f"a {benchmark} world"
        description = f"{description}; {which} with the benchmark's start, goal and rules."
        if trajectories is not None:
            if index is not None and not 0 <= index < dynabarn.WORLD_COUNT:
                raise WorldError(path, "", f"DynaBARN has worlds 0 to {dynabarn.WORLD_COUNT - 1}: the file's name "
                                           f"says {index}")
            rules = dynabarn.rules(index)
        else:
            rules = barn_rules(index)
        return {"name": world_name, "description": description, **rules, "obstacles": obstacles}
    start_xy, goal_xy = _point(path, "start", start), _point(path, "goal", goal)
    return {"name": world_name, "description": f"{description}.", "bounds": _bounds(obstacles, [start_xy, goal_xy]),
            "start": start_xy, "goal": goal_xy, "obstacles": obstacles}


def _header(path: Path, barn: bool, trajectories: Path | None) -> str:
    digest = hashlib.sha256(path.read_bytes()).hexdigest()
    lines = [f"Imported by testbed from the Gazebo SDF file {path.name}", f"(sha256 {digest})."]
    if trajectories is not None:
        lines.append(f"Movers on the keyframes of {Path(trajectories).name} "
                     f"(sha256 {hashlib.sha256(Path(trajectories).read_bytes()).hexdigest()}).")
    if barn and trajectories is not None:
        lines.append("DynaBARN (BARN's moving-obstacle worlds), from Daffan/the-barn-challenge, "
                     "MIT licence, copyright 2022 Zifan Xu.")
    elif barn:
        lines.append("BARN (Benchmark for Autonomous Robot Navigation), from Daffan/the-barn-challenge, "
                     "MIT licence, copyright 2022 Zifan Xu.")
    return "\n".join(lines)


def import_sdf(path: Path, out: Path, *, barn: bool = False, start: tuple[float, float] | None = None,
               goal: tuple[float, float] | None = None, name: str | None = None,
               trajectories: Path | None = None) -> Path:
    """Write an SDF world as a world file, atomically; `out` is only replaced by a file that loads.

    The text goes to a temporary file beside `out`, is loaded with `load_world`, and only then
    renamed over `out`: a world that fails to load leaves no output (and any earlier `out` intact).
    """
    path, out = Path(path), Path(out)
    if out.is_dir():
        raise WorldError(out, "--out", "is a folder; give the name of the world file to write (e.g. world.yaml)")
    if not out.parent.is_dir():
        raise WorldError(out, "--out", f"its folder {str(out.parent)!r} does not exist")
    if out.exists() and path.exists() and os.path.samefile(out, path):
        raise WorldError(out, "--out", "is the SDF file being imported")
    data = sdf_world_data(path, barn=barn, start=start, goal=goal, name=name, trajectories=trajectories)
    text = dump_world(data, header=_header(path, barn, trajectories))
    try:
        fd, tmp = tempfile.mkstemp(dir=out.parent, prefix=f".{out.name}.", suffix=".tmp")
    except OSError as exc:
        raise WorldError(out, "--out", f"cannot be written: {exc.strerror}") from None
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(text)
        os.chmod(tmp, 0o644)
        try:
            load_world(tmp)
        except WorldError as exc:
            raise WorldError(out, exc.field, exc.problem) from None
        os.replace(tmp, out)
    except OSError as exc:
        Path(tmp).unlink(missing_ok=True)
        raise WorldError(out, "--out", f"cannot be written: {exc.strerror}") from None
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return out
