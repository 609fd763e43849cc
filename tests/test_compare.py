"""Comparison runs: the database, resume after SIGKILL, a pool that survives, video, the report."""

from __future__ import annotations

import os
import re
import signal
import sqlite3
import subprocess
import sys
from html.parser import HTMLParser
from pathlib import Path

import pytest

from conftest import HANG_GUARD_S, REPO, wait_for_rows
from testbed.cli import main
from testbed.episode.runner import run_episode
from testbed.experiments.compare import run_suite
from testbed.experiments.jobs import make_jobs
from testbed.reporting.video import EpisodeVideo, VideoSpec, count_frames
from testbed.results.store import ResultsDB
from testbed.scenario.library import PAPER_SCENES, bundled_worlds
from testbed.scenario.world import load_world

TESTS = Path(__file__).resolve().parent


@pytest.fixture(scope="module")
def comparison(tmp_path_factory):
    """One small PyBullet comparison with video, shared by the report and browser tests."""
    out = tmp_path_factory.mktemp("compare")
    status = main(["compare", "fig1a", "fig2", "--planners", "apf,rrtstar", "--seeds", "2", "--workers", "2",
                   "--video", "failures", "--out", str(out)])
    assert status == 0
    return out


def _rows(out: Path) -> list[tuple]:
    with sqlite3.connect(out / "results.sqlite") as conn:
        return conn.execute("SELECT key, world, planner, seed, outcome, video FROM episodes").fetchall()


def test_rows_are_worlds_x_planners_x_seeds(comparison):
    rows = _rows(comparison)
    assert len(rows) == 2 * 2 * 2
    assert {(w, p, s) for _, w, p, s, _, _ in rows} == {
        (w, p, s) for w in ("fig1a", "fig2") for p in ("apf", "rrtstar") for s in (0, 1)}
    # Classic APF fails on both GNRON scenes: its failures and every seed 0 are filmed.
    filmed = {(w, p, s) for _, w, p, s, outcome, video in rows if video}
    assert filmed == {(w, p, s) for _, w, p, s, outcome, _ in rows if s == 0 or outcome != "goal"}


def test_a_second_run_does_nothing_and_export_writes_every_row(comparison, tmp_path, capsys):
    assert main(["compare", "fig1a", "fig2", "--planners", "apf,rrtstar", "--seeds", "2", "--workers", "2",
                 "--video", "none", "--out", str(comparison)]) == 0
    assert "ran 0 episodes" in capsys.readouterr().out
    csv_path = tmp_path / "all.csv"
    assert main(["export", str(comparison), "--csv", str(csv_path)]) == 0
    lines = csv_path.read_text().splitlines()
    assert len(lines) == 1 + 8 and lines[0].startswith("key,world,planner,robot,seed,model,map,outcome")


def test_video_all_films_the_episodes_the_store_holds_unfilmed(tmp_path, capsys):
    # `make dynabarn` films a world first, but a store made without video must not keep a later run from its videos.
    args = ["compare", "fig1a", "--planners", "rrtstar", "--seeds", "1", "--workers", "1", "--out", str(tmp_path)]
    assert main([*args, "--video", "none"]) == 0
    ((_, _, _, _, outcome, video),) = _rows(tmp_path)
    assert outcome == "goal" and video is None
    capsys.readouterr()
    assert main([*args, "--video", "all"]) == 0
    assert "ran 0 episodes (+1 filmed again)" in capsys.readouterr().out
    ((_, _, _, _, again, video),) = _rows(tmp_path)
    assert again == "goal" and video and count_frames(tmp_path / video) > 10
    assert len(list((tmp_path / "videos").glob("fig1a__*__all_planners.webm"))) == 1


def test_videos_have_their_frame_counts(comparison):
    for _, world, planner, seed, outcome, video in _rows(comparison):
        if video:
            assert count_frames(comparison / video) > 10
    assert len(list((comparison / "videos").glob("fig1a__*__all_planners.webm"))) == 1


def _size(path: Path) -> tuple[int, int]:
    import cv2

    capture = cv2.VideoCapture(str(path))
    try:
        return int(capture.get(cv2.CAP_PROP_FRAME_WIDTH)), int(capture.get(cv2.CAP_PROP_FRAME_HEIGHT))
    finally:
        capture.release()


def test_videos_are_hd_and_the_side_by_side_gives_each_planner_a_640x360_tile(comparison):
    for _, world, planner, seed, outcome, video in _rows(comparison):
        if video:
            assert _size(comparison / video) == (960, 540)
    (both,) = (comparison / "videos").glob("fig1a__*__all_planners.webm")
    assert _size(both) == (1280, 720)  # two planners: two 640x360 tiles in a row, a row kept free below


def test_episode_video_frame_count_is_as_expected(tmp_path):
    spec = VideoSpec(width=160, height=120)
    world = load_world(bundled_worlds()["fig1a"])
    result = run_episode(world, "apf-tangential", observers=[EpisodeVideo(tmp_path / "v.webm", world, spec)])
    # A frame at t = 0 and every 0.25 s of simulated time after it while the episode runs (the last control
    # step before the end is at time_s - 0.05), and one more at the end.
    # The last frame, with the outcome on it, is held for hold_s.
    expected = int((result.time_s - 0.05) / spec.frame_every_s + 1e-9) + 2 + round(spec.hold_s * spec.fps)
    assert result.video_frames == expected
    assert count_frames(tmp_path / "v.webm") == expected


class _Links(HTMLParser):
    def __init__(self) -> None:
        super().__init__()
        self.links: list[str] = []

    def handle_starttag(self, tag, attrs):
        for name, value in attrs:
            if name in ("src", "href") and value:
                self.links.append(value)


def test_report_links_are_relative_and_resolve(comparison):
    parser = _Links()
    parser.feed((comparison / "index.html").read_text())
    assert len(parser.links) > 10
    for link in parser.links:
        assert not re.match(r"^[a-z]+:|^/", link), link  # relative: works from file:// and any server
        assert (comparison / link).is_file(), link


def test_report_in_a_real_headless_browser(comparison, tmp_path):
    from playwright.sync_api import sync_playwright

    chromium = "/usr/bin/chromium"
    assert Path(chromium).is_file(), "Debian's chromium is installed by `make test` (see Makefile)"
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=chromium, args=[
            "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run", "--disable-background-networking",
            "--disable-component-update", "--disable-sync"])
        page = browser.new_page()
        page.set_default_timeout(HANG_GUARD_S * 1000)  # Playwright's 30 s default is a wall-clock bound
        errors: list[str] = []
        page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
        page.on("pageerror", lambda e: errors.append(str(e)))
        page.goto((comparison / "index.html").as_uri())
        page.wait_for_load_state("load")
        images = page.evaluate("Array.from(document.images).map(i => [i.getAttribute('src'), i.complete && i.naturalWidth > 0])")
        page.evaluate("document.querySelector('video').play()")
        page.wait_for_function("document.querySelector('video').readyState >= 2", timeout=HANG_GUARD_S * 1000)
        state = page.evaluate("(() => { const v = document.querySelector('video'); return [v.readyState, v.duration, v.error] })()")
        headings = page.evaluate("Array.from(document.querySelectorAll('h2')).map(h => h.textContent)")
        lead = page.evaluate("document.querySelector('p.answer').textContent")
        page.screenshot(path=str(tmp_path / "report.png"), full_page=True)
        browser.close()
    assert errors == []
    assert images and all(ok for _, ok in images), images
    assert state[0] >= 2 and state[1] > 0 and state[2] is None
    assert headings[:2] == ["The answer", "Summary per planner"]
    assert lead.startswith("On the paper scenes, given the true map, rrtstar reaches the goal most often")
    import cv2

    shot = cv2.imread(str(tmp_path / "report.png"))
    assert shot is not None and shot.shape[0] > 1500  # the whole page, not the first screen


def test_a_planner_that_kills_its_worker_is_an_error_row_and_the_rest_finish(tmp_path, monkeypatch):
    monkeypatch.setenv("TESTBED_PLANNER_MODULES", "crashing_planner")
    monkeypatch.syspath_prepend(str(TESTS))
    worlds = [load_world(bundled_worlds()[w]) for w in ("fig1a", "fig2")]
    jobs = make_jobs(worlds, ["test-kill-worker", "apf"], {}, "husky", [0, 1], "pointmass", tmp_path, "none")
    with ResultsDB(tmp_path / "results.sqlite") as db:
        run_suite(jobs, db, workers=2)
        rows = list(db.rows())
    assert len(rows) == len(jobs) == 8
    crashed = [r for r in rows if r["planner"] == "test-kill-worker"]
    assert all(r["outcome"] == "error" and "worker process died (exit code 3)" in r["message"] for r in crashed)
    assert all(r["outcome"] != "error" for r in rows if r["planner"] == "apf")


def test_an_episode_past_its_wall_time_limit_is_an_error_row(tmp_path, monkeypatch):
    monkeypatch.setenv("TESTBED_PLANNER_MODULES", "crashing_planner")
    monkeypatch.syspath_prepend(str(TESTS))
    worlds = [load_world(bundled_worlds()["fig1a"])]
    jobs = make_jobs(worlds, ["test-hang", "apf"], {}, "husky", [0], "pointmass", tmp_path, "none")
    with ResultsDB(tmp_path / "results.sqlite") as db:
        # The limit counts from the worker's word that it began the episode (not from its start-up): apf's
        # point-mass episode takes 0.1 s, 80 times under it, so only the hanging planner passes it.
        run_suite(jobs, db, workers=1, wall_limit_s=8.0)
        rows = {r["planner"]: r for r in db.rows()}
    assert rows["test-hang"]["outcome"] == "error" and "wall-time limit" in rows["test-hang"]["message"]
    assert rows["apf"]["outcome"] == "stuck"  # the replacement worker ran the next episode


def test_the_wall_time_limit_counts_from_the_episode_not_from_the_workers_start_up(monkeypatch):
    """The worker imports the job's module (4 s here) before it begins; a 3 s limit must not count that."""
    from testbed.experiments.pool import run_jobs

    monkeypatch.syspath_prepend(str(TESTS))
    from slow_import_job import double  # noqa: E402 - this process pays the import too, once

    outcomes = list(run_jobs(double, [1, 2], workers=1, wall_limit_s=3.0))
    assert [(o.ok, o.value) for o in outcomes] == [(True, 2), (True, 4)]


def test_killed_with_sigkill_and_resumed_every_episode_exactly_once(tmp_path):
    out = tmp_path / "run"
    argv = [sys.executable, "-m", "testbed", "compare", "--planners", "apf,apf-improved,apf-tangential",
            "--seeds", "8", "--model", "pointmass", "--workers", "2", "--video", "none", "--out", str(out)]
    expected = len(PAPER_SCENES) * 3 * 8
    proc = subprocess.Popen(argv, cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)
    wait_for_rows(out, proc, 20)
    os.killpg(proc.pid, signal.SIGKILL)  # the parent and its workers, mid-run
    proc.wait()
    with sqlite3.connect(out / "results.sqlite") as conn:
        partial = conn.execute("SELECT COUNT(*) FROM episodes").fetchone()[0]
    assert 20 <= partial < expected, partial
    subprocess.run(argv, cwd=REPO, check=True, capture_output=True, timeout=HANG_GUARD_S)
    with sqlite3.connect(out / "results.sqlite") as conn:
        keys = [k for (k,) in conn.execute("SELECT key FROM episodes")]
        incomplete = conn.execute("SELECT COUNT(*) FROM episodes WHERE outcome IS NULL OR trajectory IS NULL").fetchone()[0]
    expected_keys = {j.key for j in make_jobs([load_world(bundled_worlds()[s]) for s in PAPER_SCENES],
                                              ["apf", "apf-improved", "apf-tangential"], {}, "husky", range(8),
                                              "pointmass", out, "none")}
    assert len(keys) == len(set(keys)) == expected
    assert set(keys) == expected_keys
    assert incomplete == 0


def test_workers_run_numeric_libraries_single_threaded_and_leave_the_parent_as_it_was(monkeypatch):
    import os

    from testbed.experiments.pool import run_jobs

    for name in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        monkeypatch.delenv(name, raising=False)
    monkeypatch.setenv("MKL_NUM_THREADS", "3")  # a user's own setting is kept
    seen = {o.job: o.value for o in run_jobs(os.getenv, ["OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS",
                                                          "MKL_NUM_THREADS"], workers=1)}
    assert seen == {"OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "3"}
    assert "OPENBLAS_NUM_THREADS" not in os.environ and "OMP_NUM_THREADS" not in os.environ


def test_results_load_as_a_dataframe_with_plain_numpy_arrays(comparison):
    import io

    import numpy as np

    from testbed.evaluation.metrics import METRICS
    from testbed.results import load_results

    frame = load_results(comparison)
    assert len(frame) == 8 and {m.name for m in METRICS} <= set(frame.columns)
    assert set(frame["planner"]) == {"apf", "rrtstar"} and frame["success"].dtype == bool
    with sqlite3.connect(comparison / "results.sqlite") as conn:
        stored = dict(conn.execute("SELECT key, trajectory FROM episodes").fetchall())
    for key, trajectory in zip(frame["key"], frame["trajectory"]):
        plain = np.load(io.BytesIO(stored[key]))  # numpy alone reads what the database holds
        assert isinstance(trajectory, np.ndarray) and trajectory.shape[1] == 4 and len(trajectory) > 10
        assert np.array_equal(plain, trajectory)
    row = frame[frame["planner"] == "rrtstar"].iloc[0]
    assert row["global_path"].shape[1] == 2 and isinstance(row["params"], dict)


def test_ompl_benchmark_logs_build_a_planner_arena_database(comparison, tmp_path):
    log = tmp_path / "bench.log"
    assert main(["export", str(comparison), "--ompl-log", str(log)]) == 0
    logs = sorted(tmp_path.glob("bench-*.log"))
    assert [p.name for p in logs] == ["bench-fig1a.log", "bench-fig2.log"]
    tool = Path(sys.executable).parent / "ompl_benchmark_statistics"
    subprocess.run([str(tool), *map(str, logs), "-d", str(tmp_path / "out.db")], check=True, capture_output=True)
    with sqlite3.connect(tmp_path / "out.db") as conn:
        experiments = dict(conn.execute("SELECT id, name FROM experiments").fetchall())
        runs = conn.execute("SELECT e.name, p.name, r.seed, r.solved, r.status, r.time, r.spl FROM runs r "
                            "JOIN experiments e ON r.experimentid = e.id "
                            "JOIN plannerConfigs p ON r.plannerid = p.id").fetchall()
        status = dict(conn.execute("SELECT value, description FROM enums WHERE name = 'status'").fetchall())
        settings = dict(conn.execute("SELECT name, settings FROM plannerConfigs").fetchall())
    with sqlite3.connect(comparison / "results.sqlite") as conn:
        stored = {(w, p, s): (ok, outcome, t, spl) for w, p, s, ok, outcome, t, spl in conn.execute(
            "SELECT world, planner, seed, success, outcome, time_s, spl FROM episodes")}
    assert sorted(experiments.values()) == ["fig1a", "fig2"] and len(runs) == len(stored) == 8
    for world, planner, seed, solved, code, time_s, spl in runs:
        ok, outcome, t, stored_spl = stored[(world, planner, seed)]
        assert solved == ok and abs(time_s - t) < 1e-9 and abs(spl - stored_spl) < 1e-9
        assert status[code] == ("Exact solution" if outcome == "goal" else
                                "Timeout" if outcome == "timeout" else "Abort")
    assert "max_iterations" in settings["rrtstar"] or "range" in settings["rrtstar"]


def test_export_needs_something_to_write(comparison, capsys):
    assert main(["export", str(comparison)]) == 2
    assert "--csv FILE and/or --ompl-log FILE" in capsys.readouterr().err
