"""The `testbed` command: all argument parsing and every sub-command's front end.

Input problems: one line on stderr, exit status 2, no traceback. Each `cmd_*` turns parsed
arguments into typed calls of the library; none of the library sees an argparse Namespace.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import sys
import threading
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from testbed import __version__
from testbed.errors import TestbedError, UsageError

DEFAULT_ROBOT = "husky"
DEFAULT_PLANNER = "apf-tangential"


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # type: ignore[override]  # argparse's own usage errors: one line, exit 2
        print(f"{self.prog}: error: {message} (see '{self.prog} --help')", file=sys.stderr)
        raise SystemExit(2)


def _load(world_arg: str, robot: str) -> Any:
    from testbed.scenario.library import resolve_world
    from testbed.scenario.robots import get_robot
    from testbed.scenario.shapes import check_placement
    from testbed.scenario.world import load_world

    world = load_world(resolve_world(world_arg))
    spec = get_robot(robot)
    check_placement(world, spec.footprint_radius_m, spec.name)
    return world


def _format_value(value: object) -> str:
    if value is None:
        return "-"
    if isinstance(value, float):
        return f"{value:.3f}"
    return str(value)


# --- commands ---------------------------------------------------------------------------


def cmd_worlds(args: argparse.Namespace) -> int:
    from testbed.scenario.library import bundled_worlds, resolve_world, suite_registry, suite_worlds
    from testbed.scenario.world import load_world

    if args.suite is None:
        for name, path in bundled_worlds().items():
            print(f"{name:10s} {load_world(path).description}")
        print("suites (testbed worlds --suite NAME, testbed compare --suite NAME): " + ", ".join(suite_registry()))
        return 0
    for reference in suite_worlds(args.suite):
        world = load_world(resolve_world(reference))
        print(f"{reference:10s} {world.description}")
    return 0


def cmd_planners(args: argparse.Namespace) -> int:
    from planners.catalogue import describe
    from testbed.episode.runner import resolve_planner

    entries = [describe(resolve_planner(name)) for name in _planner_names()]
    if args.json:
        print(json.dumps(entries, default=str))
        return 0
    for entry in entries:
        modes = entry["map_modes"]
        kind = (f"global; map={'|'.join(modes)} (default {modes[0]})" if entry["uses_map"] else
                "reactive, builds its own map from the lidar" if modes == ["sensed"] else
                "reactive, the lidar's estimate only")
        print(f"{entry['name']}: {entry['description']} ({kind})")
        print("    " + " ".join(f"{k}={v}" for k, v in entry["params"].items()))
    return 0


def cmd_robots(args: argparse.Namespace) -> int:
    from testbed.scenario.robots import robot_registry

    registry = robot_registry()
    for name in registry:
        r = registry.get(name)
        lidar = r.lidar
        print(f"{name}: {r.description}")
        print(f"    footprint radius {r.footprint_radius_m} m, top speed {r.max_speed_m_s} m/s, "
              f"yaw rate {r.max_yaw_rate_rad_s} rad/s; lidar {lidar.ray_count} rays over "
              f"{lidar.fov_rad * 57.29577951308232:.0f} deg, {lidar.range_m} m")
    return 0


def cmd_run(args: argparse.Namespace) -> int:
    from testbed.episode.runner import check_seed, run_episode
    from testbed.evaluation.metrics import METRICS

    world = _load(args.world, args.robot)
    check_seed(args.seed, "--seed")
    observers = []
    for option, suffix in (("--video", ".webm"), ("--plot", ".png")):
        target = getattr(args, option[2:])
        if target is None:
            continue
        if target.suffix.lower() != suffix:
            raise UsageError(f"{option} {target}: the file must end in {suffix}")
        if not target.resolve().parent.is_dir():
            raise UsageError(f"{option} {target}: the folder {target.resolve().parent} does not exist")
    if args.video is not None:
        from testbed.episode.envs import in_pybullet
        from testbed.reporting.video import EpisodeVideo

        if not in_pybullet(args.model):
            raise UsageError(f"--video films the pybullet models only, not --model {args.model}")
        from testbed.reporting.video import VideoSpec

        observers.append(EpisodeVideo(args.video, world, VideoSpec(view=args.view),
                                      title=f"{world.name} {args.planner} s{args.seed}"))
    result = run_episode(world, args.planner, robot=args.robot, seed=args.seed, model=args.model,
                         params=args.param, observers=observers)
    if args.plot is not None:
        from testbed.evaluation.shortest_path import optimal_path
        from testbed.reporting.plots import episode_plot
        from testbed.scenario.robots import get_robot

        radius_m = get_robot(args.robot).footprint_radius_m
        episode_plot(args.plot, world, radius_m, result, optimal_path(world, radius_m, world.goal_tolerance))
    data = result.to_dict(with_trajectory=args.trajectory)
    if args.json:
        print(json.dumps(data, sort_keys=False))
    else:
        print(f"{result.world} / {result.planner} / {result.robot} / seed {result.seed} / {result.model}: "
              f"{result.outcome}{' (' + result.message + ')' if result.message else ''}")
        for metric in METRICS:
            unit = f" {metric.unit}" if metric.unit and data[metric.name] is not None else ""
            print(f"  {metric.name:26s} {_format_value(data[metric.name])}{unit}")
        print(f"  {'params':26s} {' '.join(f'{k}={v}' for k, v in data['params'].items())}")
    if args.video is not None:
        frames = int(result.metrics.get("video_frames") or 0)
        print(f"video: {args.video} ({frames} frames)" if frames else f"video: {args.video} not written",
              file=sys.stderr)
    if args.plot is not None:
        print(f"plot: {args.plot}", file=sys.stderr)
    return 0 if result.outcome != "error" else 1


def cmd_compare(args: argparse.Namespace) -> int:
    from testbed.experiments.compare import DEFAULT_PLANNERS, CompareRequest, run_compare
    from testbed.scenario.library import suite_worlds

    planners = tuple(n.strip() for n in args.planners.split(",")) if args.planners else DEFAULT_PLANNERS
    worlds = tuple(args.worlds)
    if args.suite is not None:
        worlds += tuple(suite_worlds(args.suite))
    request = CompareRequest(worlds=worlds, planners=planners, robot=args.robot, seeds=args.seeds,
                             workers=args.workers, model=args.model, params=tuple(args.param), out=args.out,
                             video=args.video, backend=args.backend, address=args.address)
    return run_compare(request)


def cmd_export(args: argparse.Namespace) -> int:
    from testbed.results import write_ompl_logs
    from testbed.results.store import export_csv

    db_path = Path(args.dir) / "results.sqlite"
    if not db_path.is_file():
        raise UsageError(f"{db_path}: no results database there (run `testbed compare --out {args.dir}` first)")
    if args.csv is None and args.ompl_log is None:
        raise UsageError("export: say what to write: --csv FILE and/or --ompl-log FILE")
    if args.csv is not None:
        if not Path(args.csv).resolve().parent.is_dir():
            raise UsageError(f"--csv {args.csv}: the folder {Path(args.csv).resolve().parent} does not exist")
        count = export_csv(db_path, Path(args.csv))
        print(f"{count} episodes written to {args.csv}")
    if args.ompl_log is not None:
        logs = write_ompl_logs(args.dir, args.ompl_log)
        print(f"{len(logs)} OMPL benchmark logs (one experiment per world): "
              f"ompl_benchmark_statistics {' '.join(str(p) for p in logs)} -d benchmark.db")
    return 0


def cmd_reproduce(args: argparse.Namespace) -> int:
    from testbed.experiments.reproduce import Reproduction
    from testbed.scenario.robots import get_robot

    if args.seeds < 1 or args.workers < 1:
        raise UsageError("--seeds and --workers must be at least 1")
    get_robot(args.robot)
    reproduction = Reproduction(args.out, args.robot, args.seeds)
    reproduction.run(args.workers)
    print(f"report: {reproduction.write()}")
    return 0


def _point(text: str | None, option: str) -> tuple[float, float] | None:
    if text is None:
        return None
    parts = text.split(",")
    try:
        x, y = (float(p) for p in parts)
    except ValueError:
        raise UsageError(f"{option} {text!r}: expected X,Y (two numbers, e.g. -2.25,3)") from None
    if not all(map(lambda v: abs(v) < 1e6, (x, y))):
        raise UsageError(f"{option} {text!r}: expected finite numbers below 1e6 in magnitude")
    return x, y


def cmd_import_sdf(args: argparse.Namespace) -> int:
    from testbed.scenario.sdf import import_sdf

    start, goal = _point(args.start, "--start"), _point(args.goal, "--goal")
    if args.barn and (start or goal):
        raise UsageError("--barn sets BARN's start and goal: give either --barn or --start and --goal")
    if not args.barn and (start is None or goal is None):
        raise UsageError("give --barn (BARN's start, goal and rules) or both --start X,Y and --goal X,Y")
    trajectories = Path(args.trajectories) if args.trajectories else None
    out = import_sdf(Path(args.file), Path(args.out), barn=args.barn, start=start, goal=goal, trajectories=trajectories)
    print(f"wrote {out}")
    return 0


def cmd_generate(args: argparse.Namespace) -> int:
    from testbed.scenario.generators import generate

    paths = generate(args.kind, args.count, args.seed, args.robot, Path(args.out), tuple(args.param), args.unmapped)
    print(f"wrote {len(paths)} {args.kind} worlds to {args.out} (seed {args.seed}, robot {args.robot})")
    return 0


def _figures(args: argparse.Namespace, figures: dict[str, Any], text: str) -> int:
    """One JSON object with --json, else the sentence."""
    print(json.dumps(figures) if args.json else text)
    return 0


def bench_lines(figures: dict[str, Any]) -> list[str]:
    """`testbed bench`'s figures as the lines it prints (with `repeats` > 1, the timings are medians)."""
    from testbed.sim.simulation import CONTROL_DT_S, PHYSICS_DT_S

    f, repeats = figures, figures.get("repeats", 1)
    ratio_range, estimate_range = f.get("overhead_ratio_range"), f.get("mean_estimate_ms_range")
    spread = f"; the median of {repeats} runs, {ratio_range[0]:.2f}-{ratio_range[1]:.2f}" if ratio_range else ""
    estimate = f" ({estimate_range[0]:.3f}-{estimate_range[1]:.3f})" if estimate_range else ""
    return [
        f"{f['world']} / {f['planner']} / {f['robot']} / seed {f['seed']}: {f['outcome']} "
        f"(physics {1 / PHYSICS_DT_S:.0f} Hz, control {1 / CONTROL_DT_S:.0f} Hz)",
        f"  episode {f['episode_wall_s']:.3f} s wall for {f['simulated_s']:.2f} s simulated "
        f"({f['control_steps']} control steps); bare physics {f['bare_physics_wall_s']:.3f} s",
        f"  overhead ratio {f['overhead_ratio']:.2f} (episode less its one-off costs, over bare physics{spread})",
        f"  one-off: setup {f['setup_s']:.3f} s, planning {f['planning_s']:.3f} s, end-of-episode evaluation "
        f"{f['evaluation_s']:.3f} s; optimum {f['optimal_length_s']:.3f} s (uncached, not in the episode)",
        f"  per control step{' (medians)' if repeats > 1 else ''}: scan {f['mean_scan_ms']:.3f} ms, estimate "
        f"{f['mean_estimate_ms']:.3f} ms{estimate}, planner {f['mean_planner_ms']:.3f} ms, metrics "
        f"{f['mean_metrics_ms']:.3f} ms, physics {f['loop_physics_s'] / max(f['control_steps'], 1) * 1e3:.3f} ms, "
        f"other {f['other_per_step_ms']:.3f} ms",
        f"  apf-tangential step at 100 tracked obstacles: {f['apf_step_ms_100_obstacles']:.3f} ms raw, "
        f"{f['apf_step_ms_100_obstacles_safety_on']:.3f} ms with the safety layer",
        f"  video: {f['render_ms_per_frame_episode']:.1f} ms a frame filming this episode at the report's size "
        f"(top-down); a still frame: {f['render_ms_per_frame']:.1f} ms, {f['render_ms_per_frame_1280x720']:.1f} ms "
        f"at 1280x720, {f['render_ms_per_frame_camera']:.1f} ms with PyBullet's TinyRenderer camera",
    ]


def cmd_bench(args: argparse.Namespace) -> int:
    from testbed.episode.runner import check_seed, resolve_planner
    from testbed.experiments.bench import run_bench, run_soak

    world = _load(args.world, args.robot)
    resolve_planner(args.planner)
    check_seed(args.seed, "--seed")
    if not 1 <= args.repeats <= 50:
        raise UsageError(f"--repeats takes 1 to 50 runs, got {args.repeats}")
    if args.scaling is not None:
        from testbed.experiments.bench import run_scaling

        if not 2 <= args.scaling <= 1000:
            raise UsageError(f"--scaling takes 2 to 1000 episodes, got {args.scaling}")
        scaling = run_scaling(world, args.planner, args.robot, args.scaling)
        return _figures(args, scaling, f"{world.name} / {args.planner} / {args.robot}: {scaling['episodes']} "
                        f"episodes, {scaling['episodes_per_s_1']:.3f} episodes/s with 1 worker, "
                        f"{scaling['episodes_per_s_2']:.3f} with 2: {scaling['speedup']:.2f}x")
    if args.soak is not None:
        if args.soak <= 10:
            raise UsageError(f"--soak needs more than 10 episodes (the first 10 settle the memory), got {args.soak}")
        soak = run_soak(world, args.planner, args.robot, args.soak)
        return _figures(args, soak, f"{world.name} / {args.planner} / {args.robot}: {soak['episodes']} episodes in "
                        f"one process in {soak['wall_s']:.0f} s; resident memory {soak['rss_mb_start']:.1f} MiB "
                        f"after the first {soak['warm_up']}, {soak['rss_mb_end']:.1f} MiB at the end "
                        f"({soak['growth_pct']:+.1f}%)")
    figures = run_bench(world, args.planner, args.robot, args.seed, args.repeats)
    if args.json:
        print(json.dumps(figures))
        return 0
    print("\n".join(bench_lines(figures)))
    return 0


# --- the parser ---------------------------------------------------------------------------


def _planner_names() -> list[str]:
    from planners.catalogue import planner_registry

    return planner_registry().names()


def _robot_names() -> list[str]:
    from testbed.scenario.robots import robot_registry

    return robot_registry().names()


def _model_names() -> list[str]:
    from testbed.episode.envs import MODELS

    return list(MODELS)


def _one_of(kind: str, names: Callable[[], list[str]]) -> Callable[[str], str]:
    """An argparse type that checks a name against a registry: unknown names list the known ones."""

    def check(value: str) -> str:
        known = names()
        base = value.split("@")[0] if kind == "planner" else value  # a planner variant: NAME@P=V (runner.py)
        if base not in known:
            from planners.registry import unknown_name_message

            raise argparse.ArgumentTypeError(unknown_name_message(kind, base, known))
        return value

    check.__name__ = kind
    return check


def build_parser() -> argparse.ArgumentParser:
    """The parser; help texts name defaults and the choices the registries hold right now."""
    try:
        planners, robots, models = _planner_names(), _robot_names(), _model_names()
    except ValueError as exc:  # a broken plugin: named, not a traceback
        raise UsageError(str(exc)) from None
    robot_help = f"robot: {', '.join(robots)}"  # the formatters add "(default: ...)"
    model_help = f"model: {', '.join(models)}"
    formatter = argparse.ArgumentDefaultsHelpFormatter
    parser = _Parser(prog="testbed", description="Compare reactive potential-field controllers with a global "
                                                  "planner on wheeled robots in PyBullet.")
    parser.add_argument("--version", action="version", version=f"testbed {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    from testbed.scenario.library import suite_registry

    suites = suite_registry().names()
    p = sub.add_parser("worlds", help="list the bundled worlds, or the worlds of a suite")
    p.add_argument("--suite", default=None, choices=suites, help=f"a suite: {', '.join(suites)}")
    p.set_defaults(func=cmd_worlds)

    p = sub.add_parser("planners", help="list the planners with their parameters and defaults")
    p.add_argument("--json", action="store_true", help="print one JSON list")
    p.set_defaults(func=cmd_planners)

    p = sub.add_parser("robots", help="list the robots")
    p.set_defaults(func=cmd_robots)

    p = sub.add_parser("run", help="run one episode", formatter_class=formatter)
    p.add_argument("world", help="a bundled world's name, barn:N, or a path to a world file")
    p.add_argument("--planner", default=DEFAULT_PLANNER, type=_one_of("planner", _planner_names),
                   help=f"planner: {', '.join(planners)}")
    p.add_argument("--robot", default=DEFAULT_ROBOT, type=_one_of("robot", _robot_names), help=robot_help)
    p.add_argument("--seed", type=int, default=0, help="seed of the lidar noise and of RRT*")
    p.add_argument("--model", default="pybullet", choices=models, help=model_help)
    p.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                   help="set a planner parameter (repeatable; `testbed planners` lists them)")
    p.add_argument("--json", action="store_true", help="print exactly one JSON object on stdout")
    p.add_argument("--trajectory", action="store_true", help="include the trajectory in the JSON")
    p.add_argument("--video", type=Path, default=None, metavar="FILE.webm",
                   help="film the episode (top-down, VP8 WebM; the pybullet models)")
    p.add_argument("--view", default="topdown", choices=("topdown", "camera"),
                   help="with --video: the exact top-down drawing, or PyBullet's own 3D camera (TinyRenderer)")
    p.add_argument("--plot", type=Path, default=None, metavar="FILE.png",
                   help="the trajectory over the map, with the optimum")
    p.set_defaults(func=cmd_run)

    from testbed.experiments.compare import DEFAULT_PLANNERS, DEFAULT_SEEDS, VIDEO_MODES, backend_registry

    p = sub.add_parser("compare", help="every planner on a suite of worlds: database, videos, HTML report",
                       formatter_class=formatter)
    p.add_argument("worlds", nargs="*", help="world names, barn:N or files (default: the paper's scenes)")
    p.add_argument("--suite", default=None, choices=suites,
                   help=f"add a suite's worlds: {', '.join(suites)} (no worlds and no suite: paper)")
    p.add_argument("--planners", default=None,
                   help=f"comma-separated, of: {', '.join(planners)} (default: {','.join(DEFAULT_PLANNERS)})")
    p.add_argument("--robot", default=DEFAULT_ROBOT, type=_one_of("robot", _robot_names), help=robot_help)
    p.add_argument("--seeds", type=int, default=DEFAULT_SEEDS, help="seeds 0..N-1")
    p.add_argument("--workers", type=int, default=os.cpu_count() or 1,
                   help="worker processes (this machine's core count)")
    p.add_argument("--model", default="pybullet", choices=models, help=model_help)
    p.add_argument("--param", action="append", default=[], metavar="[PLANNER:]NAME=VALUE",
                   help="a planner parameter, for one planner or for every planner that has it (repeatable)")
    p.add_argument("--out", type=Path, default=Path("reports/compare"), help="output folder")
    p.add_argument("--video", default="failures", choices=VIDEO_MODES,
                   help="film every episode, only seed 0 and the failures, or none")
    p.add_argument("--backend", default="local", choices=backend_registry().names(),
                   help="local: worker processes here; ray: actors on a Ray cluster")
    p.add_argument("--address", default=None, help="with --backend ray: the cluster ('auto': the one `ray start` "
                                                   "made on this machine; none: a local one with --workers CPUs)")
    p.set_defaults(func=cmd_compare)

    p = sub.add_parser("export", help="write a comparison's results as CSV and/or OMPL benchmark logs")
    p.add_argument("dir", help="the folder given to compare --out")
    p.add_argument("--csv", default=None, metavar="FILE", help="one line per episode, every scalar column")
    p.add_argument("--ompl-log", default=None, metavar="FILE",
                   help="OMPL's benchmark log format, for ompl_benchmark_statistics and Planner Arena: FILE for "
                        "one world, else FILE's stem + -WORLD per world")
    p.set_defaults(func=cmd_export)

    p = sub.add_parser("reproduce", help="check the paper's claims scene by scene; writes reports/paper/",
                       formatter_class=formatter)
    p.add_argument("--robot", default=DEFAULT_ROBOT, type=_one_of("robot", _robot_names), help=robot_help)
    p.add_argument("--seeds", type=int, default=3, help="PyBullet seeds per scene and planner")
    p.add_argument("--workers", type=int, default=os.cpu_count() or 1,
                   help="worker processes (this machine's core count)")
    p.add_argument("--out", type=Path, default=Path("reports/paper"), help="output folder")
    p.set_defaults(func=cmd_reproduce)

    p = sub.add_parser("import-sdf", help="a Gazebo SDF world file (static cylinders and boxes, and DynaBARN's "
                                          "movers) into a world file")
    p.add_argument("file", help="the .world / .sdf file")
    p.add_argument("--barn", action="store_true", help="BARN's start, goal and rules (world_N.world: its index); "
                                                       "with --trajectories, DynaBARN's")
    p.add_argument("--trajectories", metavar="FILE.csv",
                   help="DynaBARN's trajectories.csv: a model its plugin animates becomes a mover on its keyframes")
    p.add_argument("--start", metavar="X,Y", help="the start, in metres")
    p.add_argument("--goal", metavar="X,Y", help="the goal, in metres")
    p.add_argument("--out", required=True, metavar="FILE.yaml", help="the world file to write")
    p.set_defaults(func=cmd_import_sdf)

    from testbed.scenario.generators import describe_params, generator_registry

    kinds = generator_registry().names()
    epilog = "parameters (--param NAME=VALUE):\n" + "\n".join(
        f"  {kind}:\n" + "\n".join(f"    {line}" for line in describe_params(kind).splitlines()) for kind in kinds)
    p = sub.add_parser("generate", help="seeded worlds of a kind, each checked valid and solvable for the robot",
                       epilog=epilog, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("kind", choices=kinds, help=f"the kind of world: {', '.join(kinds)}")
    p.add_argument("--count", type=int, default=10, help="how many worlds (default 10)")
    p.add_argument("--seed", type=int, default=0, help="the same seed writes byte-identical files (default 0)")
    p.add_argument("--robot", default=DEFAULT_ROBOT, type=_one_of("robot", _robot_names),
                   help=robot_help + f" (default: {DEFAULT_ROBOT})")
    p.add_argument("--param", action="append", default=[], metavar="NAME=VALUE", help="a parameter of the kind")
    p.add_argument("--unmapped", type=float, default=0.0, metavar="FRACTION",
                   help="mark this fraction of the obstacles in_map: false: in the world, not in the map a planner "
                        "with map=known is given (default 0)")
    p.add_argument("--out", required=True, metavar="DIR", help="the folder to write into")
    p.set_defaults(func=cmd_generate)

    p = sub.add_parser("bench", help="wall time of one episode against simulated time and bare physics",
                       formatter_class=formatter)
    p.add_argument("world", help="a bundled world's name or a path to a world file")
    p.add_argument("--planner", default=DEFAULT_PLANNER, type=_one_of("planner", _planner_names),
                   help=f"planner: {', '.join(planners)}")
    p.add_argument("--robot", default=DEFAULT_ROBOT, type=_one_of("robot", _robot_names), help=robot_help)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--repeats", type=int, default=1, metavar="N",
                   help="the episode and its bare replay N times in this process: each timing the median of the "
                        "runs, with the overhead ratio's and the estimate's range")
    p.add_argument("--scaling", type=int, default=None, metavar="N",
                   help="instead: N episodes (seeds 0..N-1) with 1 worker, then with 2; episodes per second")
    p.add_argument("--soak", type=int, default=None, metavar="N",
                   help="instead: N episodes in this one process; resident memory after the first 10 and at the end")
    p.set_defaults(func=cmd_bench)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    try:
        parser = build_parser()
    except TestbedError as exc:
        print(f"testbed: error: {exc}", file=sys.stderr)
        return exc.exit_status
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # --help, --version, or a usage error already printed as one line
        return int(exc.code or 0) if not isinstance(exc.code, str) else 2
    func: Callable[[argparse.Namespace], int] = args.func
    main_thread = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGTERM, _terminate) if main_thread else None  # a stop ends a sweep as Ctrl-C
    try:
        return func(args)
    except TestbedError as exc:
        print(f"testbed: error: {' '.join(str(exc).splitlines())}", file=sys.stderr)
        return exc.exit_status
    except KeyboardInterrupt:
        out = getattr(args, "out", None)
        if args.func in (cmd_compare, cmd_reproduce) and out is not None:
            print(f"testbed: stopped; every finished episode is stored in {Path(out) / 'results.sqlite'}: "
                  "run the same command again to resume", file=sys.stderr)
        else:
            print("testbed: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # `testbed worlds | head`: the reader left; not an error of ours
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    finally:
        if main_thread:
            signal.signal(signal.SIGTERM, previous)


def _terminate(signum: int, frame: Any) -> None:
    raise KeyboardInterrupt


if __name__ == "__main__":
    raise SystemExit(main())
