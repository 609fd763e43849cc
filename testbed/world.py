"""Worlds are plain YAML files, one scenario each, loaded into frozen dataclasses.

Every problem is reported as a WorldError naming the file, the field path
(`obstacles[3].radius`) and what is wrong. Units: metres and radians.
"""

from __future__ import annotations

import difflib
import hashlib
import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Union

import yaml

from testbed.errors import WorldError

DEFAULT_GOAL_TOLERANCE_M = 0.3
DEFAULT_TIME_LIMIT_S = 120.0
DEFAULT_OBSTACLE_HEIGHT_M = 1.0
NAME_PATTERN = re.compile(r"[A-Za-z0-9_-]+")
MAX_MAGNITUDE = 1e6  # metres or radians; anything larger is a typo, and overflows the geometry


@dataclass(frozen=True)
class CylinderObstacle:
    xy: tuple[float, float]
    radius: float
    height: float = DEFAULT_OBSTACLE_HEIGHT_M


@dataclass(frozen=True)
class BoxObstacle:
    xy: tuple[float, float]
    size: tuple[float, float]
    yaw: float = 0.0
    height: float = DEFAULT_OBSTACLE_HEIGHT_M


@dataclass(frozen=True)
class UrdfObstacle:
    path: Path  # resolved, inside the world file's folder
    xy: tuple[float, float]
    yaw: float = 0.0


Obstacle = Union[CylinderObstacle, BoxObstacle, UrdfObstacle]


@dataclass(frozen=True)
class World:
    name: str
    description: str
    bounds: tuple[float, float, float, float]  # xmin, ymin, xmax, ymax
    start: tuple[float, float]
    start_yaw: float
    goal: tuple[float, float]
    goal_tolerance: float
    time_limit_s: float
    obstacles: tuple[Obstacle, ...]
    source: Path
    content_sha256: str  # of the file and every URDF it names: the identity of the scenario

    def inside_bounds(self, x: float, y: float) -> bool:
        xmin, ymin, xmax, ymax = self.bounds
        return xmin <= x <= xmax and ymin <= y <= ymax


# --- YAML with duplicate keys refused -------------------------------------------------


class _StrictLoader(yaml.SafeLoader):
    """SafeLoader that refuses duplicate keys and reads 1e3 as a number (YAML 1.2 floats)."""


def _construct_mapping(loader: _StrictLoader, node: yaml.MappingNode, deep: bool = False) -> dict:
    seen: set = set()
    for key_node, _ in node.value:
        if key_node.tag == "tag:yaml.org,2002:merge":
            continue  # '<<' merge keys are resolved by SafeLoader itself
        if not isinstance(key_node, yaml.ScalarNode):
            raise yaml.constructor.ConstructorError(None, None, "a key must be a plain name", key_node.start_mark)
        key = loader.construct_object(key_node, deep=deep)
        if key in seen:
            raise yaml.constructor.ConstructorError(None, None, f"duplicate key {key!r}", key_node.start_mark)
        seen.add(key)
    return yaml.SafeLoader.construct_mapping(loader, node, deep=deep)


_StrictLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _construct_mapping)
_StrictLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:[0-9][0-9_]*)(?:\.[0-9_]*)?[eE][-+]?[0-9]+$"),
    list("-+0123456789"),
)


def _parse_yaml(source: Path, text: str) -> Any:
    try:
        return yaml.load(text, Loader=_StrictLoader)  # SafeLoader underneath: no arbitrary objects
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        line = f"line {mark.line + 1}, column {mark.column + 1}" if mark else "unknown line"
        problem = exc.problem or exc.context or "malformed YAML"
        raise WorldError(source, "", f"YAML syntax error at {line}: {problem}") from None
    except yaml.YAMLError as exc:
        raise WorldError(source, "", f"YAML error: {exc}") from None
    except RecursionError:
        raise WorldError(source, "", "YAML is nested too deeply") from None


# --- field checks -----------------------------------------------------------------------


class _Checker:
    def __init__(self, source: Path) -> None:
        self.source = source

    def fail(self, field: str, problem: str) -> None:
        raise WorldError(self.source, field, problem)

    def mapping(self, value: Any, field: str, required: set[str], optional: set[str]) -> dict:
        what = field or "the file"
        if not isinstance(value, dict):
            self.fail(field, f"{what} must be a mapping of keys to values, got {_kind(value)}")
        known = required | optional
        for key in value:
            if not isinstance(key, str):
                self.fail(field, f"key {key!r} must be a string")
            if key not in known:
                close = difflib.get_close_matches(key, sorted(known), n=1)
                hint = f"; did you mean {close[0]!r}?" if close else ""
                self.fail(_join(field, key), f"unknown key{hint} (known: {', '.join(sorted(known))})")
        for key in sorted(required):
            if key not in value:
                self.fail(_join(field, key), "required key is missing")
        return value

    def number(self, value: Any, field: str, *, positive: bool = False, non_negative: bool = False) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            self.fail(field, f"must be a number, got {_kind(value)}")
        try:
            number = float(value)
        except OverflowError:
            number = math.inf
        if not math.isfinite(number):
            self.fail(field, f"must be a finite number, got {_short(value)}")
        if abs(number) > MAX_MAGNITUDE:
            self.fail(field, f"must be at most {MAX_MAGNITUDE:g} in magnitude, got {_short(value)}")
        if positive and number <= 0:
            self.fail(field, f"must be positive, got {value!r}")
        if non_negative and number < 0:
            self.fail(field, f"must not be negative, got {value!r}")
        return number

    def vector(self, value: Any, field: str, length: int, **number_rules: bool) -> tuple[float, ...]:
        if not isinstance(value, list) or len(value) != length:
            self.fail(field, f"must be a list of {length} numbers, got {_describe(value)}")
        return tuple(self.number(v, f"{field}[{i}]", **number_rules) for i, v in enumerate(value))

    def text(self, value: Any, field: str) -> str:
        if not isinstance(value, str):
            self.fail(field, f"must be text, got {_kind(value)}")
        return value


def _short(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 40 else text[:37] + "..."


def _join(field: str, key: str) -> str:
    return f"{field}.{key}" if field else key


def _kind(value: Any) -> str:
    if value is None:
        return "nothing (null)"
    return {bool: "true/false", int: "a number", float: "a number", str: "text",
            list: "a list", dict: "a mapping"}.get(type(value), type(value).__name__)


def _describe(value: Any) -> str:
    if isinstance(value, list):
        return f"a list of {len(value)}"
    return _kind(value)


# --- obstacles --------------------------------------------------------------------------


def _cylinder(c: _Checker, raw: Any, field: str, folder: Path) -> CylinderObstacle:
    c.mapping(raw, field, {"type", "xy", "radius"}, {"height"})
    return CylinderObstacle(
        xy=c.vector(raw["xy"], f"{field}.xy", 2),  # type: ignore[arg-type]
        radius=c.number(raw["radius"], f"{field}.radius", positive=True),
        height=c.number(raw.get("height", DEFAULT_OBSTACLE_HEIGHT_M), f"{field}.height", positive=True),
    )


def _box(c: _Checker, raw: Any, field: str, folder: Path) -> BoxObstacle:
    c.mapping(raw, field, {"type", "xy", "size"}, {"yaw", "height"})
    return BoxObstacle(
        xy=c.vector(raw["xy"], f"{field}.xy", 2),  # type: ignore[arg-type]
        size=c.vector(raw["size"], f"{field}.size", 2, positive=True),  # type: ignore[arg-type]
        yaw=c.number(raw.get("yaw", 0.0), f"{field}.yaw"),
        height=c.number(raw.get("height", DEFAULT_OBSTACLE_HEIGHT_M), f"{field}.height", positive=True),
    )


def _urdf(c: _Checker, raw: Any, field: str, folder: Path) -> UrdfObstacle:
    c.mapping(raw, field, {"type", "path", "xy"}, {"yaw"})
    relative = c.text(raw["path"], f"{field}.path")
    if not relative.strip():
        c.fail(f"{field}.path", "must name a URDF file")
    if "\0" in relative:
        c.fail(f"{field}.path", "must not contain a NUL character")
    try:
        resolved = (folder / relative).resolve()
        inside = resolved.is_relative_to(folder.resolve())
        exists, regular = resolved.exists(), resolved.is_file()
    except (OSError, RuntimeError) as exc:  # symlink loops, names too long
        c.fail(f"{field}.path", f"{_short(relative)} cannot be resolved: {getattr(exc, 'strerror', None) or exc}")
    if not inside:
        c.fail(f"{field}.path", f"{relative!r} resolves outside the world file's folder ({folder})")
    if not exists:
        c.fail(f"{field}.path", f"no such file: {resolved}")
    if not regular:
        c.fail(f"{field}.path", f"not a regular file: {resolved}")
    return UrdfObstacle(
        path=resolved,
        xy=c.vector(raw["xy"], f"{field}.xy", 2),  # type: ignore[arg-type]
        yaw=c.number(raw.get("yaw", 0.0), f"{field}.yaw"),
    )


_OBSTACLE_TYPES: dict[str, Callable[[_Checker, Any, str, Path], Obstacle]] = {
    "cylinder": _cylinder,
    "box": _box,
    "urdf": _urdf,
}


def _obstacle(c: _Checker, raw: Any, field: str, folder: Path) -> Obstacle:
    if not isinstance(raw, dict):
        c.fail(field, f"must be a mapping with a 'type', got {_kind(raw)}")
    if "type" not in raw:
        c.fail(f"{field}.type", f"required key is missing (one of: {', '.join(_OBSTACLE_TYPES)})")
    kind = raw["type"]
    if not isinstance(kind, str) or kind not in _OBSTACLE_TYPES:
        close = difflib.get_close_matches(str(kind), list(_OBSTACLE_TYPES), n=1)
        hint = f"; did you mean {close[0]!r}?" if close else ""
        c.fail(f"{field}.type", f"unknown obstacle type {kind!r}{hint} (known: {', '.join(_OBSTACLE_TYPES)})")
    return _OBSTACLE_TYPES[kind](c, raw, field, folder)


# --- the world --------------------------------------------------------------------------

_REQUIRED = {"name", "bounds", "start", "goal", "obstacles"}
_OPTIONAL = {"description", "start_yaw", "goal_tolerance", "time_limit_s"}


def load_world(path: Path | str) -> World:
    """Read and validate a world file. Placement against a robot: `check_placement`."""
    source = Path(path)
    try:
        special = source.exists() and not source.is_dir() and not source.is_file()
    except OSError as exc:
        raise WorldError(source, "", f"cannot be read: {exc.strerror}") from None
    if special:
        raise WorldError(source, "", "is not a regular file")
    try:
        data = source.read_bytes()
    except FileNotFoundError:
        raise WorldError(source, "", "no such world file") from None
    except IsADirectoryError:
        raise WorldError(source, "", "is a folder, not a world file") from None
    except OSError as exc:
        raise WorldError(source, "", f"cannot be read: {exc.strerror}") from None
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError:
        raise WorldError(source, "", "is not UTF-8 text") from None
    raw = _parse_yaml(source, text)
    c = _Checker(source)
    c.mapping(raw, "", _REQUIRED, _OPTIONAL)

    name = c.text(raw["name"], "name")
    if not NAME_PATTERN.fullmatch(name):
        c.fail("name", f"{_short(name)} may hold only ASCII letters, digits, '-' and '_'")
    description = c.text(raw.get("description", ""), "description").strip()
    bounds = c.vector(raw["bounds"], "bounds", 4)
    if not (bounds[0] < bounds[2] and bounds[1] < bounds[3]):
        c.fail("bounds", f"must be [xmin, ymin, xmax, ymax] with xmin < xmax and ymin < ymax, got {list(bounds)}")
    start = c.vector(raw["start"], "start", 2)
    goal = c.vector(raw["goal"], "goal", 2)
    for field, point in (("start", start), ("goal", goal)):
        if not (bounds[0] <= point[0] <= bounds[2] and bounds[1] <= point[1] <= bounds[3]):
            c.fail(field, f"{list(point)} lies outside the bounds {list(bounds)}")
    if math.dist(start, goal) == 0:
        c.fail("goal", "is the same point as the start")
    if "start_yaw" in raw:
        start_yaw = c.number(raw["start_yaw"], "start_yaw")
    else:
        start_yaw = math.atan2(goal[1] - start[1], goal[0] - start[0])
    goal_tolerance = c.number(raw.get("goal_tolerance", DEFAULT_GOAL_TOLERANCE_M), "goal_tolerance", positive=True)
    time_limit_s = c.number(raw.get("time_limit_s", DEFAULT_TIME_LIMIT_S), "time_limit_s", positive=True)
    if math.dist(start, goal) <= goal_tolerance:
        c.fail("goal_tolerance", f"{goal_tolerance} m: the start is already within it of the goal")

    if not isinstance(raw["obstacles"], list):
        c.fail("obstacles", f"must be a list (may be empty: []), got {_kind(raw['obstacles'])}")
    folder = source.parent
    obstacles = tuple(_obstacle(c, o, f"obstacles[{i}]", folder) for i, o in enumerate(raw["obstacles"]))

    digest = hashlib.sha256(data)
    for i, o in enumerate(obstacles):
        if isinstance(o, UrdfObstacle):
            try:
                digest.update(o.path.read_bytes())
            except OSError as exc:
                c.fail(f"obstacles[{i}].path", f"{o.path} cannot be read: {exc.strerror}")
    return World(
        name=name, description=description, bounds=bounds,  # type: ignore[arg-type]
        start=start, start_yaw=start_yaw, goal=goal, goal_tolerance=goal_tolerance,  # type: ignore[arg-type]
        time_limit_s=time_limit_s, obstacles=obstacles, source=source, content_sha256=digest.hexdigest(),
    )


PAPER_SCENES = ("fig1a", "fig1b", "fig1c", "fig2", "fig5a", "fig5b", "fig5c", "fig67")  # bundled, in the paper's order


def bundled_worlds_dir() -> Path:
    return Path(__file__).resolve().parent.parent / "worlds"


def bundled_worlds() -> dict[str, Path]:
    return {p.stem: p for p in sorted(bundled_worlds_dir().glob("*.yaml"))}


def resolve_world(name_or_path: str) -> Path:
    """A bundled world's name, or a path to any world file."""
    bundled = bundled_worlds()
    if name_or_path in bundled:
        return bundled[name_or_path]
    path = Path(name_or_path)
    try:
        exists = path.exists()
    except OSError:
        exists = False
    if exists or path.suffix in (".yaml", ".yml") or "/" in name_or_path:
        return path
    close = difflib.get_close_matches(name_or_path, list(bundled), n=1)
    hint = f" (did you mean {close[0]!r}?)" if close else ""
    raise WorldError(name_or_path, "", f"no such world file or bundled world{hint}; bundled: {', '.join(bundled)}")
