"""Planner parameters from the command line: `NAME=VALUE` text into a frozen Params dataclass."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import fields
from typing import Any


class ParamError(ValueError):
    pass


def parse_params(params_type: type, assignments: Sequence[str], planner: str, owner: str = "planner") -> Any:
    """`['k=100', 'n=2']` to a Params instance; unknown names list the known ones.

    `owner` says what the parameters belong to in messages ("planner", "generator").
    """
    known = {f.name: f for f in fields(params_type)}
    values: dict[str, Any] = {}
    for text in assignments:
        if "=" not in text:
            raise ParamError(f"--param {text!r}: expected NAME=VALUE")
        name, raw = (s.strip() for s in text.split("=", 1))
        if name not in known:
            raise ParamError(f"--param {name!r}: unknown parameter for {owner} {planner!r}; "
                             f"known: {', '.join(sorted(known))}")
        values[name] = _convert(raw, known[name].type, name)
    try:
        return params_type(**values)
    except ValueError as exc:
        raise ParamError(f"--param: {exc}") from None


def _convert(raw: str, annotation: Any, name: str) -> Any:
    kind = annotation if isinstance(annotation, str) else getattr(annotation, "__name__", str(annotation))
    try:
        if kind == "bool":
            if raw.lower() in ("1", "true", "yes", "on"):
                return True
            if raw.lower() in ("0", "false", "no", "off"):
                return False
            raise ValueError
        if kind == "int":
            return int(raw)
        if kind == "float":
            value = float(raw)
            if not math.isfinite(value):
                raise ValueError
            return value
        if kind == "str":
            return raw
    except ValueError:
        raise ParamError(f"--param {name}={raw!r}: expected a finite {kind}") from None
    raise ParamError(f"--param {name}: cannot be set from the command line")


def params_dict(params: Any) -> dict[str, Any]:
    return {f.name: getattr(params, f.name) for f in fields(params)}
