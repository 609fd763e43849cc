"""World data back to a world file: deterministic text (the same data, byte for byte the same file)."""

from __future__ import annotations

import hashlib
import math
import os
import tempfile
from pathlib import Path
from typing import Any

import yaml

TOP_KEYS = ("name", "description", "bounds", "start", "start_yaw", "goal", "goal_tolerance", "time_limit_s",
            "benchmark", "obstacles")


def _scalar(value: Any) -> str:
    if isinstance(value, bool) or value is None:
        return yaml.safe_dump(value, default_flow_style=True).strip().removesuffix("...").strip()
    if isinstance(value, float):
        if not math.isfinite(value):
            raise ValueError(f"world data must be finite, got {value!r}")
        text = repr(round(value, 6))
        return text.removesuffix(".0") if text.endswith(".0") else text
    if isinstance(value, int):
        return str(value)
    if isinstance(value, str):
        return yaml.safe_dump(value, default_style=None, width=10_000).strip().removesuffix("...").strip()
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_scalar(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{k}: {_scalar(v)}" for k, v in value.items()) + "}"
    raise TypeError(f"cannot write {type(value).__name__} into a world file")


def dump_world(data: dict[str, Any], header: str = "") -> str:
    """YAML text of a world: top-level keys in the documented order, one obstacle per line.

    `header` lines become comments at the top (where the file came from, its licence).
    Floats are written rounded to 6 decimals (micrometres), so the file reads back as written.
    """
    unknown = set(data) - set(TOP_KEYS)
    if unknown:
        raise ValueError(f"unknown world keys: {sorted(unknown)}")
    lines = [f"# {line}".rstrip() for line in header.splitlines()]
    for key in TOP_KEYS:
        if key not in data:
            continue
        if key == "obstacles":
            obstacles = data[key]
            if not obstacles:
                lines.append("obstacles: []")
                continue
            lines.append("obstacles:")
            lines.extend(f"  - {_scalar(o)}" for o in obstacles)
        else:
            lines.append(f"{key}: {_scalar(data[key])}")
    return "\n".join(lines) + "\n"


def write_atomically(path: Path, text: str) -> Path:
    """The whole file or nothing, even with another process writing the same path."""
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w") as f:
            f.write(text)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def cached_file(folder: str, stem: str, suffix: str, text: str) -> Path:
    """`text` written once into a content-addressed cache folder in the temp directory; safe under parallel workers."""
    digest = hashlib.sha256(text.encode()).hexdigest()[:20]
    directory = Path(tempfile.gettempdir()) / folder
    directory.mkdir(parents=True, exist_ok=True)
    path = directory / f"{stem}{digest}{suffix}"
    if not path.exists():
        write_atomically(path, text)
    return path
