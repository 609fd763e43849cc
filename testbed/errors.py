"""Errors a user can act on: each names the file, the field and what is wrong."""

from __future__ import annotations

from pathlib import Path


class TestbedError(Exception):
    """An input problem reported to the user as one line, exit status 2, no traceback."""

    exit_status = 2


class WorldError(TestbedError):
    def __init__(self, source: Path | str, field: str, problem: str) -> None:
        self.source = str(source)
        self.field = field if field.isprintable() else repr(field)[1:-1]  # a key with a newline stays one line
        self.problem = " ".join(str(problem).split())  # one line, whatever a library's message held
        where = f"{self.source}: {self.field}" if field else self.source
        super().__init__(f"{where}: {self.problem}")


class UsageError(TestbedError):
    """A command-line argument that cannot be used (unknown planner, bad --param...)."""
