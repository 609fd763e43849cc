"""A comparison's results for the field's tools: a pandas DataFrame, and OMPL's benchmark log format.

`load_results(DIR)` reads `DIR/results.sqlite` (what `testbed compare --out DIR` wrote) into one
row per episode with every metric; `params` and `planner_stats` are dicts, `trajectory` (T, 4:
time_s, x, y, yaw) and `global_path` (K, 2) plain numpy arrays.

`write_ompl_logs` writes what `ompl_benchmark_statistics` reads (and Planner Arena then opens):
one log file per world, as that tool reads one experiment per file. In each, every planner is one
planner configuration (its parameters as its settings) and every episode one run, with OMPL's
`time` (the simulated time of the episode), `solved` and `status`, `solution length` and
`solution clearance`, and every metric of the testbed as a run property of its own name.
"""

from __future__ import annotations

import math
import platform
import re
from collections import defaultdict
from collections.abc import Sequence
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

from testbed.errors import UsageError
from testbed.evaluation.metrics import METRICS, sql_type
from testbed.evaluation.result import OUTCOMES
from testbed.results.store import ResultsDB, stored_columns

# OMPL's ompl::base::PlannerStatus, as its benchmark logs enumerate it.
OMPL_STATUS = ("Unknown status", "Invalid start", "Invalid goal", "Unrecognized goal type", "Timeout",
               "Approximate solution", "Exact solution", "Crash", "Abort", "Infeasible")
# An episode's outcome as an OMPL status: reached (exact), out of time, crashed (an error); a collision,
# a robot that stopped moving or left the world ended the run before its time: aborted.
STATUS_OF_OUTCOME = {"goal": "Exact solution", "timeout": "Timeout", "error": "Crash", "collision": "Abort",
                     "stuck": "Abort", "out_of_bounds": "Abort"}


def _database(folder: Path) -> Path:
    path = Path(folder) / "results.sqlite"
    if not path.is_file():
        raise UsageError(f"{path}: no results database there (run `testbed compare --out {folder}` first)")
    return path


def _rows(folder: Path) -> list[dict[str, Any]]:
    with ResultsDB(_database(folder), read_only=True) as db:
        return list(db.rows())


def load_results(folder: str | Path) -> Any:
    """One row per episode of `folder`'s results database, as a pandas DataFrame (see the module docstring)."""
    import pandas as pd

    rows = _rows(Path(folder))
    frame = pd.DataFrame(rows)
    if not rows:
        frame = pd.DataFrame(columns=stored_columns())
    return frame


def _number(value: Any) -> str:
    if value is None:
        return "nan"
    if isinstance(value, bool):
        return str(int(value))
    if isinstance(value, float) and not math.isfinite(value):
        return "nan"
    return repr(float(value)) if isinstance(value, float) else str(value)


def _setting_type(value: Any) -> str:
    if isinstance(value, bool):
        return "BOOLEAN"
    if isinstance(value, int):
        return "INTEGER"
    if isinstance(value, float):
        return "REAL"
    return "TEXT"


def _one_line(text: str) -> str:
    return re.sub(r"\s+", " ", str(text)).strip()


def _time_limit_s(row: dict[str, Any]) -> float:
    from testbed.scenario.world import load_world

    try:
        return float(load_world(Path(row["world_file"])).time_limit_s)
    except Exception:  # noqa: BLE001 - the world file may have moved since: the limit is informational
        return 0.0


def experiment_log(world: str, rows: Sequence[dict[str, Any]], planners: Sequence[str]) -> str:
    """One world's episodes as one experiment of OMPL's benchmark log format."""
    from testbed import __version__

    properties = [("time", "REAL"), ("solved", "BOOLEAN"), ("status", "ENUM"), ("outcome", "ENUM"),
                  ("solution length", "REAL"), ("solution clearance", "REAL"), ("seed", "INTEGER"),
                  *((m.name, "ENUM" if m.kind is str else sql_type(m)) for m in METRICS)]
    labels = [m for m in METRICS if m.kind is str]  # enums: 0 for none, then the metric's choices
    first = rows[0]
    lines = [f"testbed version {__version__}", f"Experiment {_one_line(world)}",
             "2 experiment properties",
             f"robot TEXT = {_one_line(first['robot'])}",
             f"world_sha256 TEXT = {first['world_sha256']}",
             f"Running on {platform.node() or 'unknown'}",
             f"Starting at {datetime.now(timezone.utc).strftime('%Y-%m-%d %H:%M:%S')}",
             "<<<|", f"world {world} ({first['world_file']}), robot {first['robot']}, model {first['model']}", "|>>>",
             "0 is the random seed",
             f"{_number(_time_limit_s(first))} seconds per run",
             "0 MB per run",
             f"{_number(sum((r.get('wall_time_s') or 0.0) for r in rows))} seconds spent to collect the data",
             f"{2 + len(labels)} enum types",
             "|".join(["status", *OMPL_STATUS]),
             "|".join(["outcome", *OUTCOMES]),
             *("|".join([m.name, "none", *m.choices]) for m in labels),
             f"{len(planners)} planners"]
    for planner in planners:
        runs = [r for r in rows if r["planner"] == planner]
        settings = {"map": runs[0].get("map") or "unknown", **runs[0]["params"]} if runs else {}
        lines.append(_one_line(planner))
        lines.append(f"{len(settings)} common properties")
        lines += [f"{name} {_setting_type(value)} = {_one_line(value)}" for name, value in sorted(settings.items())]
        lines.append(f"{len(properties)} properties for each run")
        lines += [f"{name} {kind}" for name, kind in properties]
        lines.append(f"{len(runs)} runs")
        for r in runs:
            values = [r["time_s"], bool(r["success"]), OMPL_STATUS.index(STATUS_OF_OUTCOME[r["outcome"]]),
                      OUTCOMES.index(r["outcome"]), r["path_length_m"], r["min_clearance_m"], r["seed"],
                      *(_enum_value(m, r.get(m.name)) if m.kind is str else r.get(m.name) for m in METRICS)]
            lines.append("".join(f"{_number(v)}; " for v in values))
        lines.append(".")
    return "\n".join(lines) + "\n"


def _enum_value(metric: Any, value: str | None) -> int:
    return 0 if value is None else 1 + metric.choices.index(value)


def write_ompl_logs(folder: str | Path, log: str | Path) -> list[Path]:
    """`folder`'s results as OMPL benchmark logs: `log` itself for one world, else `log`'s stem + `-WORLD` +
    its suffix per world. Returns the files written."""
    rows = _rows(Path(folder))
    if not rows:
        raise UsageError(f"{_database(Path(folder))}: no episodes to export")
    log = Path(log)
    if not log.resolve().parent.is_dir():
        raise UsageError(f"--ompl-log {log}: the folder {log.resolve().parent} does not exist")
    by_world: dict[str, list[dict[str, Any]]] = defaultdict(list)
    for r in rows:
        by_world[r["world"]].append(r)
    planners = list(dict.fromkeys(r["planner"] for r in rows))
    written = []
    for world, world_rows in by_world.items():
        path = log if len(by_world) == 1 else log.with_name(f"{log.stem}-{re.sub(r'[^A-Za-z0-9_.-]', '_', world)}"
                                                            f"{log.suffix or '.log'}")
        tmp = path.with_name(f".{path.name}.tmp")
        tmp.write_text(experiment_log(world, world_rows, [p for p in planners
                                                           if any(r["planner"] == p for r in world_rows)]))
        tmp.replace(path)
        written.append(path)
    return written
