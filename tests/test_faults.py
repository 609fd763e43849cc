"""Faults a long sweep meets: a results file that is not ours, two runs into one folder, a stop request."""

from __future__ import annotations

import hashlib
import math
import os
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import pytest

from conftest import HANG_GUARD_S, REPO, wait_for_rows
from testbed.cli import main
from testbed.results.store import LOCK_NAME, ResultsDB, folder_lock

COMPARE = ["compare", "fig5a", "--planners", "apf", "--seeds", "1", "--model", "pointmass", "--video", "none",
           "--workers", "1"]


def _digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _ours(path: Path, version: str | None = None) -> None:
    with ResultsDB(path):
        pass
    if version is not None:
        with sqlite3.connect(path) as conn:
            conn.execute("UPDATE meta SET value = ? WHERE name = 'schema_version'", (version,))
        conn.close()


def _foreign(kind: str, path: Path) -> None:
    if kind == "not sqlite":
        path.write_bytes(b"PK\x03\x04 a zip file, say\n" * 40)
    elif kind == "another schema":
        with sqlite3.connect(path) as conn:
            conn.execute("CREATE TABLE users (name TEXT)")
            conn.execute("INSERT INTO users VALUES ('ada')")
        conn.close()
    elif kind == "newer schema":
        _ours(path, "99")
    elif kind == "truncated copy":
        _ours(path)
        with sqlite3.connect(path) as conn:
            conn.execute("PRAGMA journal_mode=DELETE")
            conn.executemany("INSERT INTO meta VALUES (?, ?)", [(f"k{i}", "x" * 3000) for i in range(40)])
        conn.close()
        data = path.read_bytes()
        path.write_bytes(data[: len(data) // 2])


@pytest.mark.parametrize("kind, words", [
    ("not sqlite", "is not an SQLite database"), ("another schema", "is another program's database (tables: users)"),
    ("newer schema", "results database schema 99, this testbed reads and writes 1"),
    ("truncated copy", "damaged"),
])
def test_a_results_file_that_is_not_ours_is_refused_and_kept(kind, words, tmp_path, capsys):
    out = tmp_path / "out"
    out.mkdir()
    db = out / "results.sqlite"
    _foreign(kind, db)
    before = _digest(db)
    assert main([*COMPARE, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and str(db) in err and words in err and "another --out folder" in err, err
    assert "Traceback" not in err
    assert _digest(db) == before  # byte for byte
    assert main(["export", str(out), "--csv", str(tmp_path / "x.csv")]) == 2
    assert _digest(db) == before and not (tmp_path / "x.csv").exists()


def test_a_folder_where_the_results_file_should_be_is_refused(tmp_path, capsys):
    (tmp_path / "results.sqlite").mkdir()
    assert main([*COMPARE, "--out", str(tmp_path)]) == 2
    assert "results.sqlite: is a folder" in capsys.readouterr().err


def test_a_second_run_into_a_busy_folder_stops_at_once_naming_the_other(tmp_path, capsys):
    with folder_lock(tmp_path):
        assert main([*COMPARE, "--out", str(tmp_path)]) == 2  # at once: the lock is tried, never waited for
    err = capsys.readouterr().err
    assert f"another testbed run is writing there (process {os.getpid()}" in err
    assert not (tmp_path / "results.sqlite").exists()
    assert main([*COMPARE, "--out", str(tmp_path)]) == 0  # released: the next run goes ahead


def test_a_lock_left_by_a_killed_run_does_not_block_the_next(tmp_path, capsys):
    holder = subprocess.Popen([sys.executable, "-c", "import sys, time; from pathlib import Path; "
                               "from testbed.results.store import folder_lock\n"
                               "with folder_lock(Path(sys.argv[1])):\n print('held', flush=True); time.sleep(3600)",  # until killed
                               str(tmp_path)], cwd=REPO, stdout=subprocess.PIPE, text=True)
    assert holder.stdout.readline().strip() == "held"
    assert main([*COMPARE, "--out", str(tmp_path)]) == 2
    holder.kill()
    holder.wait()
    assert (tmp_path / LOCK_NAME).exists()
    assert main([*COMPARE, "--out", str(tmp_path)]) == 0


def _children(pid: int) -> list[int]:
    out = subprocess.run(["ps", "-o", "pid=", "--ppid", str(pid)], capture_output=True, text=True).stdout
    return [int(p) for p in out.split()]


def test_sigterm_stops_the_sweep_with_every_finished_episode_stored_and_the_workers_gone(tmp_path):
    out = tmp_path / "run"
    argv = [sys.executable, "-m", "testbed", "compare", "--planners", "apf,apf-tangential", "--seeds", "6",
            "--model", "pointmass", "--workers", "2", "--video", "none", "--out", str(out)]
    proc = subprocess.Popen(argv, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    done = wait_for_rows(out, proc, 5)
    workers = _children(proc.pid)
    assert proc.poll() is None and done >= 5 and workers
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=HANG_GUARD_S)  # seconds on a quiet machine; what is stored is the check
    assert proc.returncode == 130
    assert err.strip().splitlines()[-1] == (f"testbed: stopped; every finished episode is stored in "
                                            f"{out / 'results.sqlite'}: run the same command again to resume")
    assert "Traceback" not in err
    gone_by = time.monotonic() + HANG_GUARD_S  # killed workers take a moment to be torn down: wait until they are
    while time.monotonic() < gone_by and any(os.path.exists(f"/proc/{p}/cmdline") and
                                            Path(f"/proc/{p}/cmdline").read_bytes() for p in workers):
        time.sleep(0.1)
    assert not [p for p in workers if os.path.exists(f"/proc/{p}/cmdline") and Path(f"/proc/{p}/cmdline").read_bytes()]
    with sqlite3.connect(out / "results.sqlite") as conn:
        stored = conn.execute("SELECT COUNT(*) FROM episodes").fetchone()[0]
        assert conn.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
    assert 5 <= stored < 8 * 2 * 6
    finished = subprocess.run(argv, cwd=REPO, capture_output=True, text=True, timeout=HANG_GUARD_S)
    assert finished.returncode == 0 and f"{stored} already in" in finished.stderr


@pytest.mark.parametrize("planner, words", [
    ("test-nan", "the planner returned a non-finite command at t=0.25 s (linear nan"),
    ("test-inf", "the planner returned a non-finite command at t=0.25 s (linear inf"),
    ("test-raise", "ZeroDivisionError: the plugin divided by zero"),
])
def test_a_planner_that_misbehaves_is_an_error_and_nothing_non_finite_reaches_the_engine(planner, words, monkeypatch):
    from testbed.episode.runner import run_episode
    from testbed.scenario.library import bundled_worlds
    from testbed.scenario.world import load_world
    from testbed.sim.simulation import Simulation

    monkeypatch.setenv("TESTBED_PLANNER_MODULES", "crashing_planner")
    monkeypatch.syspath_prepend(str(Path(__file__).parent))
    sent: list[tuple[float, float]] = []
    drive = Simulation.drive
    monkeypatch.setattr(Simulation, "drive", lambda self, v, w: (sent.append((v, w)), drive(self, v, w))[1])
    result = run_episode(load_world(bundled_worlds()["fig5a"]), planner)
    assert result.outcome == "error" and words in result.message, result.message
    assert len(sent) == (5 if planner != "test-raise" else 0)
    assert all(math.isfinite(x) for command in sent for x in command)


def test_the_simulation_refuses_a_non_finite_drive_command():
    from testbed.scenario.library import bundled_worlds
    from testbed.scenario.robots import get_robot
    from testbed.scenario.world import load_world
    from testbed.sim.simulation import Simulation

    with Simulation(load_world(bundled_worlds()["fig5a"]), get_robot("husky")) as sim:
        with pytest.raises(ValueError, match="non-finite drive command"):
            sim.drive(float("nan"), 0.0)


def test_a_disk_that_fills_up_gives_a_clear_error_and_an_intact_database(tmp_path):
    import resource

    out = tmp_path / "run"
    argv = [sys.executable, "-m", "testbed", "compare", "--planners", "apf-tangential", "--seeds", "6",
            "--model", "pointmass", "--workers", "2", "--video", "none", "--out", str(out)]

    def small_disk() -> None:  # files of this process and its workers stop growing at 80 KiB
        resource.setrlimit(resource.RLIMIT_FSIZE, (80 * 1024, 80 * 1024))

    full = subprocess.run(argv, cwd=REPO, capture_output=True, text=True, timeout=HANG_GUARD_S, preexec_fn=small_disk)
    assert full.returncode == 2, full.stderr
    last = full.stderr.strip().splitlines()[-1]
    assert last.startswith(f"testbed: error: {out / 'results.sqlite'}: cannot store another episode")
    assert "are intact: free some space and run the same command again to resume" in last
    assert "Traceback" not in full.stderr
    with sqlite3.connect(out / "results.sqlite") as conn:
        assert conn.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
        stored = conn.execute("SELECT COUNT(*) FROM episodes WHERE trajectory IS NOT NULL").fetchone()[0]
    assert 1 <= stored < 48
    again = subprocess.run(argv, cwd=REPO, capture_output=True, text=True, timeout=HANG_GUARD_S)
    assert again.returncode == 0 and f"{stored} already in" in again.stderr
