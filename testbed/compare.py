"""`testbed compare`: every planner on every world, a table on stdout and in the output folder."""

from __future__ import annotations

import argparse
import json
import os
import tempfile
from pathlib import Path

from testbed.episode import EpisodeResult, resolve_planner, run_episode
from testbed.errors import UsageError
from testbed.robots import get_robot
from testbed.shapes import check_placement
from testbed.world import bundled_worlds, load_world, resolve_world

COLUMNS = (
    ("world", "world", "{}"), ("planner", "planner", "{}"), ("seed", "seed", "{}"), ("outcome", "outcome", "{}"),
    ("time_s", "time s", "{:.1f}"), ("path_length_m", "path m", "{:.2f}"), ("length_ratio", "ratio", "{:.3f}"),
    ("min_clearance_m", "clear m", "{:.3f}"), ("heading_change_rad_per_m", "turn rad/m", "{:.3f}"),
    ("mean_step_ms", "step ms", "{:.2f}"),
)


def format_table(results: list[EpisodeResult]) -> str:
    rows = [[label for _, label, _ in COLUMNS]]
    for r in results:
        d = r.to_dict()
        rows.append(["-" if d[key] is None else fmt.format(d[key]) for key, _, fmt in COLUMNS])
    widths = [max(len(row[i]) for row in rows) for i in range(len(COLUMNS))]
    lines = ["  ".join(cell.ljust(w) for cell, w in zip(row, widths)).rstrip() for row in rows]
    lines.insert(1, "  ".join("-" * w for w in widths))
    return "\n".join(lines)


def _write_atomic(path: Path, text: str) -> None:
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    with os.fdopen(fd, "w") as f:
        f.write(text)
    os.replace(tmp, path)


def run_compare(args: argparse.Namespace) -> int:
    from planners.base import planner_registry

    names = args.planners.split(",") if args.planners else planner_registry().names()
    for name in names:
        resolve_planner(name)
    if args.seeds < 1:
        raise UsageError(f"--seeds must be at least 1, got {args.seeds}")
    spec = get_robot(args.robot)
    paths = [resolve_world(w) for w in args.worlds] if args.worlds else list(bundled_worlds().values())
    worlds = [load_world(p) for p in paths]
    for world in worlds:
        check_placement(world, spec.footprint_radius_m, spec.name)

    results: list[EpisodeResult] = []
    total = len(worlds) * len(names) * args.seeds
    for world in worlds:
        for name in names:
            for seed in range(args.seeds):
                result = run_episode(world, name, robot=spec.name, seed=seed, model=args.model)
                results.append(result)
                print(f"[{len(results)}/{total}] {world.name} {name} seed {seed}: {result.outcome} "
                      f"({result.time_s:.1f} s simulated, {result.wall_time_s:.1f} s wall)", flush=True)
    table = format_table(results)
    print()
    print(table)
    args.out.mkdir(parents=True, exist_ok=True)
    _write_atomic(args.out / "summary.md", f"# Comparison ({spec.name}, {args.model})\n\n```\n{table}\n```\n")
    _write_atomic(args.out / "results.json", json.dumps([r.to_dict(with_trajectory=True) for r in results], indent=1))
    print(f"\nreport: {args.out / 'summary.md'}  (all results: {args.out / 'results.json'})")
    return 0
