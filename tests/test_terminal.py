"""What `compare` prints: a progress bar that starts at once, and the summary table it ends with."""

from __future__ import annotations

import io

from testbed.experiments.compare import Progress
from testbed.reporting.report import summary_table


class Tty(io.StringIO):
    def isatty(self) -> bool:
        return True


class Job:
    world_name, planner, seed = "w", "p", 0


def test_the_bar_draws_zero_of_n_before_the_first_episode_and_then_a_rate():
    stream = Tty()
    progress = Progress(3, stream)
    assert stream.getvalue().startswith("\r[") and "0/3 episodes" in stream.getvalue()
    progress.started -= 2.0  # two seconds in
    progress.update(Job(), {"outcome": "goal"})
    last = stream.getvalue().split("\r")[-1]
    assert "1/3 episodes" in last and "0.50/s" in last and "ETA 0m04s" in last


def test_a_log_gets_one_line_per_episode_with_the_rate():
    stream = io.StringIO()
    progress = Progress(2, stream)
    assert stream.getvalue() == ""
    progress.started -= 4.0
    progress.update(Job(), {"outcome": "stuck", "wall_time_s": 3.0})
    assert stream.getvalue() == "[1/2] w p seed 0: stuck (3.0 s wall; 0.25 episodes/s, ETA 0m04s)\n"


def _row(planner, outcome, spl, ratio, score=None, p95_ms=2.0, late=0):
    return {"planner": planner, "map": "none", "outcome": outcome, "success": outcome == "goal", "spl": spl,
            "length_ratio": ratio, "barn_score": score, "barn_score_2022": None if score is None else min(score, 0.25),
            "p95_step_ms": p95_ms, "deadline_misses": late, "steps": 100}


def test_the_summary_table_counts_and_averages_per_planner():
    rows = [_row("a", "goal", 0.9, 1.1, 0.4, 60.0, 3), _row("a", "goal", 0.7, 1.3, 0.2, 40.0),
            _row("a", "collision", 0.0, None, 0.0, 10.0, 1), _row("b", "stuck", 0.0, None, 0.0)]
    lines = summary_table(rows, ["b", "a", "missing"]).splitlines()
    assert lines[0].split() == ["planner", "map", "success", "95%", "interval", "collision", "stuck", "mean", "SPL",
                                "median", "length", "ratio", "BARN", "score", "2022", "rule", "(4x)", "BARN", "score",
                                "(2x)", "p95", "step", "ms", "late", "steps"]
    assert set(lines[1]) <= {"-", " "}
    # a: 2/3, Wilson 95% interval of 2 in 3 is 20.8%-93.9%; mean SPL (0.9+0.7+0)/3; median ratio of 1.1, 1.3;
    # BARN scores (0.4+0.2+0)/3 under the current rule, (0.25+0.2+0)/3 under the 2022 rule (0.4 capped at 0.25).
    # The planning cost: the median episode's p95 step (10, 40, 60 ms: 40) and the late steps of all steps.
    assert lines[3].split() == ["a", "none", "2/3", "(67%)", "21-94%", "1", "0", "0.533", "1.200", "0.1500", "0.2000",
                                "40.0", "4/300"]
    assert lines[2].split() == ["b", "none", "0/1", "(0%)", "0-79%", "0", "1", "0.000", "-", "0.0000", "0.0000",
                                "2.0", "0/100"]
    assert len(lines) == 4
