"""The bundled worlds (package data, read through importlib.resources) and named suites."""

from __future__ import annotations

import difflib
from importlib.resources import files
from pathlib import Path

from testbed.errors import WorldError

PAPER_SCENES = ("fig1a", "fig1b", "fig1c", "fig2", "fig5a", "fig5b", "fig5c", "fig67")  # in the paper's order


def bundled_worlds_dir() -> Path:
    """The folder of the bundled world files: `worlds/` in a checkout, `testbed/worlds/` when installed."""
    return Path(str(files("testbed.worlds")))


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
