"""The comparison report: plots (Matplotlib, Agg) and `index.html`, from the results database.

Only relative links, so the folder opens from file:// and from any static web server.
"""

from __future__ import annotations

import hashlib
import html
import json
import math
import sys
from collections import Counter, defaultdict
from collections.abc import Collection, Sequence
from pathlib import Path
from typing import Any, TypedDict

import numpy as np

from testbed.evaluation.metrics import METRICS, aggregate, wilson_interval
from testbed.evaluation.result import OUTCOMES
from testbed.reporting.answer import (
    BARN_PUBLISHED_DWA,
    answer_figure,
    answer_sentences,
    failure_words,
    grouped,
    map_of,
    mover_meeting,
    passive_hits,
)
from testbed.results.store import VERSIONED, ResultsDB
from testbed.scenario import dynabarn
from testbed.scenario.robots import RobotSpec
from testbed.scenario.world import World

PLOT_VERSION = 1  # part of a plot's name: raise it when the drawing changes
SUMMARY_METRICS = tuple(m for m in METRICS if m.report)  # the table says which metrics the summary shows


def _slug(world: World) -> str:
    """File-name stem for a world: its name, and its content, since two files may share a name."""
    return f"{world.name}__{world.content_sha256[:8]}"


def _versions_line(rows: Sequence[dict[str, Any]]) -> str:
    """'Versions: testbed 0.1.0, pybullet 3.2.7, ...' from the stored rows (mixed runs list each value)."""
    parts = []
    for label, column in (("testbed", "project_version"), *((n, f"{n}_version") for n, _ in VERSIONED),
                          ("NumPy's SIMD", "numpy_simd")):
        values = sorted({str(r.get(column)) for r in rows if r.get(column)})
        if values:
            parts.append(f"{label} {' / '.join(values)}")
    return "Versions: " + ", ".join(parts) + "." if parts else ""


def _fmt(value: float | None, digits: int = 2, unit: str = "") -> str:
    return "–" if value is None else f"{value:.{digits}f}{unit}"




class BarnSummary(TypedDict):
    episodes: int
    success: float
    collision: float
    timeout: float
    other: float
    score: float
    score_2022: float | None  # None: no row has it (made before the 2022 rule was recorded)
    time_s: float | None  # None: no success
    spl: float
    median_length_ratio: float | None


def barn_summary(rows: Sequence[dict[str, Any]]) -> BarnSummary | None:
    """Success, collision and timeout rates, mean score and SPL over a planner's BARN episodes."""
    barn = [r for r in rows if r.get("barn_score") is not None]
    if not barn:
        return None
    n = len(barn)
    return BarnSummary(episodes=n, success=sum(r["success"] for r in barn) / n,
                       collision=sum(r["outcome"] == "collision" for r in barn) / n,
                       timeout=sum(r["outcome"] == "timeout" for r in barn) / n,
                       other=sum(r["outcome"] not in ("goal", "collision", "timeout") for r in barn) / n,
                       score=float(np.mean([r["barn_score"] for r in barn])),
                       score_2022=_mean([r.get("barn_score_2022") for r in barn]),
                       time_s=_mean([r.get("barn_time_s") for r in barn if r["success"]]),
                       spl=float(np.mean([r["spl"] for r in barn if r.get("spl") is not None] or [0.0])),
                       median_length_ratio=_median([r.get("length_ratio") for r in barn if r["success"]]))


def _finite(values: Sequence[Any]) -> list[float]:
    return [float(v) for v in values if v is not None and np.isfinite(v)]


def _median(values: Sequence[Any]) -> float | None:
    finite = _finite(values)
    return float(np.median(finite)) if finite else None


def _mean(values: Sequence[Any]) -> float | None:
    finite = _finite(values)
    return float(np.mean(finite)) if finite else None


# How our BARN figures were measured, against how the published ones were: said wherever they stand side by side.
BARN_LIKE_WITH_LIKE = (
    "Both scores are success x optimal time / clip(time, k x optimal time, 8 x optimal time), the optimal time from "
    "the benchmark's own reference path at 2 m/s: k = 4 is the rule from 2022 until February 2024 (best possible "
    "0.25), under which the published DWA baseline was scored, so only that column compares with it; k = 2 is the "
    "challenge's current rule (best possible 0.5). Where an episode takes less than 4x the optimal time the two differ "
    "by up to 2x. The time is taken as the benchmark's run.py takes it: from when the robot has first moved 0.1 m from "
    "its start to the end (our 100 s limit counts from the start). What differs from the published runs: they are "
    "ROS move_base with its DWA local planner and a laser-only costmap, on the Jackal model in Gazebo at real time; "
    "ours run in PyBullet (physics at 240 Hz, control at 20 Hz, the simulation never waiting for a planner) on the "
    "compact robot, a Jackal-sized skid-steer URDF of our own. rrtstar, shortest and apf-guided are handed the "
    "world's true obstacles before the episode; the published DWA, like our dwa and the potential fields, had only its "
    "laser. The published time is its README's average; ours is the mean over successful episodes.")


def _barn_section(by_planner: dict[str, list[dict]], planners: Sequence[str]) -> list[str]:
    from testbed.reporting import plots

    summaries = {p: barn_summary(by_planner.get(p, [])) for p in planners}
    shown = {p: s for p, s in summaries.items() if s is not None}
    if not shown:
        return []
    out = ["<h2>BARN</h2><p class='sub'>BARN's rules: start (-2.25, 3), goal (-2.25, 13), 1 m tolerance, 100 s, any "
           f"collision ends the episode. {html.escape(BARN_LIKE_WITH_LIKE)} "
           "Every planner default was tuned only on the tuning worlds (suite <code>barn-tune</code>: BARN indices that "
           "leave 1 or 2 divided by 6) and on generated worlds, never on the test split or the other BARN worlds.</p>",
           "<table><tr><th class='l'>planner</th><th>map</th><th>episodes</th><th>success</th><th>collision</th>"
           "<th>timeout</th><th>other failures</th><th>mean time s (successes)</th><th>mean score, 2022 rule (4x)</th>"
           "<th>mean score, current rule (2x)</th><th>mean SPL</th><th>median length ratio</th>"
           "<th>p95 step ms</th><th>late steps</th></tr>"]
    for p, s in shown.items():
        p95, late = _timing_cells(by_planner[p])
        out.append(f"<tr><td class='l'><span class='swatch' style='background:{plots.colour(p)}'></span>"
                   f"{html.escape(p)}</td><td>{html.escape(map_of(by_planner[p]))}</td><td>{int(s['episodes'])}</td>"
                   f"<td>{s['success']:.3f}</td>"
                   f"<td>{s['collision']:.3f}</td><td>{s['timeout']:.3f}</td><td>{s['other']:.3f}</td>"
                   f"<td>{_fmt(s['time_s'], 2)}</td><td>{_fmt(s['score_2022'], 4)}</td><td>{s['score']:.4f}</td>"
                   f"<td>{s['spl']:.3f}</td><td>{_fmt(s['median_length_ratio'], 3)}</td><td>{p95}</td>"
                   f"<td>{late}</td></tr>")
    d = BARN_PUBLISHED_DWA
    out.append(f"<tr class='reference'><td class='l'><i>DWA, published (ROS move_base, Gazebo, 10 runs per world, "
               f"test split; scored under the 2022 rule)</i></td><td>sensed</td><td>–</td><td>{d['success']:.3f}</td>"
               f"<td>{d['collision']:.3f}</td><td>{d['timeout']:.3f}</td><td>–</td><td>{d['time_s']:.2f}</td>"
               f"<td>{d['barn_score_2022']:.4f}</td><td>–</td><td>–</td><td>–</td><td>–</td><td>–</td></tr></table>")
    return out


def _dynabarn_section(rows: Sequence[dict[str, Any]], benchmark_of: dict[str, Any],
                      planners: Sequence[str], filmed: Sequence[tuple[World, str]] = ()) -> list[str]:
    """A table per DynaBARN difficulty class: success, collisions by who moved into whom, time in danger, scores;
    then the side-by-side videos of the DynaBARN worlds `filmed` (world, the video's path in the report)."""
    from testbed.reporting import plots

    by_class: dict[str, dict[str, list[dict]]] = defaultdict(lambda: defaultdict(list))
    for r in rows:
        b = benchmark_of.get(r["world_sha256"])
        if b is not None and b.name.lower() == "dynabarn":
            by_class[dynabarn.difficulty(b.index)][r["planner"]].append(r)
    if not by_class:
        return []
    out = ["<h2>DynaBARN</h2><p class='sub'>DynaBARN's rules: start (11, 0) facing -x, goal (-9, 0), 1 m "
           "tolerance, 100 s, any collision ends the episode; cylinders of radius 0.5 m on their keyframes, played as "
           "Gazebo plays them. Both scores with the optimal time 10 s (the 20 m straight line at 2 m/s; the "
           "benchmark's run.py takes -31 m, a slip), the clock from when the robot has moved 0.1 m. Collisions are "
           "split by who moved into whom (a robot standing still is never at fault); time in danger: the share of the "
           "episode with the footprint within 0.2 m of a mover.</p>"]
    for level in dynabarn.CLASSES:
        if level not in by_class:
            continue
        out.append(f"<h3>{level}</h3><table><tr><th class='l'>planner</th><th>map</th><th>episodes</th>"
                   "<th>success</th><th>95% interval</th><th>collision by the robot</th><th>collision by a mover</th>"
                   "<th>of those, the robot still or moving away</th>"
                   "<th>other failures</th><th>time in danger</th><th>mean score, 2022 rule (4x)</th>"
                   "<th>mean score, current rule (2x)</th><th>mean SPL</th></tr>")
        for p in planners:
            group = by_class[level].get(p)
            if not group:
                continue
            n, k = len(group), sum(bool(r["success"]) for r in group)
            low, high = wilson_interval(k, n)
            by = Counter(r.get("collision_by") for r in group if r["outcome"] == "collision")
            giving_way = passive_hits(group)
            passive = "-" if giving_way is None else giving_way
            other = sum(r["outcome"] not in ("goal", "collision") for r in group)
            out.append(f"<tr><td class='l'><span class='swatch' style='background:{plots.colour(p)}'></span>"
                       f"{html.escape(p)}</td><td>{html.escape(map_of(group))}</td><td>{n}</td>"
                       f"<td>{k / n:.3f}</td><td>{100 * low:.0f}–{100 * high:.0f}%</td><td>{by.get('robot', 0)}</td>"
                       f"<td>{by.get('obstacle', 0)}</td><td>{passive}</td><td>{other}</td>"
                       f"<td>{_fmt(_mean([r.get('time_in_danger') for r in group]), 3)}</td>"
                       f"<td>{_fmt(_mean([r.get('barn_score_2022') for r in group]), 4)}</td>"
                       f"<td>{_fmt(_mean([r.get('barn_score') for r in group]), 4)}</td>"
                       f"<td>{_fmt(_mean([r.get('spl') for r in group]), 3)}</td></tr>")
        out.append("</table>")
    for world, video in filmed:
        b = world.benchmark
        level = dynabarn.difficulty(b.index) if b is not None else ""
        out.append(f"<figure><video src='{html.escape(video)}' controls muted loop preload='metadata' width='900'>"
                   f"</video><figcaption>{html.escape(world.name)} ({level}): the planners filmed there side by side, "
                   "seed 0</figcaption></figure>")
    return out


def summary_table(rows: Sequence[dict[str, Any]], planners: Sequence[str]) -> str:
    """The per-planner summary as plain text, for the terminal: success with its 95% interval, how the
    failures ended, SPL and length ratio, and the BARN score where the worlds have one."""
    by_planner: dict[str, list[dict]] = defaultdict(list)
    for r in rows:
        by_planner[r["planner"]].append(r)
    names = [p for p in planners if by_planner.get(p)]
    if not names:
        return "no episodes"
    failures = [o for o in OUTCOMES[1:] if any(r["outcome"] == o for r in rows)]
    barn = {p: barn_summary(by_planner[p]) for p in names}
    header = ["planner", "map", "success", "95% interval", *failures, "mean SPL", "median length ratio"]
    if any(b is not None for b in barn.values()):
        header += ["BARN score 2022 rule (4x)", "BARN score (2x)"]
    header += ["p95 step ms", "late steps"]
    table = [header]
    for p in names:
        s = planner_summary(by_planner[p])
        low, high = s["wilson"]
        spl = [r["spl"] for r in by_planner[p] if r.get("spl") is not None]
        ratio = _median([r.get("length_ratio") for r in by_planner[p] if r["success"]])
        line = [p, map_of(by_planner[p]), f"{s['successes']}/{s['episodes']} ({100 * s['rate']:.0f}%)",
                f"{100 * low:.0f}-{100 * high:.0f}%", *(str(s["counts"].get(o, 0)) for o in failures),
                f"{np.mean(spl):.3f}" if spl else "-", f"{ratio:.3f}" if ratio is not None else "-"]
        if len(header) > len(line) + 2:
            b = barn[p]
            line += ["-" if b is None or b["score_2022"] is None else f"{b['score_2022']:.4f}",
                     "-" if b is None else f"{b['score']:.4f}"]
        line += list(_timing_cells(by_planner[p]))
        table.append(line)
    widths = [max(len(row[i]) for row in table) for i in range(len(header))]
    lines = ["  ".join(cell.ljust(w) if i == 0 else cell.rjust(w) for i, (cell, w) in enumerate(zip(row, widths)))
             for row in table]
    return "\n".join([lines[0], "  ".join("-" * w for w in widths), *lines[1:]])


def _timing_cells(rows: Sequence[dict[str, Any]]) -> tuple[str, str]:
    """The planning cost beside success: the median episode's 95th-percentile step, and the steps whose planning
    took longer than the control period, of all steps."""
    p95 = _median([r.get("p95_step_ms") for r in rows])
    late = sum(int(r.get("deadline_misses") or 0) for r in rows)
    steps = sum(int(r.get("steps") or 0) for r in rows)
    return ("-" if p95 is None else f"{p95:.1f}", f"{late}/{steps}")


def planner_summary(rows: Sequence[dict[str, Any]]) -> dict[str, Any]:
    n = len(rows)
    successes = sum(r["success"] for r in rows)
    low, high = wilson_interval(successes, n)
    counts = Counter(r["outcome"] for r in rows)
    return {
        "episodes": n, "successes": successes, "rate": successes / n if n else 0.0, "wilson": (low, high),
        "counts": counts, "metrics": {m.name: aggregate(m, rows) for m in SUMMARY_METRICS},
    }


def _plots(out: Path, rows_by_planner: dict[str, list[dict]], planners: Sequence[str]) -> list[tuple[str, str]]:
    from testbed.reporting import plots

    made = []
    names = [p for p in planners if rows_by_planner.get(p)]
    colours = [plots.colour(p) for p in names]

    fig, ax = plots.figure(7, 4)
    summaries = [planner_summary(rows_by_planner[p]) for p in names]
    rates = [s["rate"] for s in summaries]
    err = np.clip(np.array([[s["rate"] - s["wilson"][0] for s in summaries],
                            [s["wilson"][1] - s["rate"] for s in summaries]]), 0.0, None)
    ax.bar(names, rates, color=colours, yerr=err, capsize=6)
    for i, s in enumerate(summaries):
        ax.text(i, 0.02, f"{s['successes']}/{s['episodes']}", ha="center", color="white", fontsize=9)
    ax.set_ylim(0, 1.05)
    ax.set_ylabel("success rate (95% Wilson interval)")
    plots.save(fig, out / "plots" / "success.png")
    made.append(("plots/success.png", "Success rate per planner, with 95% Wilson intervals"))

    for key, label, file, log in (("length_ratio", "length ratio (successful episodes)", "length_ratio", False),
                                  ("time_s", "time to goal [s] (successful episodes)", "time", False),
                                  ("min_clearance_m", "minimum clearance [m]", "clearance", False),
                                  ("mean_step_ms", "planner compute per control step [ms]", "step_ms", True)):
        fig, ax = plots.figure(7, 4)
        data = []
        for p in names:
            rows = rows_by_planner[p]
            if key in ("length_ratio", "time_s"):
                rows = [r for r in rows if r["success"]]
            data.append([r[key] for r in rows if r[key] is not None and math.isfinite(r[key])])
        shown = [(n, d, c) for n, d, c in zip(names, data, colours) if d]
        if shown:
            box = ax.boxplot([d for _, d, _ in shown], patch_artist=True)
            ax.set_xticks(range(1, len(shown) + 1), [n for n, _, _ in shown])
            for patch, (_, _, c) in zip(box["boxes"], shown):
                patch.set_facecolor(c)
                patch.set_alpha(0.6)
        if log:
            ax.set_yscale("log")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
        plots.save(fig, out / "plots" / f"{file}.png")
        made.append((f"plots/{file}.png", label[0].upper() + label[1:]))
    return made


def _world_plot(out: Path, world: World, rows: Sequence[dict], robot: RobotSpec, planners: Sequence[str]) -> str:
    """The world's trajectory plot, named by what it shows: a report written again redraws only what changed."""
    from testbed.reporting import plots

    content = json.dumps([world.content_sha256, robot.footprint_radius_m, list(planners), PLOT_VERSION,
                          sorted((r["key"], r["outcome"]) for r in rows)])
    path = f"plots/world_{_slug(world)}_{hashlib.sha256(content.encode()).hexdigest()[:10]}.png"
    if (out / path).is_file():
        return path
    fig, ax = plots.figure(6, 5)
    plots.draw_world(ax, world, robot.footprint_radius_m)
    labelled = set()
    for r in rows:
        traj = r["trajectory"]
        if len(traj) < 2:
            continue
        label = r["planner"] if r["planner"] not in labelled else None
        labelled.add(r["planner"])
        ax.plot(traj[:, 1], traj[:, 2], color=plots.colour(r["planner"]), lw=1.2, alpha=0.85, label=label,
                ls="-" if r["success"] else ":")
        if not r["success"]:
            ax.plot(traj[-1, 1], traj[-1, 2], "x", color=plots.colour(r["planner"]), ms=8, mew=2)
    for r in rows:
        if len(r["global_path"]) > 1 and r["seed"] == 0:
            ax.plot(r["global_path"][:, 0], r["global_path"][:, 1], color=plots.colour(r["planner"]), lw=0.8, ls="--")
    ax.legend(fontsize=7, loc="best")
    ax.set_title(f"{world.name}: trajectories (dotted, x: failed)", fontsize=9)
    plots.save(fig, out / path)
    return path


def _side_by_side(out: Path, world: World, rows: Sequence[dict], planners: Sequence[str]) -> tuple[str | None, int]:
    from testbed.reporting.video import VideoSpec, side_by_side

    clips = [(r["planner"], out / r["video"]) for p in planners for r in rows
             if r["planner"] == p and r["seed"] == 0 and r["video"] and (out / r["video"]).is_file()]
    if len(clips) < 1:
        return None, 0
    path = f"videos/{_slug(world)}__all_planners.webm"
    frames = side_by_side(clips, out / path, VideoSpec().fps)
    return (path if frames else None), frames


CSS = """
body{font-family:system-ui,-apple-system,Segoe UI,Helvetica,Arial,sans-serif;margin:24px auto;max-width:1200px;
color:#222;padding:0 16px}
h1{font-size:1.6em;margin-bottom:0}.sub{color:#666;margin-top:4px}
table{border-collapse:collapse;margin:12px 0;font-size:.92em}th,td{border:1px solid #ddd;padding:5px 8px;
text-align:right}th{background:#f4f4f6}td.l,th.l{text-align:left}
.swatch{display:inline-block;width:10px;height:10px;border-radius:2px;margin-right:6px}
.ok{color:#1a7f37;font-weight:600}.bad{color:#c62828;font-weight:600}
.grid{display:grid;grid-template-columns:repeat(auto-fill,minmax(360px,1fr));gap:12px}
figure{margin:0;border:1px solid #eee;padding:8px;border-radius:6px}figcaption{font-size:.85em;color:#555}
img{max-width:100%}.answer{font-size:1.08em;line-height:1.5;max-width:60em}
figure.lead{border:none;padding:0}figure.lead img{max-width:100%;width:900px}
ul.why{margin:2px 0 6px 18px;padding:0;font-size:.85em;color:#555}
video{max-width:100%;background:#000}.world td{vertical-align:top}
"""


def _world_media(out: Path, world: World, rows: Sequence[dict], robot: RobotSpec, planners: Sequence[str],
                 video: bool) -> tuple[str, str | None]:
    """A world's trajectory plot and side-by-side video (each world's apart: they are made in parallel)."""
    plot = _world_plot(out, world, rows, robot, planners)
    existing = f"videos/{_slug(world)}__all_planners.webm"
    if not video:  # a run without video keeps the videos earlier runs made
        return plot, existing if (out / existing).is_file() else None
    try:
        sbs, _ = _side_by_side(out, world, rows, planners)
    except Exception as exc:  # noqa: BLE001 - one broken clip must not cost the whole report
        print(f"report: no side-by-side video for {world.name}: {exc}", file=sys.stderr)
        sbs = None
    return plot, sbs


def _world_media_all(out: Path, worlds: Sequence[World], by_world: dict[str, list[dict]], robot: RobotSpec,
                     planners: Sequence[str], video: bool, workers: int) -> list[tuple[str, str | None]]:
    calls = [(out, w, by_world.get(w.content_sha256, []), robot, list(planners), video) for w in worlds]
    if workers <= 1 or len(calls) <= 1 or not video:
        return [_world_media(*c) for c in calls]
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    with ProcessPoolExecutor(max_workers=min(workers, len(calls)),
                             mp_context=multiprocessing.get_context("spawn")) as pool:
        return list(pool.map(_world_media, *zip(*calls)))


def write_report(out: Path, db: ResultsDB, keys: Collection[str], worlds: Sequence[World],
                 planners: Sequence[str], robot: RobotSpec, model: str, *, video: bool, workers: int = 1) -> Path:
    """The report on the episodes of `db` whose keys are given (a run's own, in a database that may hold more)."""
    from testbed.reporting import plots

    rows = [r for r in db.rows() if r["key"] in keys]
    by_planner: dict[str, list[dict]] = defaultdict(list)
    by_world: dict[str, list[dict]] = defaultdict(list)
    for r in rows:
        by_planner[r["planner"]].append(r)
        by_world[r["world_sha256"]].append(r)  # two files may share a name; their content cannot
    figures = _plots(out, by_planner, planners)

    summaries = {p: planner_summary(by_planner[p]) for p in planners if by_planner.get(p)}
    shown_metrics = [m for m in SUMMARY_METRICS if any(s["metrics"][m.name] is not None for s in summaries.values())]
    failures = [o for o in OUTCOMES[1:] if any(r["outcome"] == o for r in rows)]  # the columns worth a look
    render_s = sum(r["render_s"] or 0.0 for r in rows)
    frames = sum(int(r["video_frames"] or 0) for r in rows)
    parts = [f"<!doctype html><html lang='en'><head><meta charset='utf-8'><title>Comparison: {html.escape(robot.name)}"
             f"</title><style>{CSS}</style></head><body>",
             "<h1>Reactive potential fields against a global planner</h1>",
             f"<p class='sub'>Robot <b>{html.escape(robot.name)}</b>, model <b>{html.escape(model)}</b>, "
             f"{len(worlds)} worlds, {len(planners)} planners, {len(rows)} episodes. "
             f"{html.escape(_versions_line(rows))}</p>"]
    groups = grouped(rows, worlds)
    if groups:
        answer_figure(out / "plots" / "answer.png", groups, planners)
        parts += ["<h2>The answer</h2>",
                  "<p class='answer'>" + " ".join(html.escape(t) for t in answer_sentences(groups, planners)) + "</p>",
                  "<figure class='lead'><a href='plots/answer.png'><img src='plots/answer.png' "
                  "alt='Success rate per planner and suite, with 95% intervals'></a><figcaption>Success rate per "
                  "planner for each suite of worlds in this run, with 95% Wilson intervals"
                  + (", and the mean BARN score beside the published DWA baseline" if "BARN" in groups else "")
                  + ".</figcaption></figure>"]
    parts += ["<h2>Summary per planner</h2><table><tr><th class='l'>planner</th><th>success</th><th>95% interval</th>"
             + "".join(f"<th>{o}</th>" for o in failures)
             + "".join(f"<th>{html.escape(m.report)}</th>" for m in shown_metrics) + "</tr>"]
    for p in planners:
        if not by_planner.get(p):
            continue
        s = summaries[p]
        parts.append(
            f"<tr><td class='l'><span class='swatch' style='background:{plots.colour(p)}'></span>{html.escape(p)}</td>"
            f"<td>{s['successes']}/{s['episodes']} ({100 * s['rate']:.0f}%)</td>"
            f"<td>{100 * s['wilson'][0]:.0f}–{100 * s['wilson'][1]:.0f}%</td>"
            + "".join(f"<td>{s['counts'].get(o, 0)}</td>" for o in failures)
            + "".join(f"<td>{_fmt(s['metrics'][m.name], 3)}</td>" for m in shown_metrics) + "</tr>")
    parts.append("</table><p class='sub'>Length ratio: path length over the exact shortest path to the goal disc "
                 "for the robot's footprint radius (successful episodes). SPL: success x optimal / max(path, optimal). "
                 "Planning: time in a planner's one-off global planning (RRT*). "
                 "Step: planner compute per 20 Hz control step.</p>")
    benchmark_of = {w.content_sha256: w.benchmark for w in worlds}
    media = _world_media_all(out, worlds, by_world, robot, planners, video, workers)
    filmed = [(w, sbs) for w, (_, sbs) in zip(worlds, media)
              if sbs and w.benchmark is not None and w.benchmark.name.lower() == "dynabarn"]
    barn_rows: dict[str, list[dict]] = defaultdict(list)
    for r in rows:
        b = benchmark_of.get(r["world_sha256"])
        if b is None or b.name.lower() != "dynabarn":
            barn_rows[r["planner"]].append(r)
    parts.extend(_barn_section(barn_rows, planners))
    parts.extend(_dynabarn_section(rows, benchmark_of, planners, filmed))

    parts.append("<h2>Worlds</h2><table class='world'><tr><th class='l'>world</th><th class='l'>trajectories</th>"
                 "<th class='l'>outcomes</th><th class='l'>videos</th></tr>")
    for world, (plot, sbs) in zip(worlds, media):
        wrows = by_world.get(world.content_sha256, [])
        outcome_cells = []
        for p in planners:
            pr = [r for r in wrows if r["planner"] == p]
            if not pr:
                continue
            good = sum(r["success"] for r in pr)
            others = Counter(r["outcome"] for r in pr if not r["success"])
            cls = "ok" if good == len(pr) else "bad"
            failed = sorted((r for r in pr if not r["success"]), key=lambda r: r["seed"])
            why = "".join(f"<li>seed {r['seed']}: {html.escape(failure_words(r, world))}</li>" for r in failed[:4])
            if world.movers:  # when and where a mover was met, in the first seed's episode
                met = mover_meeting(min(pr, key=lambda r: r["seed"]), world)
                why += f"<li>seed {min(r['seed'] for r in pr)}: {html.escape(met)}</li>" if met else ""
            if len(failed) > 4:
                why += f"<li>and {len(failed) - 4} more</li>"
            outcome_cells.append(f"<div><span class='swatch' style='background:{plots.colour(p)}'></span>"
                                 f"{html.escape(p)}: <span class='{cls}'>{good}/{len(pr)}</span> "
                                 + html.escape(", ".join(f"{k} {v}" for k, v in others.items()))
                                 + (f"<ul class='why'>{why}</ul>" if why else "") + "</div>")
        videos = []
        if sbs:
            videos.append(f"<video src='{sbs}' controls muted loop preload='metadata' width='480'></video>"
                          f"<div class='sub'>all planners, seed 0</div>")
        links = [f"<a href='{r['video']}'>{html.escape(r['planner'])} s{r['seed']}</a>" for r in wrows if r["video"]]
        if links:
            videos.append("<div>" + " · ".join(links) + "</div>")
        parts.append(f"<tr><td class='l'><b>{html.escape(world.name)}</b><br><span class='sub'>"
                     f"{html.escape(world.description)}</span></td>"
                     f"<td><a href='{plot}' title='full size'><img src='{plot}' width='480' "
                     f"alt='{html.escape(world.name)}'></a></td>"
                     f"<td class='l'>{''.join(outcome_cells)}</td><td class='l'>{''.join(videos) or '–'}</td></tr>")
    parts.append("</table><h2>Plots</h2><div class='grid'>")
    for path, caption in figures:
        parts.append(f"<figure><img src='{path}' alt='{html.escape(caption)}'><figcaption>{html.escape(caption)}"
                     f"</figcaption></figure>")
    parts.append("</div>")
    if frames:
        parts.append(f"<p class='sub'>Video: {frames} frames rendered offscreen in "
                     f"{render_s:.1f} s ({1000 * render_s / frames:.0f} ms a frame, overlays included).</p>")
    parts.append("<p class='sub'>Data: <code>results.sqlite</code> (one row per episode); "
                 "<code>testbed export DIR --csv FILE</code> writes a CSV, <code>--ompl-log FILE</code> OMPL "
                 "benchmark logs (Planner Arena); <code>testbed.results.load_results(DIR)</code> reads it as a "
                 "pandas DataFrame.</p></body></html>")
    index = out / "index.html"
    tmp = out / ".index.html.tmp"
    tmp.write_text("\n".join(parts))
    tmp.replace(index)
    return index
