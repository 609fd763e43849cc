"""An orthographic top-down frame drawn exactly with OpenCV: no physics engine, no renderer.

The world's obstacles are drawn from their planar shapes' outlines, so what is drawn is what
planners and metrics use. Movers are drawn where they are at the frame's time, with their last
second as a trail and their velocity as an arrow (half a second's travel); their whole paths
faintly in the static layer; the estimate's moving tracks with their estimated velocities.
Cheap enough to draw every control step at video sizes. With a side panel
(`TopDownView.panel_px`), the panel carries the title, the simulated time, the outcome and a
legend, so nothing is written over the world.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from testbed.scenario.motion import traced
from testbed.scenario.shapes import shapes_at, world_shapes
from testbed.scenario.world import World

BACKGROUND = (250, 250, 248)
PANEL = (236, 238, 242)
TEXT = (25, 25, 30)
OBSTACLE = (90, 90, 100)
GOAL = (215, 160, 0)
ROBOT = (30, 90, 230)
TRAIL = (30, 90, 230)
RAYS = (250, 212, 212)  # faint: the lidar's rays, from the robot to each hit
HITS = (220, 40, 40)
ESTIMATE = (255, 140, 0)
PATH = (40, 160, 60)
CARROT = (200, 0, 200)
MOVER = (120, 60, 160)
MOVER_PATH = (222, 212, 230)  # faint: where the movers go
MOVER_TRAIL_S = 1.0
ARROW_S = 0.5  # a velocity arrow is this long a travel
# The potential field's arrows, in FieldPlanner.overlay()'s row order.
FORCES = (("attraction", (0, 150, 0)), ("radial repulsion", (210, 30, 30)), ("tangential turn", (0, 150, 200)),
          ("resultant", (20, 20, 20)))
MAX_DRAWN_CIRCLE_M = 1.0  # an estimate's circle larger than this is a wall's fallback: its samples are drawn
FAILED = (200, 0, 0)
REACHED = (0, 140, 40)
FONT_SCALE = 0.5  # 14 px capitals: the smallest text drawn
TITLE_SCALE = 0.8  # the time: still 14 px in a side-by-side tile at two thirds of the size
LEGEND = (("robot", ROBOT, "circle"), ("trajectory", TRAIL, "line"), ("lidar ray / hit", HITS, "dot"),
          ("estimated obstacle", ESTIMATE, "ring"), ("global path", PATH, "line"), ("carrot", CARROT, "dot"),
          ("mover, its velocity", MOVER, "arrow"), ("tracked velocity", ESTIMATE, "arrow"),
          *((name, colour, "arrow") for name, colour in FORCES), ("goal", GOAL, "ring"))


@dataclass(frozen=True)
class TopDownView:
    width: int = 640
    height: int = 480
    margin_px: int = 12
    panel_px: int = 0  # > 0: a panel this wide on the right for the text and the legend


class TopDownRenderer:
    """Metres to pixels for one world; the static layer (ground, obstacles, goal, legend) drawn once."""

    def __init__(self, world: World, view: TopDownView = TopDownView()) -> None:
        import cv2

        self.cv2 = cv2
        self.world = world
        self.view = view
        xmin, ymin, xmax, ymax = world.bounds
        map_w = view.width - view.panel_px
        usable_w, usable_h = map_w - 2 * view.margin_px, view.height - 2 * view.margin_px
        self.scale = min(usable_w / (xmax - xmin), usable_h / (ymax - ymin))  # pixels per metre
        self.origin = np.array([
            view.margin_px + (usable_w - self.scale * (xmax - xmin)) / 2 - self.scale * xmin,
            view.margin_px + (usable_h - self.scale * (ymax - ymin)) / 2 + self.scale * ymax,
        ])
        self._legend_top = 0
        self._shapes = world_shapes(world)
        self._movers = set(world.movers)
        self._static = self._draw_static()

    def pixels(self, xy: np.ndarray) -> np.ndarray:
        """World (x, y) in metres to pixel (column, row), y up on screen: (N, 2) int32."""
        xy = np.asarray(xy, dtype=float).reshape(-1, 2)
        return np.column_stack([self.origin[0] + self.scale * xy[:, 0],
                                self.origin[1] - self.scale * xy[:, 1]]).round().astype(np.int32)

    def _draw_static(self) -> np.ndarray:
        cv2 = self.cv2
        frame = np.full((self.view.height, self.view.width, 3), BACKGROUND, np.uint8)
        xmin, ymin, xmax, ymax = self.world.bounds
        corners = self.pixels(np.array([[xmin, ymin], [xmax, ymin], [xmax, ymax], [xmin, ymax]]))
        cv2.polylines(frame, [corners], True, (180, 180, 180), 1, cv2.LINE_AA)
        for i in sorted(self._movers):  # each mover's path over the episode, faintly
            motion = self.world.motions[i]
            assert motion is not None
            for piece in traced(motion, 0.0, self.world.time_limit_s):
                cv2.polylines(frame, [self.pixels(piece)], False, MOVER_PATH, 1, cv2.LINE_AA)
        for i, shape in enumerate(self._shapes):
            if i in self._movers:
                continue
            cv2.fillPoly(frame, [self.pixels(shape.outline(spacing_m=max(0.01, 1.5 / self.scale)))], OBSTACLE,
                         cv2.LINE_AA)
        goal = np.asarray(self.world.goal)
        ring = goal + self.world.goal_tolerance * np.column_stack(
            [np.cos(np.linspace(0, 2 * np.pi, 48)), np.sin(np.linspace(0, 2 * np.pi, 48))])
        cv2.polylines(frame, [self.pixels(ring)], True, GOAL, 2, cv2.LINE_AA)
        cv2.drawMarker(frame, tuple(int(v) for v in self.pixels(goal)[0]), GOAL, cv2.MARKER_STAR, 14, 2)
        if self.view.panel_px:
            self._draw_legend(frame)
        return frame

    def _text(self, frame: np.ndarray, text: str, at: tuple[int, int], scale: float = FONT_SCALE,
              colour: tuple[int, int, int] = TEXT, thickness: int = 1) -> None:
        self.cv2.putText(frame, text, at, self.cv2.FONT_HERSHEY_SIMPLEX, scale, colour, thickness, self.cv2.LINE_AA)

    def _draw_legend(self, frame: np.ndarray) -> None:
        cv2 = self.cv2
        left = self.view.width - self.view.panel_px
        frame[:, left:] = PANEL
        line = 21
        top = self.view.height - 8 - line * len(LEGEND)
        self._legend_top = top
        for i, (label, colour, kind) in enumerate(LEGEND):
            y = top + i * line + 14
            x = left + 12
            if kind == "line":
                cv2.line(frame, (x, y - 5), (x + 22, y - 5), colour, 2, cv2.LINE_AA)
            elif kind == "arrow":
                cv2.arrowedLine(frame, (x, y - 5), (x + 24, y - 5), colour, 2, cv2.LINE_AA, tipLength=0.35)
            elif kind == "dot":
                cv2.circle(frame, (x + 11, y - 5), 4, colour, -1, cv2.LINE_AA)
            elif kind == "ring":
                cv2.circle(frame, (x + 11, y - 5), 7, colour, 2, cv2.LINE_AA)
            else:
                cv2.circle(frame, (x + 11, y - 5), 8, colour, 2, cv2.LINE_AA)
            self._text(frame, label, (x + 32, y))

    def frame(self, pose: Sequence[float], footprint_radius_m: float, *, trail: np.ndarray | None = None,
              hits: np.ndarray | None = None, estimate: tuple[np.ndarray, np.ndarray] | None = None,
              path: np.ndarray | None = None, estimate_points: np.ndarray | None = None,
              carrot: np.ndarray | None = None, forces: np.ndarray | None = None,
              text: str = "", lines: Sequence[str] = (), time_s: float | None = None,
              outcome: tuple[str, bool] | None = None,
              tracks: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
        """An RGB frame (H, W, 3) uint8 with the robot at `pose` (x, y, yaw) and what is given drawn on it.

        `estimate`: the estimated obstacles' circles (walls' enclosing circles, past MAX_DRAWN_CIRCLE_M, are
        left to `estimate_points`, the estimate's surface samples); `forces` (4, 2): the field at the robot
        (FORCES' order), drawn as arrows scaled together;
        `outcome` (words, reached): how the episode ended, marked at the robot and in the panel.
        Movers are drawn where they are at `time_s` (t = 0 if not given); `tracks` (positions, velocities): the
        estimate's moving tracks, drawn with their velocity arrows.
        Without a panel, `text` is written in the corner of the map; with one, `lines`, `time_s`
        and the outcome go in the panel.
        """
        cv2 = self.cv2
        out = self._static.copy()
        x, y, yaw = (float(v) for v in pose)
        centre = tuple(int(v) for v in self.pixels(np.array([x, y]))[0])
        if hits is not None and len(hits):
            ends = self.pixels(hits)
            rays = np.stack([np.broadcast_to(np.array(centre, np.int32), ends.shape), ends], axis=1)
            cv2.polylines(out, list(rays), False, RAYS, 1)
        if path is not None and len(path) > 1:
            cv2.polylines(out, [self.pixels(path)], False, PATH, 2, cv2.LINE_AA)
        if estimate_points is not None and len(estimate_points):
            self._dots(out, estimate_points, ESTIMATE)
        if estimate is not None:
            for c, radius in zip(*estimate):
                if radius <= MAX_DRAWN_CIRCLE_M:
                    cv2.circle(out, tuple(int(v) for v in self.pixels(c)[0]), max(1, int(radius * self.scale)),
                               ESTIMATE, 1, cv2.LINE_AA)
        if self._movers:
            self._draw_movers(out, 0.0 if time_s is None else time_s)
        if tracks is not None:
            for position, velocity in zip(*tracks):
                start = tuple(int(v) for v in self.pixels(position)[0])
                tip = tuple(int(v) for v in self.pixels(position + ARROW_S * np.asarray(velocity))[0])
                if start != tip:
                    cv2.arrowedLine(out, start, tip, ESTIMATE, 2, cv2.LINE_AA, tipLength=0.3)
        if hits is not None and len(hits):
            self._dots(out, hits, HITS)
        if trail is not None and len(trail) > 1:
            cv2.polylines(out, [self.pixels(trail)], False, TRAIL, 2, cv2.LINE_AA)
        cv2.circle(out, centre, max(2, int(footprint_radius_m * self.scale)), ROBOT, 2, cv2.LINE_AA)
        nose = self.pixels(np.array([x + footprint_radius_m * np.cos(yaw), y + footprint_radius_m * np.sin(yaw)]))[0]
        cv2.line(out, centre, (int(nose[0]), int(nose[1])), ROBOT, 2, cv2.LINE_AA)
        if carrot is not None and len(carrot):
            cv2.circle(out, tuple(int(v) for v in self.pixels(carrot)[0]), 5, CARROT, -1, cv2.LINE_AA)
        if forces is not None and len(forces):
            self._arrows(out, centre, np.asarray(forces, dtype=float), footprint_radius_m)
        if outcome is not None and not outcome[1]:
            cv2.drawMarker(out, centre, FAILED, cv2.MARKER_TILTED_CROSS, 28, 4, cv2.LINE_AA)
        if not self.view.panel_px:
            if text:
                self._text(out, text, (8, 20))
            return out
        left = self.view.width - self.view.panel_px + 12
        row = 24
        for line in lines:
            self._text(out, line, (left, row))
            row += 22
        if time_s is not None:
            row += 8
            self._text(out, f"t = {time_s:5.1f} s", (left, row + 6), TITLE_SCALE, TEXT, 2)
            row += 34
        if outcome is not None:
            words, reached = outcome
            for part in wrap_text(words, 22):
                if row > self._legend_top - 8:
                    break
                self._text(out, part, (left, row), 0.6, REACHED if reached else FAILED, 2)
                row += 24
        return out

    def _draw_movers(self, out: np.ndarray, time_s: float) -> None:
        cv2 = self.cv2
        placed = shapes_at(self.world, time_s, self._shapes)
        for i in sorted(self._movers):
            motion = self.world.motions[i]
            assert motion is not None
            for piece in traced(motion, max(0.0, time_s - MOVER_TRAIL_S), time_s, MOVER_TRAIL_S / 10):
                cv2.polylines(out, [self.pixels(piece)], False, MOVER_PATH, 3, cv2.LINE_AA)
            cv2.fillPoly(out, [self.pixels(placed[i].outline(spacing_m=max(0.01, 1.5 / self.scale)))], MOVER,
                         cv2.LINE_AA)
            here = np.asarray(motion.position(time_s))
            tip = here + ARROW_S * np.asarray(motion.velocity(time_s))
            a, b = (tuple(int(v) for v in self.pixels(q)[0]) for q in (here, tip))
            if a != b:
                cv2.arrowedLine(out, a, b, MOVER, 2, cv2.LINE_AA, tipLength=0.3)

    def _dots(self, out: np.ndarray, xy: np.ndarray, colour: tuple[int, int, int]) -> None:
        """2x2-pixel dots at many points at once (a loop of cv2.circle costs ~5 us a point)."""
        px = self.pixels(xy)
        height, width = out.shape[:2]
        for dx, dy in ((0, 0), (1, 0), (0, 1), (1, 1)):
            x, y = px[:, 0] + dx, px[:, 1] + dy
            keep = (x >= 0) & (x < width) & (y >= 0) & (y < height)
            out[y[keep], x[keep]] = colour

    def _arrows(self, out: np.ndarray, centre: tuple[int, ...], forces: np.ndarray, footprint_radius_m: float) -> None:
        """Arrows from the robot, all on one scale: the largest is 2.5 robot radii (at least 40 px) long."""
        norms = np.linalg.norm(forces, axis=1)
        largest = float(norms.max()) if len(norms) else 0.0
        if largest <= 1e-12:
            return
        longest_px = max(40.0, 2.5 * footprint_radius_m * self.scale)
        order = [3, 0, 1, 2]  # the resultant first and widest: the terms stay visible on top of it
        for i in order[:len(forces)]:
            (_, colour), force, norm = FORCES[i], forces[i], norms[i]
            if norm < 1e-3 * largest:
                continue
            tip = np.array(centre, float) + np.array([force[0], -force[1]]) / largest * longest_px
            self.cv2.arrowedLine(out, centre, (int(round(tip[0])), int(round(tip[1]))), colour, 4 if i == 3 else 2,
                                 self.cv2.LINE_AA, tipLength=0.2)


def wrap_text(text: str, width: int) -> list[str]:
    words, lines, line = text.split(), [], ""
    for word in words:
        if line and len(line) + 1 + len(word) > width:
            lines.append(line)
            line = word
        else:
            line = f"{line} {word}".strip()
    return [*lines, line] if line else lines
