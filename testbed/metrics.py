"""Trajectory metrics. Definitions are in README.md ("Metrics"); units in the names."""

from __future__ import annotations

import math

import numpy as np

RESAMPLE_M = 0.1  # smoothness is measured on the path resampled at this arc-length spacing


def path_length_m(xy: np.ndarray) -> float:
    if len(xy) < 2:
        return 0.0
    return float(np.sum(np.linalg.norm(np.diff(xy, axis=0), axis=1)))


def resample(xy: np.ndarray, spacing_m: float = RESAMPLE_M) -> np.ndarray:
    """Points every `spacing_m` of arc length along the polyline (its end included)."""
    if len(xy) < 2:
        return xy.copy()
    seg = np.linalg.norm(np.diff(xy, axis=0), axis=1)
    keep = np.concatenate([[True], seg > 1e-9])
    xy, s = xy[keep], np.concatenate([[0.0], np.cumsum(seg[seg > 1e-9])])
    if s[-1] < spacing_m:
        return xy[[0, -1]]
    targets = np.append(np.arange(0.0, s[-1], spacing_m), s[-1])
    return np.column_stack([np.interp(targets, s, xy[:, 0]), np.interp(targets, s, xy[:, 1])])


def smoothness(xy: np.ndarray) -> tuple[float, float]:
    """(mean absolute curvature 1/m, total absolute heading change per metre rad/m).

    Curvature at each interior resampled point is the turning angle over the spacing; the
    second figure is the sum of turning angles divided by the path length.
    """
    pts = resample(np.asarray(xy, dtype=float))
    if len(pts) < 3:
        return 0.0, 0.0
    d = np.diff(pts, axis=0)
    heading = np.arctan2(d[:, 1], d[:, 0])
    turn = np.abs((np.diff(heading) + math.pi) % (2 * math.pi) - math.pi)
    spacing = np.linalg.norm(d, axis=1)
    curvature = turn / ((spacing[:-1] + spacing[1:]) / 2)
    length = float(np.sum(spacing))
    return float(np.mean(curvature)), float(np.sum(turn) / length) if length > 0 else 0.0
