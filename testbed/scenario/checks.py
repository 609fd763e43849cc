"""Field checks for data files: every problem names the file, the field path and what is wrong."""

from __future__ import annotations

import difflib
import math
from pathlib import Path
from typing import Any, NoReturn

from testbed.errors import WorldError

MAX_MAGNITUDE = 1e6  # metres or radians; anything larger is a typo, and overflows the geometry


# --- field checks -----------------------------------------------------------------------


class Checker:
    def __init__(self, source: Path) -> None:
        self.source = source

    def fail(self, field: str, problem: str) -> NoReturn:
        raise WorldError(self.source, field, problem)

    def mapping(self, value: Any, field: str, required: set[str], optional: set[str]) -> dict:
        what = field or "the file"
        if not isinstance(value, dict):
            self.fail(field, f"{what} must be a mapping of keys to values, got {kind_of(value)}")
        known = required | optional
        for key in value:
            if not isinstance(key, str):
                self.fail(field, f"key {key!r} must be a string")
            if key not in known:
                close = difflib.get_close_matches(key, sorted(known), n=1)
                hint = f"; did you mean {close[0]!r}?" if close else ""
                self.fail(join_field(field, key), f"unknown key{hint} (known: {', '.join(sorted(known))})")
        for key in sorted(required):
            if key not in value:
                self.fail(join_field(field, key), "required key is missing")
        return value

    def number(self, value: Any, field: str, *, positive: bool = False, non_negative: bool = False) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            self.fail(field, f"must be a number, got {kind_of(value)}")
        try:
            number = float(value)
        except OverflowError:
            number = math.inf
        if not math.isfinite(number):
            self.fail(field, f"must be a finite number, got {short(value)}")
        if abs(number) > MAX_MAGNITUDE:
            self.fail(field, f"must be at most {MAX_MAGNITUDE:g} in magnitude, got {short(value)}")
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
            self.fail(field, f"must be text, got {kind_of(value)}")
        return value


def short(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 40 else text[:37] + "..."


def join_field(field: str, key: str) -> str:
    return f"{field}.{key}" if field else key


def kind_of(value: Any) -> str:
    if value is None:
        return "nothing (null)"
    return {bool: "true/false", int: "a number", float: "a number", str: "text",
            list: "a list", dict: "a mapping"}.get(type(value), type(value).__name__)


def _describe(value: Any) -> str:
    if isinstance(value, list):
        return f"a list of {len(value)}"
    return kind_of(value)


def read_source(source: Path, what: str, a_what: str) -> bytes:
    """A data file's bytes, or a WorldError saying why not ("no such world file", "is a folder, not a ...")."""
    try:
        special = source.exists() and not source.is_dir() and not source.is_file()
    except OSError as exc:
        raise WorldError(source, "", f"cannot be read: {exc.strerror}") from None
    if special:
        raise WorldError(source, "", "is not a regular file")
    try:
        return source.read_bytes()
    except FileNotFoundError:
        raise WorldError(source, "", f"no such {what}") from None
    except IsADirectoryError:
        raise WorldError(source, "", f"is a folder, not {a_what}") from None
    except OSError as exc:
        raise WorldError(source, "", f"cannot be read: {exc.strerror}") from None
