from __future__ import annotations

from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent


@pytest.fixture
def write_world(tmp_path: Path):
    """Write a world file from text and return its path."""

    def write(text: str, name: str = "world.yaml") -> Path:
        path = tmp_path / name
        path.write_text(text)
        return path

    return write


def wait_for_rows(out, proc, count: int, timeout_s: float = 120.0) -> int:
    """Poll OUT/results.sqlite while `proc` runs, until it holds `count` episodes; the count last read."""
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
