from __future__ import annotations

from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent

# A hang guard, never a measure: a test waits for an event or a count, and gives up only after this long, which no
# test needs on a quiet machine by a factor of ten or more (the suite once took 25 minutes with a 2-worker sweep
# beside it). Pass or fail never depends on how loaded the machine is.
HANG_GUARD_S = 1800


@pytest.fixture
def write_world(tmp_path: Path):
    """Write a world file from text and return its path."""

    def write(text: str, name: str = "world.yaml") -> Path:
        path = tmp_path / name
        path.write_text(text)
        return path

    return write


def wait_for_rows(out, proc, count: int, timeout_s: float = HANG_GUARD_S) -> int:
    """Poll OUT/results.sqlite while `proc` runs, until it holds `count` episodes; the count last read.

    The count decides, not the time: however slowly a loaded machine stores them, this returns once there are
    `count` (or the process has ended, or the hang guard has passed)."""
    import sqlite3
    import time

    deadline = time.monotonic() + timeout_s
    done = 0
    while time.monotonic() < deadline and proc.poll() is None and done < count:
        time.sleep(0.2)
        try:
            with sqlite3.connect(out / "results.sqlite", timeout=1) as conn:
                done = conn.execute("SELECT COUNT(*) FROM episodes").fetchone()[0]
        except sqlite3.Error:
            continue
    return done
