"""The stacked obstacle map's compiled steps (`ObstacleMap.add_group` and `forget`, estimation.py), each one call
a group or a scan, and the loops over one obstacle's cells they call. Imported by `estimation._kernels` only, on
first use, so that numba loads then, not at import; each loop a module global (what numba's disk cache needs of the
functions a cached function calls). `tests/test_sensing.py` holds the estimator to a plain numpy reference."""

from __future__ import annotations

import numba
import numpy as np

# The loops over one obstacle's cells and samples, and the steps over the stack that call them.


@numba.njit(cache=True)
def cell_keys(points: np.ndarray, cell_m: float, key_offset: int) -> np.ndarray:
    """The key of the cell each point lies in (see KEY_OFFSET)."""
    keys = np.empty(len(points), dtype=np.int64)
    for i in range(len(points)):
        column, row = np.int64(np.floor(points[i, 0] / cell_m)), np.int64(np.floor(points[i, 1] / cell_m))
        keys[i] = (column << 32) + row + key_offset
    return keys


@numba.njit(cache=True)
def any_within(points: np.ndarray, samples: np.ndarray, reach_m: float) -> bool:
    """Is a sample closer than reach_m to a point? Only samples in the points' box grown by reach_m can be."""
    lo_x, lo_y = points[:, 0].min() - reach_m - 1e-9, points[:, 1].min() - reach_m - 1e-9
    hi_x, hi_y = points[:, 0].max() + reach_m + 1e-9, points[:, 1].max() + reach_m + 1e-9
    for j in range(len(samples)):
        sx, sy = samples[j, 0], samples[j, 1]
        if lo_x <= sx <= hi_x and lo_y <= sy <= hi_y:
            for i in range(len(points)):
                dx, dy = points[i, 0] - sx, points[i, 1] - sy
                if np.sqrt(dx * dx + dy * dy) < reach_m:
                    return True
    return False


@numba.njit(cache=True)
def any_on_circle(points: np.ndarray, cx: float, cy: float, radius_m: float, tolerance_m: float) -> bool:
    for i in range(len(points)):
        dx, dy = points[i, 0] - cx, points[i, 1] - cy
        if abs(np.sqrt(dx * dx + dy * dy) - radius_m) < tolerance_m:
            return True
    return False


@numba.njit(cache=True)
def cell_sums(add_keys: np.ndarray, add_sums: np.ndarray, add_counts: np.ndarray) -> tuple[np.ndarray, np.ndarray,
                                                                                            np.ndarray]:
    """Samples summed per cell, in the order given (keys ascending): what `absorb` adds to the held cells. No
    `add_counts`: one each."""
    one_each = len(add_counts) == 0
    order = np.argsort(add_keys, kind="mergesort")  # stable: a cell's samples stay in the order given
    new_keys = np.empty(len(add_keys), dtype=np.int64)
    new_sums = np.zeros((len(add_keys), 2))
    new_counts = np.zeros(len(add_keys))
    n_new = 0
    for i in order:
        if n_new == 0 or add_keys[i] != new_keys[n_new - 1]:
            new_keys[n_new] = add_keys[i]
            n_new += 1
        new_sums[n_new - 1, 0] += add_sums[i, 0]
        new_sums[n_new - 1, 1] += add_sums[i, 1]
        new_counts[n_new - 1] += 1.0 if one_each else add_counts[i]
    return new_keys[:n_new], new_sums[:n_new], new_counts[:n_new]


@numba.njit(cache=True)
def absorb(keys: np.ndarray, sums: np.ndarray, counts: np.ndarray, add_keys: np.ndarray, add_sums: np.ndarray,
            add_counts: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Sorted cells (keys, sums, counts) with more samples added: first summed per cell in the order given,
    then onto the cell's held sums, or as a new cell in its sorted place; and the cells' points (sums / counts).
    No `add_counts`: one each."""
    new_keys, new_sums, new_counts = cell_sums(add_keys, add_sums, add_counts)
    n_new = len(new_keys)
    size = len(keys) + n_new
    out_keys = np.empty(size, dtype=np.int64)
    out_sums = np.empty((size, 2))
    out_counts = np.empty(size)
    held, added, n = 0, 0, 0
    while held < len(keys) or added < n_new:
        if added == n_new or (held < len(keys) and keys[held] < new_keys[added]):
            out_keys[n], out_sums[n], out_counts[n] = keys[held], sums[held], counts[held]
            held += 1
        elif held == len(keys) or new_keys[added] < keys[held]:
            out_keys[n], out_sums[n], out_counts[n] = new_keys[added], new_sums[added], new_counts[added]
            added += 1
        else:  # a cell held already
            out_keys[n] = keys[held]
            out_sums[n, 0] = sums[held, 0] + new_sums[added, 0]
            out_sums[n, 1] = sums[held, 1] + new_sums[added, 1]
            out_counts[n] = counts[held] + new_counts[added]
            held += 1
            added += 1
        n += 1
    points = np.empty((n, 2))
    for i in range(n):
        points[i, 0], points[i, 1] = out_sums[i, 0] / out_counts[i], out_sums[i, 1] / out_counts[i]
    return out_keys[:n].copy(), out_sums[:n].copy(), out_counts[:n].copy(), points


@numba.njit(cache=True)
def bounds(points: np.ndarray) -> tuple[float, float, float, float]:
    """The points' box: low x, low y, high x, high y (what min and max along the rows give; inf, inf, -inf,
    -inf for no points)."""
    lo_x, lo_y, hi_x, hi_y = np.inf, np.inf, -np.inf, -np.inf
    for i in range(len(points)):
        x, y = points[i, 0], points[i, 1]
        lo_x, lo_y, hi_x, hi_y = min(lo_x, x), min(lo_y, y), max(hi_x, x), max(hi_y, y)
    return lo_x, lo_y, hi_x, hi_y



@numba.njit(cache=True)
def absorb_points(keys: np.ndarray, sums: np.ndarray, counts: np.ndarray, points: np.ndarray, cell_m: float,
                  key_offset: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    return absorb(keys, sums, counts, cell_keys(points, cell_m, key_offset), points, np.zeros(0))


@numba.njit(cache=True)
def joins(group: np.ndarray, points: np.ndarray, starts: np.ndarray, boxes: np.ndarray, low_x: float,
          low_y: float, high_x: float, high_y: float, reach_m: float) -> np.ndarray:
    """ObstacleMap.add_group's tests of each obstacle (rows starts[k].. of points, box boxes[k]): 0 where
    its box misses the group's (low_x, low_y, high_x, high_y), else 1 where one of its samples is closer than
    reach_m to a group point, else 2."""
    out = np.zeros(len(starts), dtype=np.int64)
    for k in range(len(starts)):
        if boxes[k, 0] <= high_x and boxes[k, 1] <= high_y and low_x <= boxes[k, 2] and low_y <= boxes[k, 3]:
            stop = starts[k + 1] if k + 1 < len(starts) else len(points)
            out[k] = 1 if stop > starts[k] and any_within(group, points[starts[k]:stop], reach_m) else 2
    return out


@numba.njit(cache=True)
def join_one(keys: np.ndarray, sums: np.ndarray, counts: np.ndarray, points: np.ndarray, starts: np.ndarray,
             boxes: np.ndarray, k: int, group: np.ndarray, lo_x: float, lo_y: float, hi_x: float, hi_y: float,
             cell_m: float, key_offset: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray,
                                                      np.ndarray]:
    """`absorb_group` of a group joining obstacle k alone, in one pass: the rows between the group's cells copied
    in blocks as they are, each of the group's cells merged as `absorb` merges it (a held cell's sums plus the
    group's, or a new cell in its sorted place within k's; the same floats), and only those cells given new
    points (sums / counts, as every cell's are)."""
    new_keys, new_sums, new_counts = cell_sums(cell_keys(group, cell_m, key_offset), group, np.zeros(0))
    rows, tracks = len(keys), len(starts)
    start, stop = starts[k], starts[k + 1] if k + 1 < tracks else rows
    fresh = 0  # the group's cells that k does not hold yet
    at = np.searchsorted(keys[start:stop], new_keys) + start
    for a in range(len(new_keys)):
        fresh += 1 if at[a] >= stop or keys[at[a]] != new_keys[a] else 0
    out_starts, out_boxes = starts.copy(), boxes.copy()
    added_box = (lo_x, lo_y, hi_x, hi_y)
    for c in range(2):
        out_boxes[k, c] = added_box[c] if added_box[c] < out_boxes[k, c] else out_boxes[k, c]
        out_boxes[k, c + 2] = added_box[c + 2] if added_box[c + 2] > out_boxes[k, c + 2] else out_boxes[k, c + 2]
    if fresh == 0:  # (most often: a surface seen again) the stack as it is, but the group's cells
        out_sums, out_counts, out_points = sums.copy(), counts.copy(), points.copy()
        for a in range(len(new_keys)):
            r = at[a]
            out_sums[r, 0], out_sums[r, 1] = sums[r, 0] + new_sums[a, 0], sums[r, 1] + new_sums[a, 1]
            out_counts[r] = counts[r] + new_counts[a]
            out_points[r, 0], out_points[r, 1] = out_sums[r, 0] / out_counts[r], out_sums[r, 1] / out_counts[r]
        return keys.copy(), out_sums, out_counts, out_points, out_starts, out_boxes
    size = rows + fresh
    out_keys, out_sums, out_counts, out_points = np.empty(size, dtype=np.int64), np.empty((size, 2)), np.empty(
        size), np.empty((size, 2))
    held, n = 0, 0  # rows of the input and of the output written so far
    for a in range(len(new_keys) + 1):
        upto = at[a] if a < len(new_keys) else rows  # the rows before this cell's place, as they are
        span = upto - held
        out_keys[n:n + span], out_counts[n:n + span] = keys[held:upto], counts[held:upto]
        out_sums[n:n + span], out_points[n:n + span] = sums[held:upto], points[held:upto]
        held, n = upto, n + span
        if a == len(new_keys):
            break
        if held < stop and keys[held] == new_keys[a]:  # a cell held already: the group's sums onto its own
            out_keys[n], out_counts[n] = keys[held], counts[held] + new_counts[a]
            out_sums[n, 0], out_sums[n, 1] = sums[held, 0] + new_sums[a, 0], sums[held, 1] + new_sums[a, 1]
            held += 1
        else:
            out_keys[n], out_counts[n] = new_keys[a], new_counts[a]
            out_sums[n, 0], out_sums[n, 1] = new_sums[a, 0], new_sums[a, 1]
        out_points[n, 0], out_points[n, 1] = out_sums[n, 0] / out_counts[n], out_sums[n, 1] / out_counts[n]
        n += 1
    out_starts[k + 1:] += fresh
    return out_keys, out_sums, out_counts, out_points, out_starts, out_boxes


@numba.njit(cache=True)
def absorb_group(keys: np.ndarray, sums: np.ndarray, counts: np.ndarray, points: np.ndarray, starts: np.ndarray,
                 boxes: np.ndarray, joined: np.ndarray, group: np.ndarray, lo_x: float, lo_y: float, hi_x: float,
                 hi_y: float, cell_m: float, key_offset: int) -> tuple[np.ndarray, np.ndarray, np.ndarray,
                                                                       np.ndarray, np.ndarray, np.ndarray]:
    """The stacked cells with the obstacles `joined` (ascending; none: a new one, last) merged into the first
    of them, in order (their cells absorbed by `absorb`), and then the group's points added (as
    TrackedObstacle.add_points adds them; its box lo_x..hi_y): the cells, their points, the obstacles' starts
    and boxes (each min and max taken as Python's min and max take them)."""
    if len(joined) == 1:  # the common case, in one pass
        return join_one(keys, sums, counts, points, starts, boxes, joined[0], group, lo_x, lo_y, hi_x, hi_y, cell_m,
                        key_offset)
    return merge_joined(keys, sums, counts, points, starts, boxes, joined, group, lo_x, lo_y, hi_x, hi_y, cell_m,
                        key_offset)


@numba.njit(cache=True)
def merge_joined(keys: np.ndarray, sums: np.ndarray, counts: np.ndarray, points: np.ndarray, starts: np.ndarray,
                 boxes: np.ndarray, joined: np.ndarray, group: np.ndarray, lo_x: float, lo_y: float, hi_x: float,
                 hi_y: float, cell_m: float, key_offset: int) -> tuple[np.ndarray, np.ndarray, np.ndarray,
                                                                       np.ndarray, np.ndarray, np.ndarray]:
    """`absorb_group` for any obstacles joined (none, one or more), the whole stack written out again."""
    tracks, rows = len(starts), len(keys)
    keep = joined[0] if len(joined) else tracks
    if len(joined):
        start = starts[keep]
        stop = starts[keep + 1] if keep + 1 < tracks else rows
        held_keys, held_sums, held_counts = keys[start:stop].copy(), sums[start:stop].copy(), counts[start:stop].copy()
        box = boxes[keep].copy()
    else:
        held_keys, held_sums, held_counts = np.zeros(0, dtype=np.int64), np.zeros((0, 2)), np.zeros(0)
        box = np.array([np.inf, np.inf, -np.inf, -np.inf])
    removed = np.zeros(tracks + 1, dtype=np.bool_)
    for j in joined[1:]:
        removed[j] = True
        start = starts[j]
        stop = starts[j + 1] if j + 1 < tracks else rows
        held_keys, held_sums, held_counts, _ = absorb(held_keys, held_sums, held_counts, keys[start:stop],
                                                      sums[start:stop], counts[start:stop])
        for c in range(2):
            box[c] = boxes[j, c] if boxes[j, c] < box[c] else box[c]
            box[c + 2] = boxes[j, c + 2] if boxes[j, c + 2] > box[c + 2] else box[c + 2]
    held_keys, held_sums, held_counts, held_points = absorb(held_keys, held_sums, held_counts,
                                                            cell_keys(group, cell_m, key_offset), group,
                                                            np.zeros(0))
    added = (lo_x, lo_y, hi_x, hi_y)
    for c in range(2):
        box[c] = added[c] if added[c] < box[c] else box[c]
        box[c + 2] = added[c + 2] if added[c + 2] > box[c + 2] else box[c + 2]
    size = len(held_keys)
    for k in range(tracks):
        if k == keep or removed[k]:
            size -= (starts[k + 1] if k + 1 < tracks else rows) - starts[k]
    size += rows
    out_tracks = tracks - (len(joined) - 1 if len(joined) else -1)
    out_keys, out_sums, out_counts = np.empty(size, dtype=np.int64), np.empty((size, 2)), np.empty(size)
    out_points, out_starts, out_boxes = np.empty((size, 2)), np.empty(out_tracks, dtype=np.int64), np.empty(
        (out_tracks, 4))
    n, t = 0, 0
    for k in range(tracks + 1):
        if removed[k] or (k == tracks and keep != tracks):
            continue
        out_starts[t] = n
        if k == keep:
            for i in range(len(held_keys)):
                out_keys[n], out_counts[n] = held_keys[i], held_counts[i]
                out_sums[n, 0], out_sums[n, 1] = held_sums[i, 0], held_sums[i, 1]
                out_points[n, 0], out_points[n, 1] = held_points[i, 0], held_points[i, 1]
                n += 1
            out_boxes[t] = box
        else:
            for i in range(starts[k], starts[k + 1] if k + 1 < tracks else rows):
                out_keys[n], out_counts[n] = keys[i], counts[i]
                out_sums[n, 0], out_sums[n, 1] = sums[i, 0], sums[i, 1]
                out_points[n, 0], out_points[n, 1] = points[i, 0], points[i, 1]
                n += 1
            out_boxes[t] = boxes[k]
        t += 1
    return out_keys, out_sums, out_counts, out_points, out_starts, out_boxes


@numba.njit(cache=True)
def forget_cells(keys: np.ndarray, sums: np.ndarray, counts: np.ndarray, points: np.ndarray, starts: np.ndarray,
                 boxes: np.ndarray, cleared: np.ndarray, losing: np.ndarray) -> tuple[
        np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The stacked cells without the cleared rows: those of each obstacle that loses some (`losing` > 0)
    as TrackedObstacle.drop keeps them (their points, sums / counts, and box taken afresh: `_kept`), the
    others' as they were; the obstacles left with none dropped. The cells, their points, the kept obstacles'
    starts and boxes, and which were kept."""
    tracks, rows = len(starts), len(keys)
    size = 0
    for i in range(rows):
        size += 0 if cleared[i] else 1
    out_keys, out_sums, out_counts = np.empty(size, dtype=np.int64), np.empty((size, 2)), np.empty(size)
    out_points = np.empty((size, 2))
    kept = np.zeros(tracks, dtype=np.bool_)
    new_starts, new_boxes = np.empty(tracks, dtype=np.int64), np.empty((tracks, 4))
    n, t = 0, 0
    for k in range(tracks):
        first = n
        start, stop = starts[k], starts[k + 1] if k + 1 < tracks else rows
        if losing[k] > 0:
            lo_x, lo_y, hi_x, hi_y = np.inf, np.inf, -np.inf, -np.inf
            for i in range(start, stop):
                if not cleared[i]:
                    out_keys[n], out_counts[n] = keys[i], counts[i]
                    out_sums[n, 0], out_sums[n, 1] = sums[i, 0], sums[i, 1]
                    x, y = sums[i, 0] / counts[i], sums[i, 1] / counts[i]
                    out_points[n, 0], out_points[n, 1] = x, y
                    lo_x, lo_y, hi_x, hi_y = min(lo_x, x), min(lo_y, y), max(hi_x, x), max(hi_y, y)
                    n += 1
            box = (lo_x, lo_y, hi_x, hi_y)
        else:
            for i in range(start, stop):
                out_keys[n], out_counts[n] = keys[i], counts[i]
                out_sums[n, 0], out_sums[n, 1] = sums[i, 0], sums[i, 1]
                out_points[n, 0], out_points[n, 1] = points[i, 0], points[i, 1]
                n += 1
            box = (boxes[k, 0], boxes[k, 1], boxes[k, 2], boxes[k, 3])
        if n > first:
            kept[k] = True
            new_starts[t] = first
            new_boxes[t, 0], new_boxes[t, 1], new_boxes[t, 2], new_boxes[t, 3] = box
            t += 1
    return out_keys, out_sums, out_counts, out_points, new_starts[:t].copy(), new_boxes[:t].copy(), kept




@numba.njit(cache=True)
def add_groups(keys: np.ndarray, sums: np.ndarray, counts: np.ndarray, points: np.ndarray, starts: np.ndarray,
               boxes: np.ndarray, circles: np.ndarray, fitted: np.ndarray, hits: np.ndarray, group_starts: np.ndarray,
               group_stops: np.ndarray, withheld: np.ndarray, first: int, reach_m: float, cell_m: float,
               key_offset: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray,
                                         np.ndarray, np.ndarray, int, int]:
    """`ObstacleMap.add_group` of each group (rows group_starts[g]..group_stops[g] of `hits`) from `first` on that
    is not `withheld`, in order; `circles` holds each obstacle's fitted centre x, y and radius where `fitted`.
    Stops at a group that needs the circle of an obstacle not fitted yet (a least-squares fit, left to numpy):
    the map as it stands, and that group and obstacle; (-1, -1) once every group is in."""
    tolerance_m = reach_m / 2
    for g in range(first, len(group_starts)):
        if withheld[g]:
            continue
        group = hits[group_starts[g]:group_stops[g]]
        lo_x, lo_y, hi_x, hi_y = bounds(group)
        codes = joins(group, points, starts, boxes, lo_x - reach_m, lo_y - reach_m, hi_x + reach_m, hi_y + reach_m,
                      reach_m)
        joined = np.empty(len(starts), dtype=np.int64)
        n = 0
        for k in range(len(starts)):
            if codes[k] == 2:
                if not fitted[k]:
                    return keys, sums, counts, points, starts, boxes, circles, fitted, g, k
                if not any_on_circle(group, circles[k, 0], circles[k, 1], circles[k, 2], tolerance_m):
                    continue
            if codes[k] != 0:
                joined[n] = k
                n += 1
        joined = joined[:n]
        keys, sums, counts, points, starts, boxes = absorb_group(keys, sums, counts, points, starts, boxes, joined,
                                                                 group, lo_x, lo_y, hi_x, hi_y, cell_m, key_offset)
        # The circles go as the obstacles do: the merged ones' dropped, the one the group joined (or started) not
        # fitted yet.
        kept = np.ones(len(fitted), dtype=np.bool_)
        for j in joined[1:]:
            kept[j] = False
        new_circles, new_fitted = np.empty((len(starts), 3)), np.zeros(len(starts), dtype=np.bool_)
        t = 0
        for k in range(len(fitted)):
            if kept[k]:
                new_circles[t] = circles[k]
                new_fitted[t] = fitted[k] and not (n > 0 and k == joined[0])
                t += 1
        circles, fitted = new_circles, new_fitted  # (a new obstacle: the last, not fitted)
    return keys, sums, counts, points, starts, boxes, circles, fitted, -1, -1
