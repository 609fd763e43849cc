"""`testbed bench --json`: the figures a user reads, consistent with each other (no timing asserted)."""

from __future__ import annotations

import json
import subprocess
import sys

from conftest import REPO

KEYS = {"episode_wall_s", "bare_physics_wall_s", "overhead_ratio", "planning_s", "optimal_length_s", "setup_s",
        "evaluation_s", "apf_step_ms_100_obstacles",
        "mean_scan_ms", "mean_estimate_ms", "mean_planner_ms", "mean_metrics_ms", "render_ms_per_frame",
        "render_ms_per_frame_episode"}


def test_bench_json_breaks_an_episode_down():
    proc = subprocess.run([sys.executable, "-m", "testbed", "bench", "fig5a", "--planner", "apf-tangential", "--json"],
                          capture_output=True, text=True, cwd=REPO, check=True)
    figures = json.loads(proc.stdout)
    assert KEYS <= set(figures)
    assert all(isinstance(figures[k], float) and figures[k] >= 0 for k in KEYS)
    assert figures["outcome"] == "goal" and figures["control_steps"] > 100
    parts_s = (figures["mean_scan_ms"] + figures["mean_estimate_ms"] + figures["mean_metrics_ms"]
               + figures["mean_planner_ms"]) * figures["control_steps"] / 1e3
    assert parts_s + figures["loop_physics_s"] + figures["setup_s"] <= figures["episode_wall_s"]
    one_off_s = figures["setup_s"] + figures["planning_s"] + figures["evaluation_s"]
    assert parts_s + figures["loop_physics_s"] + one_off_s <= figures["episode_wall_s"]
    expected = (figures["episode_wall_s"] - one_off_s) / figures["bare_physics_wall_s"]
    assert abs(figures["overhead_ratio"] - expected) < 1e-9


def test_a_soak_reports_flat_memory_over_episodes_in_one_process():
    proc = subprocess.run([sys.executable, "-m", "testbed", "bench", "fig5a", "--planner", "apf-tangential",
                           "--soak", "16", "--json"], capture_output=True, text=True, cwd=REPO, check=True)
    soak = json.loads(proc.stdout)
    assert soak["episodes"] == 16 and soak["outcomes"] == {"goal": 16}
    assert 50 < soak["rss_mb_start"] < 2000
    # Every episode builds and drops a physics client, an estimate and a planner: nothing may pile up.
    assert soak["growth_pct"] <= 10, soak


def test_a_soak_too_short_to_settle_is_refused():
    proc = subprocess.run([sys.executable, "-m", "testbed", "bench", "fig5a", "--soak", "5"], capture_output=True,
                          text=True, cwd=REPO)
    assert proc.returncode == 2 and "--soak needs more than 10 episodes" in proc.stderr
