"""Matplotlib (Agg) drawing of worlds and trajectories, shared by the reports."""

from __future__ import annotations

import hashlib
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")  # headless: never opens a window
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.collections import PatchCollection  # noqa: E402
from matplotlib.patches import Circle as CirclePatch  # noqa: E402
from matplotlib.patches import Polygon  # noqa: E402

from planners.geometry import GrownShape  # noqa: E402
from testbed.scenario.motion import traced  # noqa: E402
from testbed.scenario.shapes import static_shapes, world_shapes  # noqa: E402
from testbed.scenario.world import World  # noqa: E402

PLANNER_COLOURS = {"apf": "tab:red", "apf-improved": "tab:orange", "apf-tangential": "tab:blue",
                   "rrtstar": "tab:green", "apf-guided": "tab:purple", "dwa": "tab:brown", "shortest": "tab:gray"}
OTHER_COLOURS = ("tab:cyan", "tab:pink", "tab:olive", "navy", "darkgoldenrod", "teal")


def colour(planner: str) -> str:
    """A planner's colour; variants (`NAME@P=V`) and plugins get one of OTHER_COLOURS by their name."""
    if planner in PLANNER_COLOURS:
        return PLANNER_COLOURS[planner]
    return OTHER_COLOURS[int(hashlib.sha256(planner.encode()).hexdigest(), 16) % len(OTHER_COLOURS)]


def draw_world(ax: Any, world: World, robot_radius_m: float | None = None) -> None:
    """Obstacles (filled), their growth by the robot's radius (dashed), start, goal, bounds; movers faintly, their
    paths over the episode and where they start."""
    moving = set(world.movers)
    for i in sorted(moving):
        motion = world.motions[i]
        assert motion is not None
        for piece in traced(motion, 0.0, world.time_limit_s):
            ax.plot(piece[:, 0], piece[:, 1], color="tab:purple", alpha=0.25, lw=0.8, zorder=1)
    if moving:
        starts = [Polygon(s.outline(), closed=True) for i, s in enumerate(world_shapes(world)) if i in moving]
        ax.add_collection(PatchCollection(starts, color="tab:purple", alpha=0.3, zorder=2))
    shapes = static_shapes(world)  # one collection each: hundreds of obstacles draw in one call
    ax.add_collection(PatchCollection([Polygon(s.outline(), closed=True) for s in shapes], color="0.35", zorder=2))
    if robot_radius_m:
        grown = [Polygon(GrownShape(s, robot_radius_m).outline(), closed=True) for s in shapes]
        ax.add_collection(PatchCollection(grown, facecolor="none", edgecolor="0.5", linestyle="--", linewidth=0.7,
                                          zorder=2))
    ax.plot(*world.start, marker="o", color="k", ms=6, zorder=5)
    ax.plot(*world.goal, marker="*", color="gold", mec="k", ms=14, zorder=5)
    ax.add_patch(CirclePatch(world.goal, world.goal_tolerance, fill=False, color="goldenrod", lw=0.8, zorder=4))
    xmin, ymin, xmax, ymax = world.bounds
    ax.set_xlim(xmin, xmax)
    ax.set_ylim(ymin, ymax)
    ax.set_aspect("equal")
    ax.grid(alpha=0.25)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")


def episode_plot(path: Path, world: World, robot_radius_m: float, result: Any, optimum: Any) -> None:
    """One episode's trajectory over the map, with the optimum (the exact shortest path for the robot's
    disc, which the length ratio divides by) and any global path the planner made."""
    fig, ax = figure(7, 6)
    draw_world(ax, world, robot_radius_m)
    if len(optimum.waypoints) > 1:
        ax.plot(optimum.waypoints[:, 0], optimum.waypoints[:, 1], color="0.15", lw=1.0, ls="--", zorder=3,
                label=f"optimum ({optimum.length_m:.2f} m, disc {robot_radius_m:.2f} m)")
    if len(result.global_path) > 1:
        ax.plot(result.global_path[:, 0], result.global_path[:, 1], color="tab:green", lw=1.0, ls="-.", zorder=3,
                label="the planner's global path")
    trajectory = result.trajectory
    if len(trajectory) > 1:
        length = result.metrics.get("path_length_m")
        ax.plot(trajectory[:, 1], trajectory[:, 2], color=colour(result.planner), lw=1.8, zorder=4,
                label=f"{result.planner}" + (f" ({length:.2f} m)" if length is not None else ""))
        if not result.success:
            ax.plot(trajectory[-1, 1], trajectory[-1, 2], "x", color="tab:red", ms=11, mew=2.5, zorder=6,
                    label=f"{result.outcome} at t={trajectory[-1, 0]:.1f} s")
    ax.legend(fontsize=8, loc="best")
    ax.set_title(f"{world.name} / {result.planner} / {result.robot} / seed {result.seed}: {result.outcome}",
                 fontsize=10)
    save(fig, path)


def save(fig: Any, path: Path) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)


def figure(width: float = 7.0, height: float = 5.0) -> tuple[Any, Any]:
    return plt.subplots(figsize=(width, height))


def subplots(rows: int, cols: int, width: float, height: float) -> tuple[Any, Any]:
    return plt.subplots(rows, cols, figsize=(width, height), squeeze=False)
