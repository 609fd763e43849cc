"""`testbed reproduce`: the paper's claims, scene by scene, checked in both models.

Writes `index.md` (each claim and whether this reproduction confirms it), per-scene path
figures, the GNRON potential with its force field, a force decomposition, and tables.
Verdicts are computed from the runs, never written in advance.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from planners.apf import ApfParams, ImprovedParams, TangentialParams
from planners.field import field_terms, potential, tangential_rep1
from planners.geometry import nearest_point, signed_distance
from planners.params import params_dict
from testbed.evaluation.metrics import METRICS
from testbed.evaluation.result import EpisodeResult
from testbed.scenario.library import PAPER_SCENES, bundled_worlds
from testbed.scenario.robots import get_robot
from testbed.scenario.shapes import world_shapes
from testbed.scenario.world import World, load_world

SCENES = PAPER_SCENES
PLANNERS = ("apf", "apf-improved", "apf-tangential")
MODELS = ("pointmass", "pybullet")
PAPER_GAINS = ("k=100", "eta=5")  # the paper's comparative experiment (Fig. 6/7)
CHOICE_VARIANTS = ("tie_rule=ccw", "turn_when=opposing", "safety_distance_m=0.3")  # the other readings
RAW = ("safety=off",)  # the paper's methods as written: no safety layer choosing the speed


def _result(row: dict) -> EpisodeResult:
    """A stored row as the EpisodeResult it was made from (arrays in float32, as stored)."""
    return EpisodeResult(world=row["world"], planner=row["planner"], robot=row["robot"], seed=row["seed"],
                         model=row["model"], map=row.get("map") or "unknown", outcome=row["outcome"], success=bool(row["success"]),
                         message=row["message"] or "", metrics={m.name: row.get(m.name) for m in METRICS},
                         params=row["params"], planner_stats=row["planner_stats"], trajectory=row["trajectory"],
                         global_path=row["global_path"])


@dataclass
class Cell:
    """All runs of one scene, planner, model and parameter set."""

    scene: str
    planner: str
    model: str
    variant: str  # 'defaults' or 'paper gains'
    results: list[EpisodeResult]

    @property
    def successes(self) -> int:
        return sum(r.success for r in self.results)

    @property
    def all_succeed(self) -> bool:
        return self.successes == len(self.results)

    @property
    def none_succeed(self) -> bool:
        return self.successes == 0

    def mean(self, key: str, successful_only: bool = False) -> float | None:
        values = [r.metrics[key] for r in self.results if (r.success or not successful_only)]
        values = [v for v in values if v is not None and math.isfinite(v)]
        return float(np.mean(values)) if values else None


def _fmt(value: float | None, digits: int = 2) -> str:
    return "-" if value is None else f"{value:.{digits}f}"


class Reproduction:
    def __init__(self, out: Path, robot: str, seeds: int, log: Callable[[str], None] = print) -> None:
        self.out = out
        self.robot = get_robot(robot)
        self.seeds = seeds
        self.log = log
        self.worlds: dict[str, World] = {s: load_world(bundled_worlds()[s]) for s in SCENES}
        self.cells: dict[tuple[str, str, str, str], Cell] = {}
        self.field_minimum: dict[float, float] = {}  # n -> metres short of the goal, from _field_figure
        self.decomposition: list[tuple[int, np.ndarray, dict[str, float]]] = []  # from _decomposition_figure

    # --- running ------------------------------------------------------------------------

    def jobs(self) -> list[tuple[str, str, str, str, tuple[str, ...]]]:
        jobs: list[tuple[str, str, str, str, tuple[str, ...]]] = [(s, p, m, "defaults", ()) for s in SCENES for p in PLANNERS for m in MODELS]
        jobs += [("fig67", p, m, "paper gains", PAPER_GAINS) for p in PLANNERS for m in MODELS]
        jobs += [(s, "apf-tangential", m, variant, (variant,)) for variant in CHOICE_VARIANTS
                 for s in SCENES for m in MODELS]
        return jobs

    def run(self, workers: int = 1, progress_stream: Any = None) -> int:
        """Every episode through compare's pool (a crashed episode is an error row, not a lost run) into
        `out/results.sqlite`, so a run stopped part way resumes there. Returns the episodes run now."""
        from testbed.experiments.compare import Progress, run_suite
        from testbed.experiments.jobs import make_jobs
        from testbed.results.store import ResultsDB, folder_lock

        jobs = self.jobs()
        episodes: dict[tuple[str, str, str, str], list[Any]] = {}
        for scene, planner, model, variant, params in jobs:
            seeds = range(1) if model == "pointmass" else range(self.seeds)  # the particle has no noise
            episodes[(scene, planner, model, variant)] = make_jobs(
                [self.worlds[scene]], [planner], {planner: (*RAW, *params)}, self.robot.name, seeds, model,
                self.out, "none")
        every = list({j.key: j for cell in episodes.values() for j in cell}.values())
        self.out.mkdir(parents=True, exist_ok=True)
        with folder_lock(self.out), ResultsDB(self.out / "results.sqlite") as db:
            before = len(db.keys() & {j.key for j in every})
            self.log(f"{len(every)} episodes, {before} already in {self.out / 'results.sqlite'}; {workers} workers")
            ran = run_suite(every, db, workers=workers, progress=Progress(len(every) - before, progress_stream))
            rows = {r["key"]: r for r in db.rows()}
        for n, (scene, planner, model, variant, _) in enumerate(jobs, 1):
            mine = [_result(rows[j.key]) for j in episodes[(scene, planner, model, variant)]]
            cell = Cell(scene, planner, model, variant, mine)
            self.cells[(scene, planner, model, variant)] = cell
            self.log(f"[{n}/{len(jobs)}] {scene} {planner} {model} {variant}: "
                     f"{cell.successes}/{len(mine)} reached the goal ({', '.join(r.outcome for r in mine)})")
        return len(ran)

    def cell(self, scene: str, planner: str, model: str, variant: str = "defaults") -> Cell:
        return self.cells[(scene, planner, model, variant)]

    # --- figures ------------------------------------------------------------------------

    def figures(self) -> None:
        from testbed.reporting import plots

        for scene in SCENES:
            fig, ax = plots.figure()
            plots.draw_world(ax, self.worlds[scene], self.robot.footprint_radius_m)
            for planner in PLANNERS:
                for model, style in (("pointmass", "-"), ("pybullet", "--")):
                    r = self.cell(scene, planner, model).results[0]
                    xy = r.trajectory[:, 1:3]
                    ax.plot(xy[:, 0], xy[:, 1], style, color=plots.colour(planner), lw=1.6,
                            label=f"{planner}, {model}: {r.outcome}", zorder=3)
            ax.set_title(f"{scene}: {self.worlds[scene].description[:70]}...", fontsize=8)
            ax.legend(fontsize=7, loc="best")
            plots.save(fig, self.out / f"paths_{scene}.png")
        self._field_figure("fig1a")
        self._decomposition_figure("fig1b")

    def _field_figure(self, scene: str) -> None:
        """U as contours with the force as arrows, classic against improved (GNRON)."""
        from testbed.reporting import plots

        world = self.worlds[scene]
        shapes = world_shapes(world)
        goal = np.asarray(world.goal)
        radius = self.robot.footprint_radius_m
        defaults = ImprovedParams()
        xs = np.linspace(goal[0] - 3.0, goal[0] + 1.0, 161)
        ys = np.linspace(-1.5, 1.5, 121)
        fig, axes = plots.subplots(1, 2, 13, 5)
        for ax, (label, n) in zip(axes[0], (("classic (n = 0)", 0.0), (f"improved (n = {defaults.n:g})", defaults.n))):
            kw = dict(k=defaults.k, eta=defaults.eta, rho_0_m=defaults.rho_0_m, n=n, robot_radius_m=radius,
                      min_rho_m=defaults.min_rho_m)
            U = np.full((len(ys), len(xs)), np.nan)
            for i, y in enumerate(ys):
                for j, x in enumerate(xs):
                    p = np.array([x, y])
                    if min(float(s_d) for s_d in (signed_distance(s, p) for s in shapes)) > radius:
                        pts = np.array([nearest_point(s, p) for s in shapes])
                        U[i, j] = potential(p, goal, pts, **kw)
            on_line = U[len(ys) // 2]
            best = int(np.nanargmin(on_line))
            ax.contourf(xs, ys, np.log10(U + 1e-3), levels=30, cmap="viridis")
            ax.contour(xs, ys, np.log10(U + 1e-3), levels=30, colors="k", linewidths=0.2)
            qx, qy = np.meshgrid(xs[::10], ys[::10])
            fx, fy = np.zeros_like(qx), np.zeros_like(qy)
            for idx in np.ndindex(qx.shape):
                p = np.array([qx[idx], qy[idx]])
                if np.isfinite(U[::10, ::10][idx]):
                    pts = np.array([nearest_point(s, p) for s in shapes])
                    f = field_terms(p, goal, pts, **kw).total()
                    fx[idx], fy[idx] = f / (np.linalg.norm(f) + 1e-12)
            ax.quiver(qx, qy, fx, fy, color="white", scale=30, width=0.003)
            plots.draw_world(ax, world, radius)
            ax.set_xlim(xs[0], xs[-1])
            ax.set_ylim(ys[0], ys[-1])
            ax.plot(xs[best], 0.0, "rx", ms=12, mew=3, zorder=6)
            ax.set_title(f"{label}: log10 U; minimum on the line at x = {xs[best]:.2f} "
                         f"({goal[0] - xs[best]:.2f} m short of the goal)", fontsize=9)
            self.field_minimum[n] = float(goal[0] - xs[best])
        plots.save(fig, self.out / f"field_{scene}.png")

    def _decomposition_figure(self, scene: str) -> None:
        """F_att, F_rep1 before and after the tangential turn, and F_rep2, along a path."""
        from testbed.reporting import plots

        world = self.worlds[scene]
        shapes = world_shapes(world)
        p = TangentialParams()
        radius = self.robot.footprint_radius_m
        path = self.cell(scene, "apf-tangential", "pointmass").results[0].trajectory[:, 1:3]
        goal = np.asarray(world.goal)
        fig, ax = plots.figure(9, 5)
        plots.draw_world(ax, world, radius)
        ax.plot(path[:, 0], path[:, 1], color=plots.colour("apf-tangential"), lw=1.5)
        rows = []
        chosen = [i for i in range(len(path)) if _active(path[i], shapes, radius, p.rho_0_m)][::6][:5]
        for i in chosen:
            x = path[i]
            pts = np.array([nearest_point(s, x) for s in shapes])
            terms = field_terms(x, goal, pts, k=p.k, eta=p.eta, rho_0_m=p.rho_0_m, n=p.n, robot_radius_m=radius,
                                min_rho_m=p.min_rho_m)
            turned, _ = tangential_rep1(terms, turn_when=p.turn_when, tie_rule="ccw", previous_sides=None,
                                        hysteresis=p.hysteresis, safety_distance_m=p.safety_distance_m)
            vectors = {"F_att": terms.attraction, "F_rep1 radial": terms.rep1.sum(0),
                       "F_rep1 tangential": turned.sum(0), "F_rep2": terms.rep2.sum(0)}
            scale = max(np.linalg.norm(v) for v in vectors.values())
            for (name, v), c in zip(vectors.items(), ("tab:green", "tab:red", "tab:blue", "tab:purple")):
                ax.arrow(*x, *(1.2 * v / scale), color=c, width=0.03, length_includes_head=True, zorder=6,
                         label=name if i == chosen[0] else None)
            rows.append((i, x, {k: float(np.linalg.norm(v)) for k, v in vectors.items()}))
        ax.legend(fontsize=8)
        ax.set_title(f"{scene}: forces along the apf-tangential path (arrows scaled to the largest at each point)",
                     fontsize=9)
        plots.save(fig, self.out / f"forces_{scene}.png")
        self.decomposition = rows

    # --- the report ---------------------------------------------------------------------

    def _choice_sentence(self, variant: str) -> str:
        """How a non-default reading did against the default, over every scene and model (measured)."""
        parts = []
        for model in MODELS:
            default = [self.cell(s, "apf-tangential", model) for s in SCENES]
            other = [self.cell(s, "apf-tangential", model, variant) for s in SCENES]
            parts.append(f"{model}: {sum(c.successes for c in other)}/{sum(len(c.results) for c in other)} goals with "
                         f"`{variant}` against {sum(c.successes for c in default)}/"
                         f"{sum(len(c.results) for c in default)} with the default")
        return "Measured here, " + "; ".join(parts) + "."

    def table(self) -> list[str]:
        head = ("| scene | planner | model | params | success | outcomes | time s | path m | length ratio | "
                "curvature 1/m | turn rad/m | min clearance m |")
        lines = [head, "|" + "---|" * 12]
        for cell in self.cells.values():
            outcomes = ", ".join(sorted({r.outcome for r in cell.results}))
            lines.append(
                f"| {cell.scene} | {cell.planner} | {cell.model} | {cell.variant} | {cell.successes}/{len(cell.results)} | "
                f"{outcomes} | {_fmt(cell.mean('time_s'), 1)} | {_fmt(cell.mean('path_length_m'))} | "
                f"{_fmt(cell.mean('length_ratio', True), 3)} | {_fmt(cell.mean('mean_abs_curvature_per_m', True), 3)} | "
                f"{_fmt(cell.mean('heading_change_rad_per_m', True), 3)} | {_fmt(cell.mean('min_clearance_m'), 3)} |")
        return lines

    def claims(self) -> list[str]:
        out: list[str] = []

        def verdict(ok: bool, partly: bool = False) -> str:
            return "**confirmed**" if ok else ("**partly confirmed**" if partly else "**not confirmed**")

        # 1. GNRON
        gnron = ("fig1a", "fig2")
        for model in MODELS:
            classic_fails = all(self.cell(s, "apf", model).none_succeed for s in gnron)
            improved_ok = all(self.cell(s, "apf-improved", model).all_succeed for s in gnron)
            out.append(f"- *Claim 1 (GNRON, Fig. 1a and Fig. 2): classic APF stops short of a goal that lies near an "
                       f"obstacle; the improved repulsion (times rho_g^n) reaches it.* {model}: "
                       f"{verdict(classic_fails and improved_ok, classic_fails or improved_ok)}. Classic reached the "
                       f"goal in " + "; ".join(f"{s} {self.cell(s, 'apf', model).successes}/"
                                              f"{len(self.cell(s, 'apf', model).results)}" for s in gnron)
                       + ", improved in " + "; ".join(f"{s} {self.cell(s, 'apf-improved', model).successes}/"
                                                     f"{len(self.cell(s, 'apf-improved', model).results)}" for s in gnron)
                       + ". See `paths_fig1a.png`, `paths_fig2.png`.")
        if self.field_minimum:
            out.append(f"  The potential along the robot-goal line (`field_fig1a.png`): the classic field's minimum is "
                       f"{self.field_minimum[0.0]:.2f} m short of the goal, the improved field's "
                       f"{self.field_minimum[ImprovedParams().n]:.2f} m (grid spacing 0.025 m).")
        # 2. improved alone does not fix 1b/1c, tangential does
        for model in MODELS:
            improved_1b = self.cell("fig1b", "apf-improved", model)
            improved_1c = self.cell("fig1c", "apf-improved", model)
            tangential_ok = all(self.cell(s, "apf-tangential", model).all_succeed for s in ("fig1b", "fig1c"))
            classic_fails = all(self.cell(s, "apf", model).none_succeed for s in ("fig1b", "fig1c"))
            out.append(
                f"- *Claim 2 (local minima, Fig. 1b and 1c): classic APF is trapped; the improved field alone does not "
                f"help; turning F_rep1 tangent does.* {model}: classic trapped on both: {'yes' if classic_fails else 'no'} "
                f"(goals: fig1b {self.cell('fig1b', 'apf', model).successes}/{len(self.cell('fig1b', 'apf', model).results)}, "
                f"fig1c {self.cell('fig1c', 'apf', model).successes}/{len(self.cell('fig1c', 'apf', model).results)}); improved alone fails "
                f"on fig1b: {'yes' if improved_1b.none_succeed else 'no'}, on fig1c: "
                f"{'yes' if improved_1c.none_succeed else 'no'}; tangential reaches both: "
                f"{'yes' if tangential_ok else 'no'}. Verdict: "
                f"{verdict(classic_fails and tangential_ok and improved_1b.none_succeed and improved_1c.none_succeed, tangential_ok)}.")
        # 3. Fig 5
        for model in MODELS:
            passed = [s for s in ("fig5a", "fig5b", "fig5c") if self.cell(s, "apf-tangential", model).all_succeed]
            out.append(f"- *Claim 3 (Fig. 5a-c): the method escapes local minima: past one obstacle, through a narrow "
                       f"passage, through a field of many.* {model}: {verdict(len(passed) == 3, bool(passed))}; "
                       + "; ".join(f"{s}: tangential {self.cell(s, 'apf-tangential', model).successes}/"
                                   f"{len(self.cell(s, 'apf-tangential', model).results)}, classic "
                                   f"{self.cell(s, 'apf', model).successes}/{len(self.cell(s, 'apf', model).results)}"
                                   for s in ("fig5a", "fig5b", "fig5c")) + ".")
        # 4. Fig 6/7
        for variant in ("paper gains", "defaults"):
            for model in MODELS:
                classic = self.cell("fig67", "apf", model, variant)
                tangential = self.cell("fig67", "apf-tangential", model, variant)
                reached = tangential.all_succeed
                classic_fails = classic.none_succeed
                shorter = smoother = None
                if classic.successes and tangential.successes:
                    shorter = _less(tangential.mean("path_length_m", True), classic.mean("path_length_m", True))
                    smoother = _less(tangential.mean("heading_change_rad_per_m", True),
                                     classic.mean("heading_change_rad_per_m", True))
                detail = (f"classic {classic.successes}/{len(classic.results)} ({', '.join(r.outcome for r in classic.results)}), "
                          f"tangential {tangential.successes}/{len(tangential.results)}, path "
                          f"{_fmt(tangential.mean('path_length_m', True))} m vs classic {_fmt(classic.mean('path_length_m', True))} m, "
                          f"turning {_fmt(tangential.mean('heading_change_rad_per_m', True), 3)} vs "
                          f"{_fmt(classic.mean('heading_change_rad_per_m', True), 3)} rad/m")
                if classic_fails:
                    ok = reached
                    note = "classic fails and the method reaches the goal" if ok else "the method does not reach the goal"
                else:
                    ok = bool(reached and shorter and smoother)
                    note = ("classic reaches the goal too (the paper says it fails); the method's path is "
                            f"{'shorter' if shorter else 'not shorter'} and {'smoother' if smoother else 'not smoother'}")
                out.append(f"- *Claim 4 (Fig. 6/7): classic APF fails; the improved method reaches the goal on a shorter, "
                           f"smoother path.* {model}, {variant}: {verdict(ok and classic_fails, ok or reached)}: {note}; "
                           f"{detail}. See `paths_fig67.png`.")
        return out

    def write(self) -> Path:
        self.out.mkdir(parents=True, exist_ok=True)
        self.figures()
        lines = ["# Reproduction of *Research of Robot Path Planning Based on Improved Artificial Potential Field*", ""]
        lines += [
            f"Robot: `{self.robot.name}` (footprint radius {self.robot.footprint_radius_m} m). Models: the paper's "
            f"particle (`pointmass`: step 0.2 m, at most 200 iterations, known obstacles grown by the footprint radius; "
            f"one run, it has no noise) and the wheeled robot in PyBullet (`pybullet`: lidar and online estimation, "
            f"{self.seeds} seeds). The verdicts below are computed from these runs by `testbed reproduce`.", "",
            "## Parameters", "",
            f"- `apf`: {_params(ApfParams())}",
            f"- `apf-improved`: {_params(ImprovedParams())}",
            f"- `apf-tangential`: {_params(TangentialParams())}",
            f"- The paper's gains for Fig. 6/7 (`{' '.join(PAPER_GAINS)}`) are run as a second variant on fig67. The "
            "paper gives no `rho_0` or `n`; ours are above.", "",
            "## Open choices, named and defended", "",
            "1. **When to turn** (`turn_when`): `always` inside `rho_0` (default) — the paper defines F_rep1 as tangent, "
            "with no condition; `opposing` turns only obstacles whose radial push makes more than 90 deg with F_att. "
            + self._choice_sentence("turn_when=opposing"),
            "2. **The tie** (`tie_rule`): when robot, obstacle and goal are collinear both tangents make 90 deg. Default "
            "`hysteresis`: an exact tie takes the counter-clockwise tangent (a fixed sense, as the paper's Fig. 4), and "
            "an obstacle then keeps its side until that side opposes attraction by more than `hysteresis` (cosine). In "
            "exact arithmetic (the particle) it is the paper's fixed sense. With a noisy lidar the nearest point jitters "
            "across the robot-goal line and a memoryless rule can flip side from one scan to the next (during "
            "development, before the wheel friction was settled, the Husky chattered in place on fig1b with `ccw`). "
            + self._choice_sentence("tie_rule=ccw"),
            "3. **Safety** (`safety_distance_m`, default 0 = the paper's pure tangent): a purely tangential push has no "
            "component away from the obstacle. What guards clearance here is the growth of every obstacle by the "
            "robot's footprint radius (the paper's own device) and the slow-down of the unicycle law when the heading "
            "error is large; the minimum clearance column below is the measurement. "
            + self._choice_sentence("safety_distance_m=0.3"),
            "",
            "## What is compared with what", "",
            "The paper states its claims in words and figures, without numbers: each verdict below is a comparison "
            "inside this reproduction (the paper's method against classic APF on the same scene, the same robot and "
            "seeds), never a figure of ours set against one of the paper's. Where this reproduction measures "
            "differently from the paper:",
            "- The paper's evidence is its particle simulation. The `pointmass` rows are that model (step 0.2 m, at "
            "most 200 iterations, the true obstacles known and grown by the footprint radius); the `pybullet` rows go "
            "beyond what the paper tested (a wheeled robot, its lidar and online estimation).",
            "- The scenes are reconstructed from the paper's figures, scaled so that the Husky fits (the paper gives "
            "no scale); in Fig. 6/7 the paper gives the start, goal, number of obstacles and gains but not the "
            "obstacles, so their positions and radii are ours (`worlds/fig67.yaml`).",
            "- \"Shorter\" and \"smoother\" are judged as path length and total turning per metre against classic APF "
            "on the same scene, as the paper's Fig. 6 and 7 compare them; the paper calls its path \"optimal\" without "
            "a reference, and our length ratio (against the exact shortest path for the footprint disc) is our own "
            "measure, not a claim of the paper's.",
            "",
            "## Claims", "",
        ]
        lines += self.claims()
        lines += ["", "## The open choices, measured", "",
                  "`apf-tangential` with each other reading, against the default, on every scene (goals reached / runs; "
                  "mean minimum clearance in m).", "",
                  "| scene | model | default | " + " | ".join(CHOICE_VARIANTS) + " |",
                  "|---|---|---|" + "---|" * len(CHOICE_VARIANTS)]
        for scene in SCENES:
            for model in MODELS:
                cells = [self.cell(scene, "apf-tangential", model)] + [
                    self.cell(scene, "apf-tangential", model, v) for v in CHOICE_VARIANTS]
                lines.append(f"| {scene} | {model} | " + " | ".join(
                    f"{c.successes}/{len(c.results)} ({_fmt(c.mean('min_clearance_m'))})" for c in cells) + " |")
        lines += ["", "## Figures", ""]
        lines += [f"- `paths_{s}.png` — the three planners, solid: particle, dashed: PyBullet seed 0." for s in SCENES]
        lines += ["- `field_fig1a.png` — U (log scale) with the force direction, classic against improved; the red "
                  "cross is U's minimum on the robot-goal line.",
                  "- `forces_fig1b.png` — F_att, F_rep1 before and after the turn, and F_rep2 at points along the "
                  "tangential path.", "", "## Force decomposition along the fig1b path (magnitudes)", "",
                  "| step | x | y | F_att | F_rep1 radial | F_rep1 tangential | F_rep2 |", "|---|---|---|---|---|---|---|"]
        for i, x, mags in self.decomposition:
            lines.append(f"| {i} | {x[0]:.2f} | {x[1]:.2f} | " + " | ".join(f"{v:.3g}" for v in mags.values()) + " |")
        lines += ["", "## Table", "", "Means over the runs; length ratio, curvature and turning over successful runs "
                  "only. In the particle model the goal counts as reached within one step (0.2 m), so a ratio can be "
                  "a little below 1.", ""]
        lines += self.table()
        (self.out / "index.md").write_text("\n".join(lines) + "\n")
        (self.out / "results.json").write_text(json.dumps(
            [dict(variant=c.variant, **r.to_dict()) for c in self.cells.values() for r in c.results], indent=1))
        return self.out / "index.md"


def _less(a: float | None, b: float | None) -> bool | None:
    return None if a is None or b is None else a < b


def _active(x: np.ndarray, shapes: Iterable, radius: float, rho_0: float) -> bool:
    return any(float(signed_distance(s, x)) - radius < rho_0 for s in shapes)


def _params(params) -> str:
    return ", ".join(f"`{k}={v}`" for k, v in params_dict(params).items())
