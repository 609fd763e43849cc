"""The top of the report: which planner wins where, and by how much, from the data alone.

One figure (success rate with its 95% Wilson interval per planner, for each suite of worlds in the
run; beside it the mean BARN score where there is one) and a few sentences: the best planner, the
biggest difference between two planners, and how the reactive method fails. Also, per failed
episode, what happened in words (`failure_words`).
"""

from __future__ import annotations

import math
from collections import Counter, defaultdict
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from planners.geometry import signed_distance
from testbed.evaluation.metrics import wilson_interval
from testbed.scenario import dynabarn
from testbed.scenario.library import PAPER_SCENES
from testbed.scenario.shapes import shapes_at, world_shapes
from testbed.scenario.world import World

# The benchmark's published baseline on its test split (its README, a line of 2022-04-05): ROS move_base with the
# DWA local planner on a laser-only costmap, in Gazebo, 10 runs per world. Its score was made under the 2022 rule
# (lower clip 4x the optimal time), so it is set beside `barn_score_2022` only, never beside `barn_score`.
BARN_PUBLISHED_DWA = {"success": 0.880, "collision": 0.048, "timeout": 0.072, "time_s": 33.47,
                      "barn_score_2022": 0.1693}
REACTIVE_METHOD = "apf-tangential"  # the paper's method: the sentence on failures is about it when it ran
DYNABARN_SUITES = tuple(f"DynaBARN {level}" for level in dynabarn.CLASSES)
SUITE_ORDER = ("paper scenes", "BARN", "other worlds", "moving worlds", *DYNABARN_SUITES)
MOVING_SUITES = ("moving worlds", *DYNABARN_SUITES)


def suite_of(world: World) -> str:
    benchmark = world.benchmark.name.lower() if world.benchmark is not None else ""
    if benchmark == "dynabarn" and world.benchmark is not None:
        return f"DynaBARN {dynabarn.difficulty(world.benchmark.index)}"
    if world.movers:
        return "moving worlds"
    if benchmark == "barn":
        return "BARN"
    if world.name in PAPER_SCENES:
        return "paper scenes"
    return "other worlds"


def _rate(rows: Sequence[dict[str, Any]]) -> tuple[int, int, float, float, float]:
    n = len(rows)
    k = sum(bool(r["success"]) for r in rows)
    low, high = wilson_interval(k, n)
    return k, n, (k / n if n else 0.0), low, high


def grouped(rows: Sequence[dict[str, Any]], worlds: Sequence[World]) -> dict[str, dict[str, list[dict]]]:
    """suite -> planner -> rows, suites in SUITE_ORDER."""
    suite_by_sha = {w.content_sha256: suite_of(w) for w in worlds}
    groups: dict[str, dict[str, list[dict]]] = defaultdict(lambda: defaultdict(list))
    for r in rows:
        groups[suite_by_sha.get(r["world_sha256"], "other worlds")][r["planner"]].append(r)
    return {s: dict(groups[s]) for s in SUITE_ORDER if s in groups}


def answer_figure(path: Path, groups: dict[str, dict[str, list[dict]]], planners: Sequence[str]) -> None:
    from testbed.reporting import plots

    barn = {p: [r for r in groups.get("BARN", {}).get(p, []) if r.get("barn_score") is not None] for p in planners}
    with_score = any(barn.values())
    fig, axes = plots.subplots(1, 2 if with_score else 1, 14 if with_score else 8, 0.9 + 0.42 * len(planners)
                               * len(groups) + 0.3 * len(groups))
    if with_score:
        fig.subplots_adjust(wspace=0.55)  # room for the second panel's planner names
    ax = axes[0, 0]
    labels, y = [], 0.0
    for suite, by_planner in groups.items():
        for p in planners:
            if p not in by_planner:
                continue
            k, n, rate, low, high = _rate(by_planner[p])
            ax.barh(y, rate, color=plots.colour(p), height=0.8)
            ax.errorbar(rate, y, xerr=[[max(rate - low, 0.0)], [max(high - rate, 0.0)]], color="k", capsize=4, lw=1.2)
            ax.text(0.01, y, f" {k}/{n}", va="center", ha="left", fontsize=9, color="white", fontweight="bold")
            labels.append((y, f"{p} ({suite})" if len(groups) > 1 else p))
            y += 1
        y += 0.6
    ax.set_yticks([t for t, _ in labels], [label for _, label in labels], fontsize=9)
    ax.invert_yaxis()
    ax.set_xlim(0, 1.0)
    ax.set_xlabel("success rate (bars: 95% Wilson interval)")
    if len(groups) == 1:
        ax.set_title(next(iter(groups)), fontsize=10)
    ax.grid(axis="x", alpha=0.3)
    if with_score:
        ax2 = axes[0, 1]
        names = [p for p in planners if barn[p]]
        colours = [plots.colour(p) for p in names]
        rows = np.arange(len(names))
        for column, offset, alpha in (("barn_score_2022", -0.19, 1.0), ("barn_score", 0.19, 0.4)):
            means = [_mean_of(barn[p], column) or 0.0 for p in names]
            ax2.barh(rows + offset, means, color=colours, alpha=alpha, height=0.36)
        reference = BARN_PUBLISHED_DWA["barn_score_2022"]
        ax2.axvline(reference, color="k", ls="--", lw=1)
        ax2.text(reference, -0.65, " published DWA, 2022 rule (Gazebo)", fontsize=8, va="bottom")
        ax2.set_yticks(rows, names, fontsize=9)
        ax2.invert_yaxis()
        ax2.set_xlim(0, 0.5)
        ax2.set_xlabel("mean BARN score (solid: 2022 rule, as the published DWA; light: current rule)")
        from matplotlib.patches import Patch

        ax2.legend(handles=[Patch(color="0.35", label="2022 rule (4x; at most 0.25)"),
                            Patch(color="0.35", alpha=0.4, label="current rule (2x; at most 0.5)")],
                   fontsize=8, loc="upper right")
        ax2.grid(axis="x", alpha=0.3)
    plots.save(fig, path)


def _suite_phrase(suite: str) -> str:
    if suite in DYNABARN_SUITES:
        return f"DynaBARN's {suite.split()[-1]} worlds"
    return suite if suite == "BARN" else f"the {suite}"


def _percent(x: float) -> str:
    return f"{100 * x:.0f}%"


KNEW_THE_MAP = ("known", "prior")  # map modes in which a planner was given a map before the episode


def map_of(rows: Sequence[dict[str, Any]]) -> str:
    """What a planner's rows say it knew of the obstacles (planners.base.MAP_MODES; "unknown" for old rows)."""
    modes = {r.get("map") or "unknown" for r in rows}
    return modes.pop() if len(modes) == 1 else "mixed"


def answer_sentences(groups: dict[str, dict[str, list[dict]]], planners: Sequence[str]) -> list[str]:
    """Per suite: the best planner among those that knew the map and among those that did not (like with like),
    the price of not knowing it, and the biggest difference; then where the reactive method fails."""
    sentences = []
    for suite, by_planner in groups.items():
        rates = {p: _rate(by_planner[p]) for p in planners if p in by_planner}
        if not rates:
            continue
        knew = [p for p in rates if map_of(by_planner[p]) in KNEW_THE_MAP]
        blind = [p for p in rates if p not in knew]
        parts: list[str] = []
        for members, label in ((knew, "given the true map"), (blind, "with only what the lidar has shown")):
            if members:
                parts.append(_best_of(suite, {p: rates[p] for p in members}, by_planner, label, lead=not parts))
        text = "; ".join(parts)
        best_knew = best_blind = None
        if knew and blind:
            best_knew = max(knew, key=lambda p: (rates[p][2], rates[p][3]))
            best_blind = max(blind, key=lambda p: (rates[p][2], rates[p][3]))
            text += (f". The price of not knowing the map: {_percent(rates[best_knew][2] - rates[best_blind][2])} "
                     f"points of success between the best of each group ({best_knew} against {best_blind})")
            if suite == "BARN":
                known_score = _mean_of(by_planner[best_knew], "barn_score_2022")
                blind_score = _mean_of(by_planner[best_blind], "barn_score_2022")
                if known_score is not None and blind_score is not None:
                    text += f" and {known_score - blind_score:.3f} of mean BARN score (2022 rule)"
        best = max(rates, key=lambda p: (rates[p][2], rates[p][3]))
        worst = min(rates, key=lambda p: (rates[p][2], rates[p][4]))
        if worst != best and (best, worst) != (best_knew, best_blind):
            k, n, rate, low, high = rates[best]
            wk, wn, wrate, wlow, whigh = rates[worst]
            apart = ("the intervals do not overlap" if whigh < low else
                     "the intervals overlap, so the runs do not yet tell them apart")
            text += (f". The biggest difference is {best} against {worst}: {_percent(rate - wrate)} points "
                     f"({wk} of {wn} for {worst}; {apart})")
        if suite in MOVING_SUITES:
            text += ". " + _motion_clause({p: by_planner[p] for p in rates})
        sentences.append(text + ".")
    reactive = [r for by_planner in groups.values() for r in by_planner.get(REACTIVE_METHOD, [])]
    failed = [r for r in reactive if not r["success"]]
    if reactive:
        if failed:
            how = Counter(r["outcome"] for r in failed)
            worlds = Counter(r["world"] for r in failed).most_common(3)
            repeated = worlds[0][1] > 1
            sentences.append(
                f"The paper's method ({REACTIVE_METHOD}) fails {len(failed)} of {len(reactive)} episodes: "
                + ", ".join(f"{count} {outcome}" for outcome, count in how.most_common())
                + ("; most often on " + ", ".join(f"{w} ({c} times)" for w, c in worlds) if repeated
                   else "; for example on " + ", ".join(w for w, _ in worlds)) + ".")
        else:
            sentences.append(f"The paper's method ({REACTIVE_METHOD}) reaches the goal in all {len(reactive)} "
                             "episodes.")
    return sentences


def _best_of(suite: str, rates: dict[str, tuple[int, int, float, float, float]],
             by_planner: dict[str, list[dict]], label: str, lead: bool) -> str:
    best = max(rates, key=lambda p: (rates[p][2], rates[p][3]))
    k, n, rate, low, high = rates[best]
    text = (f"On {_suite_phrase(suite)}, {label}, {best} reaches the goal most often" if lead else
            f"{label}, {best} does best") + (f": {k} of {n} episodes ({_percent(rate)}, 95% interval "
                                              f"{_percent(low)}–{_percent(high)})")
    if suite == "BARN":
        text += _barn_score_clause({p: by_planner[p] for p in rates})
    return text


def passive_hits(rows: Sequence[dict[str, Any]]) -> int | None:
    """Collisions by a mover with the robot standing still or moving away; None where a row is from before the
    column (`collision_robot_motion`) and so not known."""
    motions = [r.get("collision_robot_motion") for r in rows
               if r["outcome"] == "collision" and r.get("collision_by") == "obstacle"]
    if None in motions:
        return None
    return sum(m in ("still", "away") for m in motions)


def _motion_clause(by_planner: dict[str, list[dict]]) -> str:
    """Among movers: collisions split by who moved into whom, and the time spent within 0.2 m of a mover."""
    parts = []
    for p, rows in by_planner.items():
        hits = Counter(r.get("collision_by") for r in rows if r["outcome"] == "collision")
        giving_way = passive_hits(rows)
        passive = (f" ({giving_way} with the robot still or moving away)"
                   if giving_way is not None and hits.get("obstacle") else "")
        danger = _mean_of(rows, "time_in_danger")
        parts.append(f"{p} {hits.get('robot', 0)} by the robot and {hits.get('obstacle', 0)} by a mover{passive}"
                     + (f", {_percent(danger)} of its time in danger" if danger is not None else ""))
    return "Collisions (who moved into whom): " + "; ".join(parts)


def mover_meeting(row: dict[str, Any], world: World) -> str:
    """Where obstacles move: when and where the robot came closest to a mover, and how close (empty otherwise)."""
    trajectory = np.asarray(row.get("trajectory"))
    if not world.movers or trajectory.ndim != 2 or len(trajectory) == 0:
        return ""
    shapes = world_shapes(world)
    best = (math.inf, 0.0, 0.0, 0.0)
    for t, x, y in trajectory[:, :3]:
        placed = shapes_at(world, float(t), shapes)
        gap = min(float(signed_distance(placed[i], np.array([x, y]))) for i in world.movers)
        if gap < best[0]:
            best = (gap, float(t), float(x), float(y))
    gap, t, x, y = best
    return f"closest to a mover at t={t:.1f} s at ({x:.1f}, {y:.1f}): the robot's centre {gap:.2f} m from its surface"


def _mean_of(rows: Sequence[dict[str, Any]], column: str) -> float | None:
    values = [r[column] for r in rows if r.get(column) is not None]
    return float(np.mean(values)) if values else None


def _barn_score_clause(by_planner: dict[str, list[dict]]) -> str:
    """The best mean BARN score, under the rule of the published baseline (2022) it is set beside, and the current."""
    scores = {p: _mean_of(rows, "barn_score_2022") for p, rows in by_planner.items()}
    scored = [p for p, v in scores.items() if v is not None]
    if not scored:
        return ""
    top = max(scored, key=lambda p: (scores[p], _mean_of(by_planner[p], "barn_score") or 0.0))
    current = _mean_of(by_planner[top], "barn_score")
    reference = BARN_PUBLISHED_DWA["barn_score_2022"]
    return (f"; the best mean BARN score is {top}'s, {scores[top]:.3f} under the benchmark's 2022 rule (time clipped "
            f"to at least 4x the optimal time), the rule of the published DWA baseline's {reference:.3f} (ROS in "
            f"Gazebo)" + (f", and {current:.3f} under the current rule (2x)" if current is not None else ""))


def failure_words(row: dict[str, Any], world: World) -> str:
    """What happened to a failed episode, in words: how it ended, where and when."""
    trajectory = np.asarray(row.get("trajectory"))
    outcome = row["outcome"]
    if trajectory.ndim != 2 or len(trajectory) == 0:
        return f"{outcome}: {row.get('message') or 'before the first step'}"
    t, x, y = (float(v) for v in trajectory[-1, :3])
    to_goal = math.dist((x, y), world.goal)
    where = f"at ({x:.1f}, {y:.1f}), {to_goal:.1f} m from the goal"
    if outcome == "collision":
        by = {"robot": ", the robot moving into it", "obstacle": ", a mover moving into the robot"}.get(
            row.get("collision_by") or "", "")
        if row.get("collision_by") == "obstacle" and row.get("collision_robot_motion") in ("still", "away"):
            by += {"still": " standing still", "away": " moving away from it"}[row["collision_robot_motion"]]
        return f"collision at t={t:.1f} s {where}{by}"
    if outcome == "stuck":
        return f"stuck {where} (no progress towards the goal; stopped at t={t:.1f} s)"
    if outcome == "timeout":
        return f"out of time after {t:.0f} s, {where}"
    if outcome == "out_of_bounds":
        return f"left the world at t={t:.1f} s at ({x:.1f}, {y:.1f})"
    return f"{outcome} at t={t:.1f} s: {row.get('message') or 'no message'}"
