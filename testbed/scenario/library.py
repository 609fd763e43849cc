"""The bundled worlds (package data, read through importlib.resources), BARN's and DynaBARN's, and named suites."""

from __future__ import annotations

import difflib
from collections.abc import Callable
from dataclasses import dataclass
from importlib.resources import files
from pathlib import Path

from planners.registry import Registry
from testbed.errors import UsageError, WorldError
from testbed.scenario import barn, dynabarn

PAPER_SCENES = ("fig1a", "fig1b", "fig1c", "fig2", "fig5a", "fig5b", "fig5c", "fig67")  # in the paper's order


def bundled_worlds_dir() -> Path:
    """The folder of the bundled world files: `worlds/` in a checkout, `testbed/worlds/` when installed."""
    return Path(str(files("testbed.worlds")))


def bundled_worlds() -> dict[str, Path]:
    return {p.stem: p for p in sorted(bundled_worlds_dir().glob("*.yaml"))}


def resolve_world(name_or_path: str) -> Path:
    """A bundled world's name, `barn:N` (BARN world N), `dynabarn:N` (DynaBARN world N), or a path to any world
    file."""
    if name_or_path.startswith("barn:"):
        return barn.world_file(barn.parse_index(name_or_path))
    if name_or_path.startswith("dynabarn:"):
        return dynabarn.world_file(dynabarn.parse_index(name_or_path))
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


@dataclass(frozen=True)
class Suite:
    name: str
    description: str
    worlds: Callable[[], list[str]]  # world references, as `resolve_world` takes them


def suite_registry() -> Registry[Suite]:
    suites: Registry[Suite] = Registry("suite")
    suites.add("paper", Suite("paper", "the paper's eight scenes (the default)", lambda: list(PAPER_SCENES)))
    suites.add("barn-test", Suite("barn-test", "BARN's test split: the challenge's 50 worlds 0, 6, ..., 294",
                                  lambda: [f"barn:{i}" for i in barn.TEST_SPLIT]))
    suites.add("barn-tune", Suite("barn-tune", "the 100 BARN worlds whose index leaves 1 or 2 divided by 6: "
                                               "the only BARN worlds to tune on",
                                  lambda: [f"barn:{i}" for i in barn.TUNE_SPLIT]))
    suites.add("barn", Suite("barn", "all 300 BARN worlds", lambda: [f"barn:{i}" for i in range(barn.WORLD_COUNT)]))
    suites.add("dynabarn", Suite("dynabarn", "DynaBARN's 60 worlds of moving cylinders (BARN's 300-359)",
                                 lambda: [f"dynabarn:{i}" for i in range(dynabarn.WORLD_COUNT)]))
    for level in dynabarn.CLASSES:
        lo, hi = dynabarn.class_range(level)
        suites.add(f"dynabarn-{level}", Suite(f"dynabarn-{level}", f"DynaBARN's {level} worlds, {lo}-{hi - 1}",
                                              _dynabarn_worlds(lo, hi)))
    return suites


def _dynabarn_worlds(lo: int, hi: int) -> Callable[[], list[str]]:
    return lambda: [f"dynabarn:{i}" for i in range(lo, hi)]


def suite_worlds(name: str) -> list[str]:
    """The world references of a named suite; an unknown name lists the known ones."""
    try:
        return suite_registry().get(name).worlds()
    except KeyError as exc:
        raise UsageError(str(exc.args[0])) from None
