"""The `testbed` command. Input problems: one line on stderr, exit status 2, no traceback."""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path
from typing import Callable, Sequence

from testbed.errors import TestbedError, UsageError


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # argparse's own usage errors: one line, exit 2 as well
        print(f"{self.prog}: error: {message} (see '{self.prog} --help')", file=sys.stderr)
        raise SystemExit(2)


def _load(world_arg: str, robot: str):
    from testbed.robots import get_robot
    from testbed.shapes import check_placement
    from testbed.world import load_world, resolve_world

    world = load_world(resolve_world(world_arg))
    spec = get_robot(robot)
    check_placement(world, spec.footprint_radius_m, spec.name)
    return world


def cmd_worlds(args: argparse.Namespace) -> int:
    from testbed.world import bundled_worlds, load_world

    for name, path in bundled_worlds().items():
        world = load_world(path)
        print(f"{name:10s} {world.description}")
    return 0


def _format_value(value: object) -> str:
    if value is None:
        return "-"
    if isinstance(value, float):
        return f"{value:.3f}"
    return str(value)


def cmd_run(args: argparse.Namespace) -> int:
    from testbed.episode import run_episode

    world = _load(args.world, args.robot)
    if not 0 <= args.seed < 2**31 - 1:
        raise UsageError(f"--seed must be an integer from 0 to {2**31 - 2}, got {args.seed}")
    result = run_episode(world, args.planner, robot=args.robot, seed=args.seed, model=args.model,
                         params=args.param)
    data = result.to_dict(with_trajectory=args.trajectory)
    if args.json:
        print(json.dumps(data, sort_keys=False))
    else:
        print(f"{result.world} / {result.planner} / {result.robot} / seed {result.seed} / {result.model}: "
              f"{result.outcome}{' (' + result.message + ')' if result.message else ''}")
        for key in ("time_s", "path_length_m", "optimal_length_m", "length_ratio", "min_clearance_m", "collisions",
                    "mean_speed_m_s", "mean_abs_curvature_per_m", "heading_change_rad_per_m", "mean_step_ms",
                    "max_step_ms", "estimation_error_mean_m", "estimation_error_max_m", "obstacles_seen"):
            print(f"  {key:26s} {_format_value(data[key])}")
        print(f"  {'params':26s} {' '.join(f'{k}={v}' for k, v in data['params'].items())}")
    return 0 if result.outcome != "error" else 1


def cmd_compare(args: argparse.Namespace) -> int:
    from testbed.compare import run_compare

    return run_compare(args)


def cmd_bench(args: argparse.Namespace) -> int:
    from testbed.bench import cmd_bench as bench

    return bench(args)


def cmd_export(args: argparse.Namespace) -> int:
    from testbed.compare import cmd_export as export

    return export(args)


def cmd_reproduce(args: argparse.Namespace) -> int:
    from testbed.reproduce import cmd_reproduce as reproduce

    if args.seeds < 1 or args.workers < 1:
        raise UsageError("--seeds and --workers must be at least 1")
    return reproduce(args)


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="testbed", description="Compare reactive potential-field controllers with a global "
                                                  "planner on wheeled robots in PyBullet.")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    p = sub.add_parser("worlds", help="list the bundled worlds")
    p.set_defaults(func=cmd_worlds)

    p = sub.add_parser("run", help="run one episode")
    p.add_argument("world", help="a bundled world's name or a path to a world file")
    p.add_argument("--planner", default="apf-tangential")
    p.add_argument("--robot", default="husky")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--model", default="pybullet", choices=["pybullet", "pointmass"])
    p.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                   help="set a planner parameter (repeatable)")
    p.add_argument("--json", action="store_true", help="print exactly one JSON object on stdout")
    p.add_argument("--trajectory", action="store_true", help="include the trajectory in the JSON")
    p.set_defaults(func=cmd_run)

    p = sub.add_parser("compare", help="every planner on a suite of worlds: database, videos, HTML report")
    p.add_argument("worlds", nargs="*", help="world names or files (default: every bundled world)")
    p.add_argument("--planners", default=None,
                   help="comma-separated planner names (default: apf,apf-improved,apf-tangential,rrtstar)")
    p.add_argument("--robot", default="husky")
    p.add_argument("--seeds", type=int, default=3, help="seeds 0..N-1 (default 3)")
    p.add_argument("--workers", type=int, default=os.cpu_count() or 1, help="worker processes (default: every core)")
    p.add_argument("--model", default="pybullet", choices=["pybullet", "pointmass"])
    p.add_argument("--param", action="append", default=[], metavar="[PLANNER:]NAME=VALUE",
                   help="a planner parameter, for one planner or for every planner that has it (repeatable)")
    p.add_argument("--out", type=Path, default=Path("reports/compare"))
    p.add_argument("--video", default="failures", choices=["all", "failures", "none"],
                   help="film every episode, only seed 0 and the failures (default), or none")
    p.set_defaults(func=cmd_compare)

    p = sub.add_parser("export", help="write a comparison's results database as CSV")
    p.add_argument("dir", help="the folder given to compare --out")
    p.add_argument("--csv", required=True, metavar="FILE")
    p.set_defaults(func=cmd_export)

    p = sub.add_parser("reproduce", help="check the paper's claims scene by scene; writes reports/paper/")
    p.add_argument("--robot", default="husky")
    p.add_argument("--seeds", type=int, default=3, help="PyBullet seeds per scene and planner")
    p.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    p.add_argument("--out", type=Path, default=Path("reports/paper"))
    p.set_defaults(func=cmd_reproduce)

    p = sub.add_parser("bench", help="wall time of one episode against simulated time and bare physics")
    p.add_argument("world")
    p.add_argument("--planner", default="apf-tangential")
    p.add_argument("--robot", default="husky")
    p.add_argument("--seed", type=int, default=0)
    p.set_defaults(func=cmd_bench)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    func: Callable[[argparse.Namespace], int] = args.func
    try:
        return func(args)
    except TestbedError as exc:
        print(f"testbed: error: {exc}", file=sys.stderr)
        return exc.exit_status
    except KeyboardInterrupt:
        print("testbed: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # `testbed worlds | head`: the reader left; not an error of ours
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0


if __name__ == "__main__":
    raise SystemExit(main())
