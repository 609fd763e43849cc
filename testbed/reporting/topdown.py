"""An orthographic top-down frame drawn exactly with OpenCV: no physics engine, no renderer.

The world's obstacles are drawn from their planar shapes' outlines, so what is drawn is what
planners and metrics use. Cheap enough to draw every control step at video sizes.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from testbed.scenario.shapes import world_shapes
from testbed.scenario.world import World

BACKGROUND = (250, 250, 248)
OBSTACLE = (90, 90, 100)
GOAL = (215, 160, 0)
ROBOT = (30, 90, 230)
TRAIL = (30, 90, 230)
HITS = (220, 40, 40)
ESTIMATE = (255, 140, 0)
PATH = (40, 160, 60)


@dataclass(frozen=True)
class TopDownView:
    width: int = 640
    height: int = 480
    margin_px: int = 12


class TopDownRenderer:
    """Metres to pixels for one world; the static layer (ground, obstacles, goal) drawn once."""

    def __init__(self, world: World, view: TopDownView = TopDownView()) -> None:
        import cv2

        self.cv2 = cv2
        self.world = world
        self.view = view
        xmin, ymin, xmax, ymax = world.bounds
        usable_w, usable_h = view.width - 2 * view.margin_px, view.height - 2 * view.margin_px
        self.scale = min(usable_w / (xmax - xmin), usable_h / (ymax - ymin))  # pixels per metre
        self.origin = np.array([
            view.margin_px + (usable_w - self.scale * (xmax - xmin)) / 2 - self.scale * xmin,
            view.margin_px + (usable_h - self.scale * (ymax - ymin)) / 2 + self.scale * ymax,
        ])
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
        for shape in world_shapes(self.world):
            cv2.fillPoly(frame, [self.pixels(shape.outline(spacing_m=max(0.01, 1.5 / self.scale)))], OBSTACLE,
                         cv2.LINE_AA)
        goal = np.asarray(self.world.goal)
        ring = goal + self.world.goal_tolerance * np.column_stack(
            [np.cos(np.linspace(0, 2 * np.pi, 48)), np.sin(np.linspace(0, 2 * np.pi, 48))])
        cv2.polylines(frame, [self.pixels(ring)], True, GOAL, 2, cv2.LINE_AA)
        cv2.drawMarker(frame, tuple(int(v) for v in self.pixels(goal)[0]), GOAL, cv2.MARKER_STAR, 14, 2)
        return frame

    def frame(self, pose: Sequence[float], footprint_radius_m: float, *, trail: np.ndarray | None = None,
              hits: np.ndarray | None = None, estimate: tuple[np.ndarray, np.ndarray] | None = None,
              path: np.ndarray | None = None, text: str = "") -> np.ndarray:
        """An RGB frame (H, W, 3) uint8 with the robot at `pose` (x, y, yaw) and what is given drawn on it."""
        cv2 = self.cv2
        out = self._static.copy()
        if path is not None and len(path) > 1:
            cv2.polylines(out, [self.pixels(path)], False, PATH, 2, cv2.LINE_AA)
        if estimate is not None:
            for centre, radius in zip(*estimate):
                cv2.circle(out, tuple(int(v) for v in self.pixels(centre)[0]), max(1, int(radius * self.scale)),
                           ESTIMATE, 1, cv2.LINE_AA)
        if hits is not None and len(hits):
            for p in self.pixels(hits):
                cv2.circle(out, (int(p[0]), int(p[1])), 1, HITS, -1)
        if trail is not None and len(trail) > 1:
            cv2.polylines(out, [self.pixels(trail)], False, TRAIL, 2, cv2.LINE_AA)
        x, y, yaw = (float(v) for v in pose)
        centre = tuple(int(v) for v in self.pixels(np.array([x, y]))[0])
        cv2.circle(out, centre, max(2, int(footprint_radius_m * self.scale)), ROBOT, 2, cv2.LINE_AA)
        nose = self.pixels(np.array([x + footprint_radius_m * np.cos(yaw), y + footprint_radius_m * np.sin(yaw)]))[0]
        cv2.line(out, centre, (int(nose[0]), int(nose[1])), ROBOT, 2, cv2.LINE_AA)
        if text:
            cv2.putText(out, text, (8, 20), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (20, 20, 20), 1, cv2.LINE_AA)
        return out

