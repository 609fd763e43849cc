"""Every planner the testbed knows: the built-in ones, plugins, and the environment override.

Plugins are found in two ways, both giving modules (or callables) whose `entries()` returns
`PlannerEntry` objects:
- the `testbed.planners` entry-point group of any installed distribution
  (`[project.entry-points."testbed.planners"]  mine = "my_pkg.planners"`);
- the environment variable TESTBED_PLANNER_MODULES (comma-separated module names), read
  last, so it overrides a plugin of the same name (worker processes inherit it).
A built-in planner's name cannot be taken by a plugin.
"""

from __future__ import annotations

import dataclasses
import importlib
import os
import re
from collections.abc import Callable, Iterable
from importlib.metadata import entry_points
from typing import Any

from planners import apf, dwa, guided, rrtstar, shortest
from planners.base import PlannerEntry
from planners.registry import Registry

PLUGIN_ENV = "TESTBED_PLANNER_MODULES"
ENTRY_POINT_GROUP = "testbed.planners"
NAME_PATTERN = re.compile(r"[a-z0-9][a-z0-9_-]{0,39}")


class PluginError(ValueError):
    """A plugin that cannot be used: the message names the plugin and the problem."""


def builtin_entries() -> list[PlannerEntry]:
    return [*apf.entries(), *guided.entries(), *rrtstar.entries(), *shortest.entries(), *dwa.entries()]


def _entries_of(source: str, target: Any) -> Iterable[Any]:
    provider: Callable[[], Iterable[Any]] | None = getattr(target, "entries", None)
    if provider is None and callable(target):
        provider = target
    if provider is None:
        raise PluginError(f"planner plugin {source}: has no entries() function")
    try:
        return list(provider())
    except Exception as exc:  # noqa: BLE001 - a broken plugin is named, not a traceback
        raise PluginError(f"planner plugin {source}: entries() raised {type(exc).__name__}: {exc}") from None


def _check(source: str, entry: Any) -> PlannerEntry:
    if not isinstance(entry, PlannerEntry):
        raise PluginError(f"planner plugin {source}: entries() gave {type(entry).__name__}, not a PlannerEntry")
    if not isinstance(entry.name, str) or not NAME_PATTERN.fullmatch(entry.name):
        raise PluginError(f"planner plugin {source}: name {entry.name!r} must be 1-40 of a-z, 0-9, '-', '_' "
                          "(starting with a letter or digit)")
    if not dataclasses.is_dataclass(entry.params_type):
        raise PluginError(f"planner plugin {source}: planner {entry.name!r} params_type must be a dataclass")
    if not callable(entry.build):
        raise PluginError(f"planner plugin {source}: planner {entry.name!r} build is not callable")
    return entry


def _plugins() -> list[tuple[str, Any]]:
    found: list[tuple[str, Any]] = []
    for ep in entry_points(group=ENTRY_POINT_GROUP):
        try:
            found.append((f"{ep.name} ({ep.value}, entry point)", ep.load()))
        except Exception as exc:  # noqa: BLE001
            raise PluginError(f"planner plugin {ep.name} ({ep.value}): cannot be loaded: "
                              f"{type(exc).__name__}: {exc}") from None
    for name in filter(None, (m.strip() for m in os.environ.get(PLUGIN_ENV, "").split(","))):
        try:
            found.append((f"{name} (from {PLUGIN_ENV})", importlib.import_module(name)))
        except Exception as exc:  # noqa: BLE001
            raise PluginError(f"planner plugin {name} (from {PLUGIN_ENV}): cannot be imported: "
                              f"{type(exc).__name__}: {exc}") from None
    return found


def planner_registry() -> Registry[PlannerEntry]:
    """Built fresh on each call (no import-time state); raises PluginError for a broken plugin."""
    registry: Registry[PlannerEntry] = Registry("planner")
    for entry in builtin_entries():
        registry.add(entry.name, entry)
    builtin = set(registry.names())
    plugins: dict[str, PlannerEntry] = {}
    for source, target in _plugins():
        for entry in _entries_of(source, target):
            entry = _check(source, entry)
            if entry.name in builtin:
                raise PluginError(f"planner plugin {source}: name {entry.name!r} is a built-in planner's")
            plugins[entry.name] = entry  # later sources (the environment) override earlier ones
    for name, entry in plugins.items():
        registry.add(name, entry)
    return registry


def describe(entry: PlannerEntry) -> dict[str, Any]:
    """Name, one line, and the parameters with their defaults: what `testbed planners` prints."""
    defaults = {}
    for f in dataclasses.fields(entry.params_type):
        if f.default is not dataclasses.MISSING:
            defaults[f.name] = f.default
        elif f.default_factory is not dataclasses.MISSING:
            defaults[f.name] = f.default_factory()
    return {"name": entry.name, "description": entry.description, "uses_map": entry.uses_map,
            "map_modes": list(entry.modes()), "params": defaults}


