"""Obstacle types, each declared once: how a world file spells it, its planar shape, its URDF.

Adding a type is one class here (and its tests): `kind` is its `type:` in the world file,
`parse` reads and validates its fields, `shape()` is its footprint in the ground plane (used
by placement checks, the optimum, the point-mass model, RRT*, plots and video, which draw
a shape's `outline()`), `prism_height_m()` says whether it is a vertical prism over that shape
(the lidar then casts against the shape exactly), `urdf_path()` is what PyBullet loads, `identity_bytes()` adds any
file it depends on to the world's content hash, and `to_data()` writes it back as YAML data.
"""

from __future__ import annotations

import difflib
import math
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any, ClassVar, Union

from planners.geometry import Circle, Rectangle, Shape
from planners.registry import Registry
from testbed.errors import WorldError
from testbed.scenario.checks import Checker, kind_of, short
from testbed.scenario.writer import cached_file

DEFAULT_OBSTACLE_HEIGHT_M = 1.0


def cached_urdf(text: str) -> Path:
    return cached_file("testbed-urdf-cache", "", ".urdf", text)


def primitive_urdf(geometry: str, height_m: float) -> str:
    """A static one-link body whose collision and visual geometry stand on the ground."""
    z = height_m / 2
    return (
        '<?xml version="1.0"?>\n<robot name="obstacle"><link name="body">'
        '<inertial><mass value="0"/><inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/></inertial>'
        f'<visual><origin xyz="0 0 {z!r}"/><geometry>{geometry}</geometry>'
        '<material name="grey"><color rgba="0.55 0.55 0.6 1"/></material></visual>'
        f'<collision><origin xyz="0 0 {z!r}"/><geometry>{geometry}</geometry></collision>'
        "</link></robot>\n"
    )


@dataclass(frozen=True)
class CylinderObstacle:
    kind: ClassVar[str] = "cylinder"
    xy: tuple[float, float]
    radius: float
    height: float = DEFAULT_OBSTACLE_HEIGHT_M

    @property
    def yaw(self) -> float:
        return 0.0

    @classmethod
    def parse(cls, c: Checker, raw: Any, field: str, folder: Path) -> CylinderObstacle:
        c.mapping(raw, field, {"type", "xy", "radius"}, {"height"})
        return cls(
            xy=c.vector(raw["xy"], f"{field}.xy", 2),  # type: ignore[arg-type]
            radius=c.number(raw["radius"], f"{field}.radius", positive=True),
            height=c.number(raw.get("height", DEFAULT_OBSTACLE_HEIGHT_M), f"{field}.height", positive=True),
        )

    def shape(self) -> Shape:
        return Circle(self.xy, self.radius)

    def prism_height_m(self) -> float | None:
        """Height of the vertical prism over `shape()` this obstacle is, or None where it is not one."""
        return self.height

    def urdf_path(self) -> Path:
        return cached_urdf(primitive_urdf(f'<cylinder radius="{self.radius!r}" length="{self.height!r}"/>',
                                          self.height))

    def identity_bytes(self) -> bytes:
        return b""

    def to_data(self) -> dict[str, Any]:
        return {"type": self.kind, "xy": list(self.xy), "radius": self.radius, "height": self.height}


@dataclass(frozen=True)
class BoxObstacle:
    kind: ClassVar[str] = "box"
    xy: tuple[float, float]
    size: tuple[float, float]
    yaw: float = 0.0
    height: float = DEFAULT_OBSTACLE_HEIGHT_M

    @classmethod
    def parse(cls, c: Checker, raw: Any, field: str, folder: Path) -> BoxObstacle:
        c.mapping(raw, field, {"type", "xy", "size"}, {"yaw", "height"})
        return cls(
            xy=c.vector(raw["xy"], f"{field}.xy", 2),  # type: ignore[arg-type]
            size=c.vector(raw["size"], f"{field}.size", 2, positive=True),  # type: ignore[arg-type]
            yaw=c.number(raw.get("yaw", 0.0), f"{field}.yaw"),
            height=c.number(raw.get("height", DEFAULT_OBSTACLE_HEIGHT_M), f"{field}.height", positive=True),
        )

    def shape(self) -> Shape:
        return Rectangle(self.xy, (self.size[0] / 2, self.size[1] / 2), self.yaw)

    def prism_height_m(self) -> float | None:
        return self.height

    def urdf_path(self) -> Path:
        return cached_urdf(primitive_urdf(f'<box size="{self.size[0]!r} {self.size[1]!r} {self.height!r}"/>',
                                          self.height))

    def identity_bytes(self) -> bytes:
        return b""

    def to_data(self) -> dict[str, Any]:
        return {"type": self.kind, "xy": list(self.xy), "size": list(self.size), "yaw": self.yaw,
                "height": self.height}


@lru_cache(maxsize=64)
def urdf_footprint(path: Path) -> tuple[tuple[float, float], tuple[float, float]]:
    """(centre offset, half extents) of a URDF's collision AABB in the plane, at the origin."""
    import numpy as np

    from testbed.sim.bullet import direct_client, quiet_native_output

    client = direct_client()
    try:
        with quiet_native_output():
            try:
                body = client.loadURDF(str(path), useFixedBase=True)
            except Exception:
                body = -1
            if body < 0:
                raise WorldError(path, "", "PyBullet cannot load this URDF file")
            lows, highs = [], []
            for link in range(-1, client.getNumJoints(body)):
                if client.getCollisionShapeData(body, link):
                    lo, hi = client.getAABB(body, link)
                    lows.append(lo)
                    highs.append(hi)
    finally:
        client.disconnect()
    if not lows:
        raise WorldError(path, "", "this URDF has no collision shape")
    lo = np.min(np.array(lows), axis=0)
    hi = np.max(np.array(highs), axis=0)
    centre = (float((lo[0] + hi[0]) / 2), float((lo[1] + hi[1]) / 2))
    half = (float((hi[0] - lo[0]) / 2), float((hi[1] - lo[1]) / 2))
    return centre, half


MAX_MESH_BYTES = 64 * 2**20  # a mesh file larger than this is refused: loading it would stall every episode


def _check_meshes(c: Checker, field: str, urdf: Path, text: bytes, folder: Path) -> None:
    """The URDF is well-formed XML and every mesh it names is a file inside the world's folder, of a sane size."""
    import xml.etree.ElementTree as ElementTree

    try:
        root = ElementTree.fromstring(text)
    except ElementTree.ParseError as exc:
        c.fail(field, f"{urdf} is not well-formed XML ({exc})")
    for mesh in root.iter("mesh"):
        name = mesh.get("filename", "")
        if name.startswith("package://") or not name.strip():
            c.fail(field, f"{urdf}: mesh filename {short(name)} must be a path relative to the URDF")
        try:
            target = (urdf.parent / name).resolve()
            inside, size = target.is_relative_to(folder.resolve()), target.stat().st_size if target.is_file() else -1
        except (OSError, RuntimeError, ValueError) as exc:
            c.fail(field, f"{urdf}: mesh {short(name)} cannot be resolved: {getattr(exc, 'strerror', None) or exc}")
        if not inside:
            c.fail(field, f"{urdf}: mesh {short(name)} resolves outside the world file's folder ({folder})")
        if size < 0:
            c.fail(field, f"{urdf}: mesh {short(name)}: no such file")
        if size > MAX_MESH_BYTES:
            c.fail(field, f"{urdf}: mesh {short(name)} is {size / 2**20:.0f} MiB, over the "
                          f"{MAX_MESH_BYTES // 2**20} MiB a mesh may be")


@dataclass(frozen=True)
class UrdfObstacle:
    """A URDF file of one's own; planned around as the ground-plane box of its collision AABB
    (measured in PyBullet at yaw 0, then turned by its yaw): an over-approximation for non-boxes."""

    kind: ClassVar[str] = "urdf"
    path: Path  # resolved, inside the world file's folder
    xy: tuple[float, float]
    yaw: float = 0.0

    @classmethod
    def parse(cls, c: Checker, raw: Any, field: str, folder: Path) -> UrdfObstacle:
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
            c.fail(f"{field}.path", f"{short(relative)} cannot be resolved: {getattr(exc, 'strerror', None) or exc}")
        if not inside:
            c.fail(f"{field}.path", f"{relative!r} resolves outside the world file's folder ({folder})")
        if not exists:
            c.fail(f"{field}.path", f"no such file: {resolved}")
        if not regular:
            c.fail(f"{field}.path", f"not a regular file: {resolved}")
        try:
            text = resolved.read_bytes()
        except OSError as exc:
            c.fail(f"{field}.path", f"{resolved} cannot be read: {exc.strerror}")
        _check_meshes(c, f"{field}.path", resolved, text, folder)
        return cls(
            path=resolved,
            xy=c.vector(raw["xy"], f"{field}.xy", 2),  # type: ignore[arg-type]
            yaw=c.number(raw.get("yaw", 0.0), f"{field}.yaw"),
        )

    def shape(self) -> Shape:
        (cx, cy), half = urdf_footprint(self.path)
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        centre = (self.xy[0] + c * cx - s * cy, self.xy[1] + s * cx + c * cy)
        return Rectangle(centre, half, self.yaw)

    def prism_height_m(self) -> float | None:
        return None  # its own geometry: only the physics engine knows where a ray meets it

    def urdf_path(self) -> Path:
        return self.path

    def identity_bytes(self) -> bytes:
        return self.path.read_bytes()

    def to_data(self) -> dict[str, Any]:
        return {"type": self.kind, "path": str(self.path), "xy": list(self.xy), "yaw": self.yaw}


Obstacle = Union[CylinderObstacle, BoxObstacle, UrdfObstacle]


def obstacle_types() -> Registry[Any]:
    """The obstacle types by their `type:` name (a fresh registry: no import-time state)."""
    types: Registry[Any] = Registry("obstacle type")
    for cls in (CylinderObstacle, BoxObstacle, UrdfObstacle):
        types.add(cls.kind, cls)
    return types


def parse_obstacle(c: Checker, raw: Any, field: str, folder: Path) -> Obstacle:
    types = obstacle_types()
    if not isinstance(raw, dict):
        c.fail(field, f"must be a mapping with a 'type', got {kind_of(raw)}")
    if "type" not in raw:
        c.fail(f"{field}.type", f"required key is missing (one of: {', '.join(types)})")
    kind = raw["type"]
    if not isinstance(kind, str) or kind not in types:
        close = difflib.get_close_matches(str(kind), list(types), n=1)
        hint = f"; did you mean {close[0]!r}?" if close else ""
        c.fail(f"{field}.type", f"unknown obstacle type {kind!r}{hint} (known: {', '.join(types)})")
    return types.get(kind).parse(c, raw, field, folder)
