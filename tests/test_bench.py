"""`testbed bench --json`: the figures a user reads, consistent with each other (no timing asserted)."""

from __future__ import annotations

import json
import subprocess
import sys

from conftest import REPO
from testbed.cli import bench_lines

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


def test_repeated_benches_give_medians_within_their_ranges():
    proc = subprocess.run([sys.executable, "-m", "testbed", "bench", "fig5a", "--planner", "apf-tangential", "--json",
                           "--repeats", "2"], capture_output=True, text=True, cwd=REPO, check=True)
    figures = json.loads(proc.stdout)
    assert figures["repeats"] == 2 and KEYS <= set(figures) and figures["outcome"] == "goal"
    for key in ("overhead_ratio", "mean_estimate_ms"):
        low, high = figures[f"{key}_range"]
        assert low <= figures[key] <= high
    text = "\n".join(bench_lines(figures))
    assert "over bare physics; the median of 2 runs, " in text and "per control step (medians): " in text


def test_the_printed_figures_by_hand():
    figures = dict.fromkeys(KEYS | {"loop_physics_s", "other_per_step_ms", "apf_step_ms_100_obstacles_safety_on",
                                    "render_ms_per_frame_1280x720", "render_ms_per_frame_camera"}, 0.5)
    figures.update(world="w", planner="p", robot="r", seed=0, outcome="goal", simulated_s=10.0, control_steps=200,
                   overhead_ratio=1.9, repeats=3, overhead_ratio_range=[1.8, 2.25], mean_estimate_ms=0.9,
                   mean_estimate_ms_range=[0.85, 1.05])
    lines = bench_lines(figures)
    assert lines[2] == "  overhead ratio 1.90 (episode less its one-off costs, over bare physics; the median of 3 runs, " \
                       "1.80-2.25)"
    assert lines[4].startswith("  per control step (medians): scan 0.500 ms, estimate 0.900 ms (0.850-1.050), ")
    assert "physics 2.500 ms" in lines[4]  # 0.5 s over 200 steps
    del figures["overhead_ratio_range"], figures["mean_estimate_ms_range"]
    figures["repeats"] = 1
    one = bench_lines(figures)
    assert one[2].endswith("over bare physics)") and one[4].startswith("  per control step: ")


def test_repeats_out_of_range_are_refused():
    proc = subprocess.run([sys.executable, "-m", "testbed", "bench", "fig5a", "--repeats", "0"], capture_output=True,
                          text=True, cwd=REPO)
    assert proc.returncode == 2 and "--repeats takes 1 to 50 runs, got 0" in proc.stderr
    assert "Traceback" not in proc.stderr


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
