"""Online obstacle estimation from lidar scans: the only view of obstacles a controller gets.

Each scan's hits are split into groups where neighbouring points jump apart; every group is
associated with the tracked obstacles it touches (or starts a new one), and each tracked
obstacle keeps its surface samples on a 5 cm grid (averaged per cell) in the world frame,
with a circle fitted to them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from testbed.sim.simulation import LidarScan

CELL_M = 0.05


@dataclass(frozen=True)
class EstimatorParams:
    split_distance_m: float = 0.2  # neighbouring hits closer than this always stay in one group
    worst_incidence_rad: float = 0.26  # adaptive breakpoint (Borges & Aldon): surfaces seen at > 15 deg
    range_noise_m: float = 0.01  # the sensor's range noise; 3 sigma are added to the breakpoint
    association_m: float = 0.25  # a group joins a tracked obstacle closer than this
    max_circle_radius_m: float = 3.0  # larger fits (walls) fall back to the enclosing circle


def fit_circle(points: np.ndarray, max_radius_m: float) -> tuple[np.ndarray, float]:
    """Algebraic (Kasa) least-squares circle; the enclosing circle when the fit is degenerate."""
    if (isinstance(points, np.ndarray) and points.dtype == np.float64 and points.ndim == 2
            and points.shape[1] == 2 and points.flags.c_contiguous and len(points)):
        return _fit_circle_by_columns(points, max_radius_m)
    centroid = points.mean(axis=0)
    if len(points) >= 3:
        local = points - centroid
        a = np.column_stack([local, np.ones(len(local))])
        b = np.sum(local**2, axis=1)
        sol, *_ = np.linalg.lstsq(a, b, rcond=None)
        centre_local = sol[:2] / 2
        radius_sq = sol[2] + centre_local @ centre_local
        if radius_sq > 0 and np.sqrt(radius_sq) <= max_radius_m:
            return centroid + centre_local, float(np.sqrt(radius_sq))
    radius = float(np.max(np.linalg.norm(points - centroid, axis=1))) if len(points) else 0.0
    return centroid, radius


def _fit_circle_by_columns(points: np.ndarray, max_radius_m: float) -> tuple[np.ndarray, float]:
    """fit_circle on an (N, 2) C-ordered array, N >= 1: the same arithmetic on the two columns apart.

    numpy sums an (N, 2) array's rows one after the other, as a cumulative sum does, and an axis
    of length 2 as x + y; the least-squares problem is the same arrays, so the results are equal.
    """
    count = len(points)
    px, py = points[:, 0], points[:, 1]
    centroid = np.array([px.cumsum()[-1], py.cumsum()[-1]]) / count  # as points.mean(axis=0)
    cx, cy = centroid.tolist()
    local_x, local_y = px - cx, py - cy  # points - centroid
    if count >= 3:
        a = np.empty((count, 3))
        a[:, 0] = local_x
        a[:, 1] = local_y
        a[:, 2] = 1.0
        sol, *_ = np.linalg.lstsq(a, local_x * local_x + local_y * local_y, rcond=None)
        centre_local = sol[:2] / 2
        radius_sq = sol[2] + centre_local @ centre_local
        if radius_sq > 0 and np.sqrt(radius_sq) <= max_radius_m:
            return centroid + centre_local, float(np.sqrt(radius_sq))
    return centroid, float(np.sqrt(local_x * local_x + local_y * local_y).max())


KEY_OFFSET = 2**31  # keys = (cx << 32) + cy + offset: sorted keys hold each column's cells in order of cy


def _cell_keys(points: np.ndarray) -> np.ndarray:
    cells = np.floor(points / CELL_M).astype(np.int64)
    return (cells[:, 0] << 32) + (cells[:, 1] + KEY_OFFSET)


class TrackedObstacle:
    """One estimated obstacle: its surface samples on a 5 cm grid, averaged per cell, and a fitted circle.

    Cell keys are kept sorted, so new samples find their cells by binary search; the points and
    the circle are computed when first asked for after a change (the circle only where it is used).
    """

    def __init__(self, max_radius_m: float) -> None:
        self.keys = np.zeros(0, dtype=np.int64)  # (K,) sorted grid-cell keys
        self.sums = np.zeros((0, 2))  # (K, 2) sum of the points that fell in each cell
        self.counts = np.zeros(0)  # (K,)
        self.lo = np.full(2, np.inf)  # bounding box of the samples
        self.hi = np.full(2, -np.inf)
        self.max_radius_m = max_radius_m
        self._points: np.ndarray | None = None
        self._circle: tuple[np.ndarray, float] | None = None

    @property
    def points(self) -> np.ndarray:
        if self._points is None:
            points = np.empty(self.sums.shape)  # sums / counts[:, None], by columns
            np.divide(self.sums[:, 0], self.counts, out=points[:, 0])
            np.divide(self.sums[:, 1], self.counts, out=points[:, 1])
            self._points = points
        return self._points

    @property
    def centre(self) -> np.ndarray:
        return self._fitted()[0]

    @property
    def radius(self) -> float:
        return self._fitted()[1]

    def _fitted(self) -> tuple[np.ndarray, float]:
        if self._circle is None:
            self._circle = fit_circle(self.points, self.max_radius_m)
        return self._circle

    def absorb(self, keys: np.ndarray, sums: np.ndarray, counts: np.ndarray) -> None:
        """Add per-cell sums and counts; cells already held are averaged together."""
        unique, inverse = np.unique(keys, return_inverse=True)
        add_sums = np.column_stack([np.bincount(inverse, weights=sums[:, i], minlength=len(unique)) for i in range(2)])
        add_counts = np.bincount(inverse, weights=counts, minlength=len(unique))
        at = np.searchsorted(self.keys, unique)
        held = at < len(self.keys)
        held[held] = self.keys[at[held]] == unique[held]
        self.sums[at[held]] += add_sums[held]
        self.counts[at[held]] += add_counts[held]
        new = ~held
        if new.any():
            self.keys = np.insert(self.keys, at[new], unique[new])
            self.sums = np.insert(self.sums, at[new], add_sums[new], axis=0)
            self.counts = np.insert(self.counts, at[new], add_counts[new])
        self._points = None
        self._circle = None

    @classmethod
    def _of(cls, max_radius_m: float, keys: np.ndarray, sums: np.ndarray, counts: np.ndarray, lo: np.ndarray,
            hi: np.ndarray) -> TrackedObstacle:
        track = cls.__new__(cls)
        track.keys, track.sums, track.counts, track.lo, track.hi = keys, sums, counts, lo, hi
        track.max_radius_m = max_radius_m
        track._points = None
        track._circle = None
        return track

    def add_points(self, points: np.ndarray) -> None:
        self.absorb(_cell_keys(points), points, np.ones(len(points)))
        self.lo = np.minimum(self.lo, points.min(axis=0))
        self.hi = np.maximum(self.hi, points.max(axis=0))

    def merge(self, other: TrackedObstacle) -> None:
        self.absorb(other.keys, other.sums, other.counts)
        self.lo = np.minimum(self.lo, other.lo)
        self.hi = np.maximum(self.hi, other.hi)


class ObstacleMap:
    """World-frame map of the obstacles seen so far."""

    def __init__(self, params: EstimatorParams = EstimatorParams()) -> None:
        self.params = params
        self.tracks: list[TrackedObstacle] = []

    def segment(self, scan: LidarScan) -> list[np.ndarray]:
        """Groups of world-frame hit points, split where neighbouring hits jump apart."""
        split = self._split(scan)
        if split is None:
            return []
        points, starts = split
        bounds = [*starts.tolist(), len(points)]
        return [points[a:b] for a, b in zip(bounds[:-1], bounds[1:])]

    def _split(self, scan: LidarScan) -> tuple[np.ndarray, np.ndarray] | None:
        """The hit points, ordered so that every group is a contiguous run, and the index where each starts.

        Groups are in scan order; a group straddling a full-circle scan's seam is the first one, its
        points from the end of the scan before those from its start.
        """
        all_ranges = scan.ranges_m
        index = np.isfinite(all_ranges).nonzero()[0]
        if len(index) == 0:
            return None
        ranges = all_ranges.take(index)
        world_angles = scan.angles_rad.take(index) + scan.origin.yaw
        points = np.empty((len(index), 2))
        points[:, 0] = scan.origin.x + ranges * np.cos(world_angles)  # as LidarScan.hit_points
        points[:, 1] = scan.origin.y + ranges * np.sin(world_angles)
        angles = scan.angles_rad
        # The mean spacing, as np.mean(np.diff(angles)): the same sum, divided by the count.
        spacing = float(np.add.reduce(angles[1:] - angles[:-1])) / (len(angles) - 1) if len(angles) > 1 else 0.0
        dx = points[1:, 0] - points[:-1, 0]
        dy = points[1:, 1] - points[:-1, 1]
        gap = np.sqrt(dx * dx + dy * dy)  # as np.linalg.norm(np.diff(points, axis=0), axis=1)
        limit = self._breakpoint(ranges[:-1], spacing)
        starts = (((index[1:] - index[:-1]) != 1) | (gap > limit)).nonzero()[0] + 1
        full_circle = abs(angles[-1] - angles[0] + spacing - 2 * np.pi) < 1e-6
        if full_circle and len(starts) and index[0] == 0 and index[-1] == len(all_ranges) - 1:
            step = points[0] - points[-1]
            wrap_gap = math.sqrt(step.dot(step))  # as np.linalg.norm
            if wrap_gap <= self._breakpoint(ranges[-1:], spacing)[0]:  # the last group continues the first
                last = int(starts[-1])
                points = np.concatenate([points[last:], points[:last]])
                starts = starts[:-1] + (len(points) - last)
        out = np.zeros(len(starts) + 1, dtype=np.intp)
        out[1:] = starts
        return points, out

    def _breakpoint(self, ranges: np.ndarray, spacing_rad: float) -> np.ndarray:
        p = self.params
        adaptive = ranges * np.sin(spacing_rad) / np.sin(p.worst_incidence_rad - spacing_rad) + 3 * p.range_noise_m
        return np.maximum(p.split_distance_m, adaptive)

    def update(self, scan: LidarScan) -> None:
        """Associate each group of the scan, in scan order, with the tracked obstacles it touches.

        A group joins every tracked obstacle with a sample within `association_m` of one of its points
        or whose circle one of its points lies on (within `association_m` / 2); the obstacles it joins
        are merged (into the earliest tracked), and a group that joins none starts a new obstacle.

        The whole scan is associated at once, with the same result as taking the groups one by one:
        one sorted index of the tracked obstacles' cells and of the scan's own cells tells, for every
        group cell, which obstacles and which other groups hold that cell or one next to it in its
        column (a sample there is within `association_m` for certain). The groups are then replayed in
        scan order on light stand-ins for the obstacles they change; only a group that overlaps an
        obstacle's box without such a neighbour is tested sample by sample (and, if not near, against
        the obstacle's circle). Last, every changed obstacle is rebuilt in one pass, the sums of each
        cell added in the order the groups came.
        """
        split = self._split(scan)
        if split is None:
            return
        scan_cells = _ScanCells(*split)
        pair_keys, pair_group = scan_cells.keys, scan_cells.group
        tracks = self.tracks
        reach = self.params.association_m
        n_old, n_groups = len(tracks), scan_cells.n_groups

        # touch[g][o]: owner o (an obstacle, or n_old + a group) holds one of group g's cells or the cell above or
        # below one (a shortcut: owners touching only diagonally or sideways are tested as any other).
        width = n_old + n_groups
        if 2 * math.sqrt(2) * CELL_M < reach:  # a sample in a neighbouring cell is within reach for certain
            index_keys = np.concatenate([t.keys for t in tracks] + [pair_keys])
            by_key = index_keys.argsort(kind="stable")
            index_keys = index_keys[by_key]
            index_owner = np.concatenate([np.arange(n_old).repeat([len(t.keys) for t in tracks]),
                                          n_old + pair_group])[by_key]
            ends = index_keys.searchsorted((pair_keys[:, None] + _COLUMN_RUN).ravel()).reshape(-1, 2)
            lo = ends[:, 0]
            runs = ends[:, 1] - lo
            at = (lo - runs.cumsum() + runs).repeat(runs) + np.arange(int(runs.sum()))
            touch = np.zeros(n_groups * width, dtype=bool)
            touch[pair_group.repeat(runs) * width + index_owner[at]] = True
            touches = touch.reshape(n_groups, width).tolist()
        else:
            touches = [[False] * width] * n_groups

        low, high = scan_cells.low, scan_cells.high
        grown_lo, grown_hi = low - reach, high + reach
        grown_lo_l, grown_hi_l, low_l, high_l = grown_lo.tolist(), grown_hi.tolist(), low.tolist(), high.tolist()
        # candidates[g]: the obstacles whose box overlaps group g's grown by reach.
        candidates: list[list[int]]
        if n_old * n_groups <= 256:  # few: by hand
            boxes = [(*t.lo.tolist(), *t.hi.tolist()) for t in tracks]
            candidates = [[t for t, (bx0, by0, bx1, by1) in enumerate(boxes) if bx0 <= hx and by0 <= hy
                           and lx <= bx1 and ly <= by1] for (lx, ly), (hx, hy) in zip(grown_lo_l, grown_hi_l)]
        else:
            boxes_lo = np.array([t.lo for t in tracks])
            boxes_hi = np.array([t.hi for t in tracks])
            overlap = ((boxes_lo[None, :, 0] <= grown_hi[:, None, 0]) & (boxes_lo[None, :, 1] <= grown_hi[:, None, 1])
                       & (grown_lo[:, None, 0] <= boxes_hi[None, :, 0])
                       & (grown_lo[:, None, 1] <= boxes_hi[None, :, 1]))
            candidates = [[] for _ in range(n_groups)]
            for g, t in zip(*(a.tolist() for a in np.nonzero(overlap))):
                candidates[g].append(t)

        # Replay the groups in scan order on stand-ins for the obstacles they change.
        changed_into: list[_Changed | None] = [None] * n_old
        live: list[_Changed] = []
        for g in range(n_groups):
            row = touches[g]
            (lo_x, lo_y), (hi_x, hi_y) = grown_lo_l[g], grown_hi_l[g]
            joined: list[_Changed] = []
            for t in candidates[g]:
                if changed_into[t] is None and (row[t] or self._joins(scan_cells, g, tracks[t])):
                    c = _Changed(t, [t], [], tracks[t].lo.tolist(), tracks[t].hi.tolist())
                    changed_into[t] = c
                    joined.append(c)
            for c in live:
                if (c.lo[0] <= hi_x and c.lo[1] <= hi_y and lo_x <= c.hi[0] and lo_y <= c.hi[1]
                        and (any(row[t] for t in c.old) or any(row[n_old + i] for i in c.groups)
                             or self._joins(scan_cells, g, self._built(c, tracks, scan_cells)))):
                    joined.append(c)
            if joined:
                joined.sort(key=lambda c: c.order)
                keep = joined[0]
                if keep.order < n_old and keep.old == [keep.order] and not keep.groups:
                    live.append(keep)  # an obstacle this scan had not changed yet
                for other in joined[1:]:
                    if other in live:
                        live.remove(other)
                    keep.take(other)
                    for t in other.old:
                        changed_into[t] = keep
            else:
                keep = _Changed(n_old + g, [], [], [math.inf, math.inf], [-math.inf, -math.inf])
                live.append(keep)
            keep.add_group(g, low_l[g], high_l[g])

        if not live:
            return
        stale = [c for c in live if c.built is None]
        for c, track in zip(stale, self._rebuild(stale, tracks, scan_cells)):
            c.built = track
        entries = [(t, track) for t, track in enumerate(tracks) if changed_into[t] is None]
        for c in live:
            assert c.built is not None
            track = c.built
            if c.order < n_old:  # the earliest obstacle a group joined keeps its place (and its object)
                kept = tracks[c.order]
                kept.keys, kept.sums, kept.counts = track.keys, track.sums, track.counts
                kept.lo, kept.hi, kept._points, kept._circle = track.lo, track.hi, track._points, track._circle
                track = kept
            entries.append((c.order, track))
        entries.sort(key=lambda e: e[0])
        self.tracks = [track for _, track in entries]

    def _joins(self, cells: _ScanCells, g: int, track: TrackedObstacle) -> bool:
        """Does group g join this obstacle (one the shortcut by cells did not decide)?"""
        reach = self.params.association_m
        group = cells.points[cells.bounds[g]:cells.bounds[g + 1]]
        if _near(cells, g, group, track, reach):
            return True
        return _on_circle(group, track.centre, track.radius, reach / 2)

    def _built(self, c: _Changed, tracks: list[TrackedObstacle], cells: _ScanCells) -> TrackedObstacle:
        if c.built is None:
            c.built = self._rebuild([c], tracks, cells)[0]
        return c.built

    def _rebuild(self, changed: list[_Changed], tracks: list[TrackedObstacle],
                 cells: _ScanCells) -> list[TrackedObstacle]:
        """The obstacles the stand-ins describe: their old obstacles' cells and their groups' cells, summed.

        Per cell the old sum comes first and the groups' sums follow in scan order (a stable sort keeps
        them so, and np.bincount adds in that order), as when the groups were absorbed one by one. An
        obstacle built alone that only took groups whose cells it held already keeps its keys, its sums
        added to (np.add.at, in that same order).
        """
        if len(changed) == 1 and len(changed[0].old) == 1 and changed[0].groups:  # one obstacle, mid-scan
            extended = self._extended(changed[0], tracks, cells)
            if extended is not None:
                return [extended]
        return self._rebuild_sorted(changed, tracks, cells)

    def _extended(self, c: _Changed, tracks: list[TrackedObstacle], cells: _ScanCells) -> TrackedObstacle | None:
        """The stand-in's obstacle if it is one old obstacle whose cells hold all its groups' cells, else None."""
        track = tracks[c.old[0]]
        keys = track.keys
        if len(keys) == 0:
            return None
        pair_start = cells.pair_start
        spans = [(pair_start[g], pair_start[g + 1]) for g in sorted(c.groups)]
        if len(spans) == 1:
            a, b = spans[0]
            pair_keys, pair_sums, pair_counts = cells.keys[a:b], cells.sums[a:b], cells.counts[a:b]
        else:
            pair_keys = np.concatenate([cells.keys[a:b] for a, b in spans])
            pair_sums = np.concatenate([cells.sums[a:b] for a, b in spans])
            pair_counts = np.concatenate([cells.counts[a:b] for a, b in spans])
        at = keys.searchsorted(pair_keys)
        np.minimum(at, len(keys) - 1, out=at)
        if np.count_nonzero(keys.take(at) != pair_keys):
            return None
        sums = track.sums.copy()
        np.add.at(sums[:, 0], at, pair_sums[:, 0])  # in pair order: the groups in scan order
        np.add.at(sums[:, 1], at, pair_sums[:, 1])
        counts = track.counts.copy()
        np.add.at(counts, at, pair_counts)
        return TrackedObstacle._of(self.params.max_circle_radius_m, keys, sums, counts, np.array(c.lo), np.array(c.hi))

    def _rebuild_sorted(self, changed: list[_Changed], tracks: list[TrackedObstacle],
                        cells: _ScanCells) -> list[TrackedObstacle]:
        keys: list[np.ndarray] = []
        sums: list[np.ndarray] = []
        counts: list[np.ndarray] = []
        labels: list[int] = []
        sizes: list[int] = []
        for i, c in enumerate(changed):
            for t in c.old:
                track = tracks[t]
                keys.append(track.keys)
                sums.append(track.sums)
                counts.append(track.counts)
                labels.append(i)
                sizes.append(len(track.keys))
        pair_start = cells.pair_start
        for i, c in enumerate(changed):
            for g in sorted(c.groups):
                a, b = pair_start[g], pair_start[g + 1]
                keys.append(cells.keys[a:b])
                sums.append(cells.sums[a:b])
                counts.append(cells.counts[a:b])
                labels.append(i)
                sizes.append(b - a)
        all_keys = np.concatenate(keys)
        label = np.array(labels).repeat(sizes)
        order = np.lexsort((all_keys, label))
        sorted_keys, sorted_label = all_keys.take(order), label.take(order)
        first = np.empty(len(order), dtype=bool)
        first[0] = True
        first[1:] = (sorted_keys[1:] != sorted_keys[:-1]) | (sorted_label[1:] != sorted_label[:-1])
        cell = first.cumsum() - 1
        all_sums = np.concatenate(sums).take(order, axis=0)
        at = first.nonzero()[0]
        new_keys = sorted_keys.take(at)
        new_sums = np.empty((len(new_keys), 2))
        new_sums[:, 0] = np.bincount(cell, weights=all_sums[:, 0])
        new_sums[:, 1] = np.bincount(cell, weights=all_sums[:, 1])
        new_counts = np.bincount(cell, weights=np.concatenate(counts).take(order))
        bounds = sorted_label.take(at).searchsorted(np.arange(len(changed) + 1)).tolist()
        radius = self.params.max_circle_radius_m
        return [TrackedObstacle._of(radius, new_keys[a:b], new_sums[a:b], new_counts[a:b], np.array(c.lo),
                                    np.array(c.hi)) for c, a, b in zip(changed, bounds[:-1], bounds[1:])]

    def nearest_points(self, position: np.ndarray) -> np.ndarray:
        """Each tracked obstacle's surface sample nearest to `position`, (N, 2): the paper's P_i."""
        if not self.tracks:
            return np.zeros((0, 2))
        per_track = [t.points for t in self.tracks]
        pts = np.concatenate(per_track)
        sizes = np.array([len(p) for p in per_track])
        starts = sizes.cumsum() - sizes
        x, y = np.asarray(position, dtype=float).tolist()
        dx, dy = pts[:, 0] - x, pts[:, 1] - y
        d2 = dx * dx + dy * dy  # as np.sum((pts - position) ** 2, axis=1)
        # Each track's first sample at its least distance: np.argmin's choice.
        first = (d2 == np.minimum.reduceat(d2, starts).repeat(sizes)).nonzero()[0]
        return pts.take(first[first.searchsorted(starts)], axis=0)

    def surface_points(self) -> np.ndarray:
        """Every tracked obstacle's surface samples, (M, 2)."""
        return np.vstack([t.points for t in self.tracks]) if self.tracks else np.zeros((0, 2))

    def circles(self) -> tuple[np.ndarray, np.ndarray]:
        """Centres (N, 2) and radii (N,) of the circle estimates."""
        if not self.tracks:
            return np.zeros((0, 2)), np.zeros(0)
        return np.array([t.centre for t in self.tracks]), np.array([t.radius for t in self.tracks])


_COLUMN_RUN = np.array([-1, 2], dtype=np.int64)  # keys [key - 1, key + 2): a cell and those above and below


class _ScanCells:
    """One scan's groups (contiguous runs of `points` from `bounds[g]`) and their cells.

    The unique (group, cell) pairs are sorted by group, then key (group g's are pair_start[g] to
    pair_start[g + 1]), with the sums and counts of their points, added in point order as in
    TrackedObstacle.absorb; `cell_points` are the points in that order (pair p's from point_start[p]).
    """

    def __init__(self, points: np.ndarray, starts: np.ndarray) -> None:
        count = len(points)
        self.points = points
        self.n_groups = len(starts)
        self.bounds = [*starts.tolist(), count]
        self.low, self.high = np.minimum.reduceat(points, starts), np.maximum.reduceat(points, starts)
        sizes = np.empty(self.n_groups, dtype=np.intp)
        sizes[:-1] = starts[1:] - starts[:-1]
        sizes[-1] = count - starts[-1]
        label = np.arange(self.n_groups).repeat(sizes)
        keys = _cell_keys(points)
        order = np.lexsort((keys, label))
        sorted_keys, sorted_label = keys.take(order), label.take(order)
        first = np.empty(count, dtype=bool)
        first[0] = True
        first[1:] = (sorted_keys[1:] != sorted_keys[:-1]) | (sorted_label[1:] != sorted_label[:-1])
        pair_of = np.empty(count, dtype=np.intp)
        pair_of[order] = first.cumsum() - 1
        at = first.nonzero()[0]
        self.keys, self.group = sorted_keys.take(at), sorted_label.take(at)
        self.sums = np.empty((len(self.keys), 2))
        self.sums[:, 0] = np.bincount(pair_of, weights=points[:, 0])
        self.sums[:, 1] = np.bincount(pair_of, weights=points[:, 1])
        self.counts = np.bincount(pair_of).astype(float)
        self.pair_start = self.group.searchsorted(np.arange(self.n_groups + 1)).tolist()
        self._order, self._first = order, first
        self._cell_points: np.ndarray | None = None
        self._point_start: np.ndarray | None = None

    def cell_points(self) -> tuple[np.ndarray, np.ndarray]:
        if self._cell_points is None:
            self._cell_points = self.points.take(self._order, axis=0)
            self._point_start = np.append(self._first.nonzero()[0], len(self.points))
        assert self._point_start is not None
        return self._cell_points, self._point_start


class _Changed:
    """Stand-in for an obstacle one scan changes: the old obstacles (by index) it holds and the groups it took."""

    __slots__ = ("order", "old", "groups", "lo", "hi", "built")

    def __init__(self, order: int, old: list[int], groups: list[int], lo: list[float], hi: list[float]) -> None:
        self.order = order  # its place in the list: an old obstacle's index, or n_old + the group that started it
        self.old = old
        self.groups = groups
        self.lo = lo
        self.hi = hi
        self.built: TrackedObstacle | None = None  # the obstacle it stands for, once built (until it changes)

    def take(self, other: _Changed) -> None:
        self.old.extend(other.old)
        self.groups.extend(other.groups)
        self._widen(other.lo, other.hi)

    def add_group(self, g: int, lo: list[float], hi: list[float]) -> None:
        self.groups.append(g)
        self._widen(lo, hi)

    def _widen(self, lo: list[float], hi: list[float]) -> None:
        self.lo = [min(self.lo[0], lo[0]), min(self.lo[1], lo[1])]
        self.hi = [max(self.hi[0], hi[0]), max(self.hi[1], hi[1])]
        self.built = None


def _near(cells: _ScanCells, g: int, group: np.ndarray, track: TrackedObstacle, reach_m: float) -> bool:
    """Is any of a track's samples closer than `reach_m` to a point of group g?

    Such a sample lies in the group's box grown by `reach_m`; the few there are measured against the
    group's points (as sqrt(dx^2 + dy^2) < reach), many by cells (_near_cells).
    """
    samples = track.points
    slack = 1e-9  # far beyond a rounding of the box's bounds
    lo_x, lo_y = (cells.low[g] - (reach_m + slack)).tolist()
    hi_x, hi_y = (cells.high[g] + (reach_m + slack)).tolist()
    sx, sy = samples[:, 0], samples[:, 1]
    inside = ((sx >= lo_x) & (sx <= hi_x) & (sy >= lo_y) & (sy <= hi_y)).nonzero()[0]
    if len(inside) == 0:
        return False
    if len(inside) * len(group) > 4096:
        return _near_cells(cells, g, track, reach_m)
    near = samples.take(inside, axis=0)
    dx = group[:, 0][:, None] - near[:, 0]
    dy = group[:, 1][:, None] - near[:, 1]
    return bool(np.count_nonzero(np.sqrt(dx * dx + dy * dy) < reach_m))


def _near_cells(cells: _ScanCells, g: int, track: TrackedObstacle, reach_m: float) -> bool:
    """Is any of a track's samples closer than `reach_m` to a point of group g? (As _near, by cells.)

    Only samples in cells within `reach_m` (plus one cell) of a group cell can be. Cell pairs whose
    farthest points are within `reach_m` decide at once; pairs whose nearest points are beyond it are
    dropped; the rest are measured point by point, as _near measures them.
    """
    a, b = cells.pair_start[g], cells.pair_start[g + 1]
    group_keys = cells.keys[a:b]
    span = math.ceil(reach_m / CELL_M) + 1
    columns = np.arange(-span, span + 1)
    query = (group_keys[:, None] + (columns << 32)).ravel()
    keys = track.keys
    lo = keys.searchsorted(query - span, side="left")
    runs = keys.searchsorted(query + span, side="right") - lo
    total = int(runs.sum())
    if total == 0:
        return False
    sample = (lo - runs.cumsum() + runs).repeat(runs) + np.arange(total)
    which = np.arange(len(query)).repeat(runs)
    cell = which // len(columns)
    dx = abs(columns[which % len(columns)])
    dy = abs((keys[sample] & 0xFFFFFFFF) - (group_keys[cell] & 0xFFFFFFFF))
    slack = 1e-9  # far beyond the rounding of a point into its cell or of a sample's mean
    if np.count_nonzero(((dx + 1) ** 2 + (dy + 1) ** 2) * CELL_M**2 < (reach_m - slack) ** 2):
        return True
    unsure = ((np.maximum(dx - 1, 0) ** 2 + np.maximum(dy - 1, 0) ** 2) * CELL_M**2
              <= (reach_m + slack) ** 2).nonzero()[0]
    if len(unsure) == 0:
        return False
    cell_points, point_start = cells.cell_points()
    pair = a + cell[unsure]
    first, size = point_start[pair], point_start[pair + 1] - point_start[pair]
    point = (first - size.cumsum() + size).repeat(size) + np.arange(int(size.sum()))
    d = cell_points.take(point, axis=0) - track.points.take(sample[unsure].repeat(size), axis=0)
    return bool(np.count_nonzero(np.sqrt(d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1]) < reach_m))


def _on_circle(points: np.ndarray, centre: np.ndarray, radius: float, tolerance_m: float) -> bool:
    """Does any point lie on the circle estimate (grazing rays of an already-tracked cylinder)?"""
    cx, cy = np.asarray(centre, dtype=float).tolist()
    dx, dy = points[:, 0] - cx, points[:, 1] - cy
    distance = np.sqrt(dx * dx + dy * dy)  # as np.linalg.norm(points - centre, axis=1)
    return bool(np.count_nonzero(np.abs(distance - radius) < tolerance_m))
