"""Offscreen video: top-down drawings (or PyBullet's TinyRenderer frames) with overlays, as VP8 WebM.

The camera frames the whole world from above. Overlays are drawn on each frame by
projecting world points through the same view and projection matrices: the goal, the
trajectory so far, the lidar hits, the estimated obstacles and a global path if any.
Every file is read back after writing and its frame count checked.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass
from fractions import Fraction
from pathlib import Path
from typing import Any

import numpy as np

from planners.geometry import Circle
from testbed.reporting.topdown import wrap_text

VIEWS = ("topdown", "camera")


@dataclass(frozen=True)
class VideoSpec:
    width: int = 960
    height: int = 540
    frame_every_s: float = 0.2  # simulated seconds between frames
    fps: float = 10.0  # playback: twice real time at the defaults
    hold_s: float = 1.0  # the last frame, with the outcome on it, stays this long
    pitch_deg: float = -80.0  # the camera view's
    fov_deg: float = 50.0
    # "topdown": an exact orthographic drawing (OpenCV, a few ms a frame); "camera": PyBullet's TinyRenderer in 3D
    view: str = "topdown"

    def __post_init__(self) -> None:
        if self.view not in VIEWS:
            raise ValueError(f"view must be one of {', '.join(VIEWS)}, got {self.view!r}")


class VideoError(RuntimeError):
    pass


def _bgr(rgb: tuple[int, int, int]) -> tuple[int, int, int]:
    return rgb[2], rgb[1], rgb[0]


class Camera:
    """A fixed camera that frames the world's bounds, and the projection of world points to pixels."""

    def __init__(self, bounds: Sequence[float], spec: VideoSpec) -> None:
        from testbed.sim.bullet import pybullet_module

        client = pybullet_module()  # the matrix helpers need no physics server
        xmin, ymin, xmax, ymax = bounds
        self.spec = spec
        target = [(xmin + xmax) / 2, (ymin + ymax) / 2, 0.0]
        aspect = spec.width / spec.height
        half_extent = max((ymax - ymin) / 2, (xmax - xmin) / 2 / aspect) * 1.08
        distance = half_extent / math.tan(math.radians(spec.fov_deg) / 2) + 1.0
        self.view = client.computeViewMatrixFromYawPitchRoll(target, distance, 0.0, spec.pitch_deg, 0.0, 2)
        self.projection = client.computeProjectionMatrixFOV(spec.fov_deg, aspect, 0.1, distance * 3)
        self._matrix = np.array(self.projection).reshape(4, 4).T @ np.array(self.view).reshape(4, 4).T

    def pixels(self, xy: np.ndarray, z: float = 0.02) -> np.ndarray:
        """World (x, y) points at height z to integer pixel coordinates (N, 2)."""
        xy = np.asarray(xy, dtype=float).reshape(-1, 2)
        h = np.column_stack([xy, np.full(len(xy), z), np.ones(len(xy))]) @ self._matrix.T
        ndc = h[:, :2] / h[:, 3:4]
        px = (ndc[:, 0] + 1) / 2 * self.spec.width
        py = (1 - ndc[:, 1]) / 2 * self.spec.height
        return np.column_stack([px, py]).round().astype(np.int32)


class EpisodeVideo:
    """Films a PyBullet episode as an observer of it (`run_episode(..., observers=[video])`)."""

    def __init__(self, path: Path, world: Any, spec: VideoSpec = VideoSpec(), title: str = "") -> None:
        import cv2

        self.cv2 = cv2
        self.path = path
        self.world = world
        self.spec = spec
        self.title = title
        self.camera: Camera | None = None
        self.topdown: Any = None
        if spec.view == "topdown":
            from testbed.reporting.topdown import TopDownRenderer, TopDownView

            panel = 230 if spec.width >= 640 else 0  # text and legend beside the map, never over it
            self.topdown = TopDownRenderer(world, TopDownView(spec.width, spec.height, panel_px=panel))
        else:
            self.camera = Camera(world.bounds, spec)
        self.writer = WebmWriter(path, spec.fps, (spec.width, spec.height))
        self.frames = 0
        self.render_s = 0.0  # rendering, overlays and encoding (the VP8 encoding is most of it)
        self._next_time_s = 0.0

    def due(self, time_s: float) -> bool:
        return time_s + 1e-9 >= self._next_time_s

    def on_step(self, env: Any, planner: Any, status: str = "", *, final: bool = False) -> None:
        """A frame when one is due (every `frame_every_s` of simulated time), and always the last one."""
        if not (final or self.due(env.time_s)):
            return
        started = time.perf_counter()
        self._next_time_s = env.time_s + self.spec.frame_every_s
        trajectory = env.trajectory()
        drawn = planner.overlay()
        global_path = drawn.get("global_path")
        ended = outcome_words(status, env.time_s) if final and status else None
        if self.topdown is not None:
            pose = trajectory[-1, 1:4] if len(trajectory) else (*self.world.start, self.world.start_yaw)
            rgb = self.topdown.frame(pose, env.robot.footprint_radius_m, trail=trajectory[:, 1:3],
                                     hits=env.last_hits, estimate=env.map.circles(), path=global_path,
                                     estimate_points=env.map.surface_points(), carrot=drawn.get("carrot"),
                                     forces=drawn.get("forces"),
                                     text=f"{self.title}  t={env.time_s:5.1f}s  {status}".strip(),
                                     lines=wrap_text(self.title, 24), time_s=env.time_s, outcome=ended,
                                     tracks=_moving_tracks(env))
            frame = np.ascontiguousarray(rgb[:, :, ::-1])  # OpenCV wants BGR
        else:
            assert self.camera is not None
            rgb = env.camera_image(self.spec.width, self.spec.height, self.camera.view, self.camera.projection)
            frame = np.ascontiguousarray(rgb[:, :, ::-1])
            self._overlay(frame, env.time_s, trajectory[:, 1:3] if len(trajectory) else np.zeros((0, 2)),
                          env.last_hits, env.map.circles(), global_path, status)
        for _ in range(1 + (round(self.spec.hold_s * self.spec.fps) if final else 0)):
            self.writer.write(frame)
            self.frames += 1
        self.render_s += time.perf_counter() - started

    def _overlay(self, frame, time_s, trajectory, hits, circles, global_path, status) -> None:
        cv2 = self.cv2
        cam = self.camera
        assert cam is not None
        if global_path is not None and len(global_path) > 1:
            cv2.polylines(frame, [cam.pixels(global_path)], False, _bgr((40, 170, 60)), 2, cv2.LINE_AA)
        centres, radii = circles
        for c, r in zip(centres, radii):
            ring = Circle(tuple(c), float(r)).outline(spacing_m=max(2 * np.pi * float(r) / 24, 1e-3))
            cv2.polylines(frame, [cam.pixels(ring, 1.0)], True, _bgr((255, 140, 0)), 1, cv2.LINE_AA)
        for p in cam.pixels(hits, 0.5) if len(hits) else []:
            cv2.circle(frame, tuple(int(v) for v in p), 1, _bgr((230, 30, 30)), -1)
        if len(trajectory) > 1:
            cv2.polylines(frame, [cam.pixels(trajectory)], False, _bgr((30, 90, 230)), 2, cv2.LINE_AA)
        goal = tuple(int(v) for v in cam.pixels(np.array(self.world.goal))[0])
        tol = np.asarray(self.world.goal) + self.world.goal_tolerance * np.column_stack(
            [np.cos(np.linspace(0, 2 * np.pi, 24)), np.sin(np.linspace(0, 2 * np.pi, 24))])
        cv2.polylines(frame, [cam.pixels(tol)], True, _bgr((220, 180, 0)), 2, cv2.LINE_AA)
        cv2.drawMarker(frame, goal, _bgr((220, 180, 0)), cv2.MARKER_STAR, 14, 2)
        text = f"{self.title}  t={time_s:5.1f}s  {status}".strip()
        scale = 0.7 if self.spec.width >= 640 else 0.45  # 19 px capitals at video sizes
        cv2.putText(frame, text, (10, 30), cv2.FONT_HERSHEY_SIMPLEX, scale, (0, 0, 0), 4, cv2.LINE_AA)
        cv2.putText(frame, text, (10, 30), cv2.FONT_HERSHEY_SIMPLEX, scale, (255, 255, 255), 2, cv2.LINE_AA)

    def close(self) -> dict[str, Any]:
        """Finish the file and read it back: its frame count must match, or the video is not counted."""
        started = time.perf_counter()
        self.writer.release()  # an encoder may hold frames back until here: part of the rendering cost
        self.render_s += time.perf_counter() - started
        count = count_frames(self.path)
        if count != self.frames:
            return {"video_frames": 0, "render_s": self.render_s,
                    "message": f"video: {self.path}: wrote {self.frames} frames, read back {count}"}
        return {"video_frames": count, "render_s": self.render_s}


def outcome_words(outcome: str, time_s: float) -> tuple[str, bool]:
    """How an episode ended, for its last frames: (words, reached the goal)."""
    words = {"goal": "goal reached", "collision": "collision", "stuck": "stuck: no progress",
             "timeout": "out of time", "out_of_bounds": "left the world", "error": "error"}.get(outcome, outcome)
    return f"{words} at t={time_s:.1f} s", outcome == "goal"


class WebmWriter:
    """VP8 WebM through PyAV (FFmpeg's libvpx), at libvpx's real-time setting.

    OpenCV's writer passes no options to the encoder: its VP9 ran at libvpx's slowest setting (88 ms a
    960x540 frame here) and its VP8 at 20 ms; libvpx's real-time VP8 costs about 9 ms for the same frames
    at a similar file size. VP8 WebM plays in every browser. One encoder thread: workers run in parallel."""

    CODEC = "libvpx"
    BITS_PER_PIXEL = 0.4  # the bit-rate target, per pixel per frame: sharp lines on a plain ground

    def __init__(self, path: Path, fps: float, size: tuple[int, int]) -> None:
        import av
        import cv2

        self.path = path
        width, height = size
        if width % 2 or height % 2 or width <= 0 or height <= 0:
            raise VideoError(f"{path}: the video's width and height must be positive and even, got {width}x{height}")
        self._cv2 = cv2
        path.parent.mkdir(parents=True, exist_ok=True)
        try:
            self._file = av.open(str(path), mode="w", format="webm")
        except (OSError, av.FFmpegError) as e:
            raise VideoError(f"cannot write the video {path}: {e}") from None
        stream = self._file.add_stream(self.CODEC, rate=Fraction(fps).limit_denominator(1000),
                                       options={"deadline": "realtime", "cpu-used": "8"})
        assert isinstance(stream, av.VideoStream)
        self._stream = stream
        self._stream.width, self._stream.height, self._stream.pix_fmt = width, height, "yuv420p"
        self._stream.bit_rate = int(self.BITS_PER_PIXEL * width * height * fps)
        self._stream.thread_count = 1
        self._frame_type = av.VideoFrame
        self._open = True

    def write(self, bgr: np.ndarray) -> None:
        # OpenCV's conversion to the encoder's 4:2:0 is 2-4 ms a frame faster than FFmpeg's, and as exact
        yuv = self._cv2.cvtColor(np.ascontiguousarray(bgr), self._cv2.COLOR_BGR2YUV_I420)
        frame = self._frame_type.from_ndarray(np.asarray(yuv, dtype=np.uint8), format="yuv420p")
        for packet in self._stream.encode(frame):
            self._file.mux(packet)

    def release(self) -> None:
        if not self._open:
            return
        self._open = False
        for packet in self._stream.encode():  # the frames the encoder still holds
            self._file.mux(packet)
        self._file.close()


def count_frames(path: Path) -> int:
    import cv2

    capture = cv2.VideoCapture(str(path))
    if not capture.isOpened():
        return 0
    count = 0
    while True:
        ok, _ = capture.read()
        if not ok:
            break
        count += 1
    capture.release()
    return count


SIDE_BY_SIDE_TILE = (640, 360)  # every planner's clip at this size, two to a row: at least 1280x720 in all


def side_by_side(videos: Sequence[tuple[str, Path]], out: Path, fps: float) -> int:
    """All planners at once: the episode videos tiled two to a row at SIDE_BY_SIDE_TILE each (one clip
    alone fills 1280x720), each labelled with its planner; shorter clips hold their last frame."""
    import cv2

    captures = [(label, cv2.VideoCapture(str(p))) for label, p in videos]
    last: list[np.ndarray | None] = [None] * len(captures)
    tw, th = SIDE_BY_SIDE_TILE
    if len(captures) == 1:
        columns, rows, tw, th = 1, 1, 2 * tw, 2 * th
    else:
        columns, rows = 2, max(2, math.ceil(len(captures) / 2))
    writer = None
    frames = 0
    try:
        while True:
            alive = False
            for i, (_, cap) in enumerate(captures):
                ok, read = cap.read()
                if ok:
                    alive = True
                    last[i] = read
            if not alive:
                break
            canvas = np.full((rows * th, columns * tw, 3), 40, np.uint8)
            for i, ((label, _), frame) in enumerate(zip(captures, last)):
                if frame is None:
                    continue
                tile = cv2.resize(frame, (tw, th), interpolation=cv2.INTER_AREA)
                (text_w, text_h), base = cv2.getTextSize(label, cv2.FONT_HERSHEY_SIMPLEX, 0.7, 2)
                cv2.rectangle(tile, (0, th - text_h - base - 12), (text_w + 16, th), (30, 30, 30), -1)
                cv2.putText(tile, label, (8, th - base - 6), cv2.FONT_HERSHEY_SIMPLEX, 0.7, (255, 255, 255), 2,
                            cv2.LINE_AA)
                r, c = divmod(i, columns)
                canvas[r * th:(r + 1) * th, c * tw:(c + 1) * tw] = tile
            if writer is None:
                writer = WebmWriter(out, fps, (canvas.shape[1], canvas.shape[0]))
            writer.write(canvas)
            frames += 1
    finally:
        for _, cap in captures:
            cap.release()
        if writer is not None:
            writer.release()
    if frames and count_frames(out) != frames:
        raise VideoError(f"{out}: wrote {frames} frames, read back {count_frames(out)}")
    return frames


def _moving_tracks(env: Any) -> tuple[np.ndarray, np.ndarray] | None:
    """The estimate's moving tracks (positions, velocities), where the env has a tracker."""
    tracker = getattr(env, "tracker", None)
    movers = tracker.movers if tracker is not None else []
    if not movers:
        return None
    return np.array([t.position for t in movers]), np.array([t.velocity for t in movers])
