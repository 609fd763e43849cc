"""The costmap: what the robot's sensor has shown of the world, as a grid a planner can plan on.

Points go in (`add_points`: the cells holding estimated surface samples become occupied), free space
seen along the lidar's rays comes out (`clear_rays`: the cells a ray crossed near their middle
before its hit are emptied, then the scan's own hits marked again, as move_base's obstacle layer
clears, then marks), the occupied cells are inflated for the footprint (`cell_costs`: lethal within
the inscribed radius plus a margin, a cost rising towards obstacles within `inflation_m`), and a
Dijkstra cost-to-go to the goal (`compute`, read with `value`, followed with `path_from`) is the
navigation function. Plain numpy and scipy: any planner can keep one.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from scipy import ndimage
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

from planners.compiled import compiled

MAX_GRID_CELLS = 120_000  # the cell size grows past the one asked for to stay within this many cells


class Costmap:
    """An occupancy grid of sensed surface points, inflated for the footprint, with a cost-to-go to a goal.

    Cell (i, j) covers [x0 + i res, x0 + (i+1) res) x [y0 + j res, ...). Unknown cells are free (as
    move_base's costmap takes them by default). Costs are read with bilinear interpolation between cell
    centres; outside the grid, the nearest edge value plus `outside_cost` per metre outside.
    """

    def __init__(self, bounds: tuple[float, float, float, float], cell_m: float, inscribed_m: float,
                 inflation_m: float, near_weight: float, outside_cost: float, margin_m: float = 0.0) -> None:
        xmin, ymin, xmax, ymax = bounds
        area = max(xmax - xmin, 1e-6) * max(ymax - ymin, 1e-6)
        self.res = max(cell_m, math.sqrt(area / MAX_GRID_CELLS))
        self.origin = np.array([xmin, ymin], dtype=float)
        self.shape = (max(1, math.ceil((xmax - xmin) / self.res)), max(1, math.ceil((ymax - ymin) / self.res)))
        self.occupied = np.zeros(self.shape, dtype=bool)
        self.inscribed_m = inscribed_m
        self.margin_m = margin_m
        self.inflation_m = max(inflation_m, inscribed_m + 1e-6)
        self.near_weight = near_weight
        self.outside_cost = outside_cost
        self.cost = np.zeros(self.shape)  # the navigation function, filled everywhere (see compute)
        self.reachable = np.zeros(self.shape, dtype=bool)
        self.lethal = np.zeros(self.shape, dtype=bool)  # as the last compute() found them
        self.blocked = np.zeros(self.shape, dtype=bool)  # cells closed by the planner (a gap it failed to pass)
        self.clearance = np.full(self.shape, np.inf)  # each cell centre's distance to the nearest occupied cell
        self.predecessors = np.full(self.shape[0] * self.shape[1], -9999)
        self.changed = True

    def cell_of(self, xy: np.ndarray) -> np.ndarray:
        return np.floor((np.asarray(xy, dtype=float) - self.origin) / self.res).astype(int)

    def centre_of(self, cells: np.ndarray) -> np.ndarray:
        return self.origin + (np.asarray(cells, dtype=float) + 0.5) * self.res

    def _cells_inside(self, points: np.ndarray) -> np.ndarray:
        """The cells (K, 2) holding those of the points (N, 2) that lie on the grid."""
        cells = self.cell_of(points)
        return cells[self._on_grid(cells)]

    def _on_grid(self, cells: np.ndarray) -> np.ndarray:
        return (cells[:, 0] >= 0) & (cells[:, 1] >= 0) & (cells[:, 0] < self.shape[0]) & (cells[:, 1] < self.shape[1])

    def occupied_at(self, points: np.ndarray) -> np.ndarray:
        """Is the cell holding each point (N, 2) occupied? Points off the grid count as occupied (never news)."""
        cells = self.cell_of(np.asarray(points, dtype=float).reshape(-1, 2))
        inside = self._on_grid(cells)
        out = np.ones(len(cells), dtype=bool)
        out[inside] = self.occupied[cells[inside, 0], cells[inside, 1]]
        return out

    def add_points(self, points: np.ndarray) -> int:
        """Mark the cells holding these points occupied; how many cells were newly marked."""
        points = np.asarray(points, dtype=float).reshape(-1, 2)
        if len(points) == 0:
            return 0
        cells = self._cells_inside(points)
        fresh = cells[~self.occupied[cells[:, 0], cells[:, 1]]]
        if len(fresh) == 0:
            return 0
        self.occupied[fresh[:, 0], fresh[:, 1]] = True
        self.changed = True
        return len(np.unique(fresh, axis=0))

    def clear_rays(self, origin_m: np.ndarray, ends_m: np.ndarray, hit: np.ndarray,
                   mark: np.ndarray | None = None) -> int:
        """Free space seen by a scan: empty the cells each ray crossed from `origin_m` towards its end (R, 2)
        short of the end's own cell (those it passes within RAY_CLEAR_CORE cells of their centre), then mark the
        hits (`hit`, (R,) bool) again, or only those of them that `mark` (R,) names (a mover's hit is no obstacle
        of the map); how many cells were emptied.

        A ray that hit nothing (its end at the sensor's range) clears its end cell too."""
        origin = np.asarray(origin_m, dtype=float).reshape(2)
        ends = np.asarray(ends_m, dtype=float).reshape(-1, 2)
        hit = np.asarray(hit, dtype=bool).reshape(-1)
        if len(ends) == 0:
            return 0
        before = self.occupied.copy()
        changed = self.changed
        _kernels().clear_along_rays(self.occupied, origin, ends, hit, self.origin, self.res)
        self.add_points(ends[hit if mark is None else hit & np.asarray(mark, dtype=bool).reshape(-1)])
        emptied = int(np.count_nonzero(before & ~self.occupied))
        self.changed = changed or bool(np.any(before != self.occupied))
        return emptied

    def cell_costs(self, radius_m: float | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(lethal, cost): cells the robot's centre cannot be in (within `radius_m` of an obstacle, by default
        the inscribed radius plus the margin), and the cost of crossing each cell."""
        clearance = ndimage.distance_transform_edt(~self.occupied) * self.res if self.occupied.any() else \
            np.full(self.shape, np.inf)
        # A point may lie anywhere in its cell: half a diagonal of slack keeps a gap the robot fits open.
        self.clearance = clearance
        radius = self.inscribed_m + self.margin_m if radius_m is None else radius_m
        lethal = clearance < radius - self.res * math.sqrt(0.5)
        lethal |= self.blocked | self.occupied
        depth = np.clip((self.inflation_m - clearance) / (self.inflation_m - self.inscribed_m), 0.0, 1.0)
        return lethal, 1.0 + self.near_weight * depth**2

    def compute(self, goal_m: np.ndarray, radius_m: float | None = None) -> None:
        """Dijkstra from the goal's cell over the non-lethal cells (for `radius_m`, as in cell_costs); lethal
        and unreachable cells take the nearest reachable cell's value plus outside_cost per metre."""
        lethal, cost = self.cell_costs(radius_m)
        nx, ny = self.shape
        goal = np.clip(self.cell_of(goal_m), 0, [nx - 1, ny - 1])
        lethal[goal[0], goal[1]] = False
        index = np.arange(nx * ny).reshape(nx, ny)
        rows, cols, weights = [], [], []
        for di, dj in ((1, 0), (0, 1), (1, 1), (1, -1)):
            a = (slice(0, nx - di), slice(max(0, -dj), ny - max(0, dj)))
            b = (slice(di, nx), slice(max(0, dj), ny + min(0, dj)))
            ok = ~lethal[a] & ~lethal[b]
            step = self.res * math.hypot(di, dj)
            rows.append(index[a][ok])
            cols.append(index[b][ok])
            weights.append(step * 0.5 * (cost[a][ok] + cost[b][ok]))
        graph = coo_matrix((np.concatenate(weights), (np.concatenate(rows), np.concatenate(cols))),
                           shape=(nx * ny, nx * ny)).tocsr()
        distance, predecessors = dijkstra(graph, directed=False, indices=int(index[goal[0], goal[1]]),
                                          return_predecessors=True)
        distance = distance.reshape(nx, ny)
        reachable = np.isfinite(distance) & ~lethal
        if reachable.any():
            gap, (ii, jj) = ndimage.distance_transform_edt(~reachable, return_indices=True)
            filled = distance[ii, jj] + self.outside_cost * gap * self.res
        else:
            filled = np.zeros(self.shape)
        self.cost = filled
        self.lethal = lethal
        self.reachable = reachable
        self.predecessors = predecessors
        self.changed = False

    def value(self, xy: np.ndarray) -> np.ndarray:
        """The navigation function at points (..., 2), bilinear between cell centres."""
        xy = np.asarray(xy, dtype=float)
        nx, ny = self.shape
        g = (xy - self.origin) / self.res - 0.5
        gx = np.clip(g[..., 0], 0.0, nx - 1.0)
        gy = np.clip(g[..., 1], 0.0, ny - 1.0)
        outside = np.hypot(g[..., 0] - gx, g[..., 1] - gy) * self.res
        i0 = np.minimum(np.floor(gx).astype(int), max(nx - 2, 0))
        j0 = np.minimum(np.floor(gy).astype(int), max(ny - 2, 0))
        i1, j1 = np.minimum(i0 + 1, nx - 1), np.minimum(j0 + 1, ny - 1)
        fx, fy = gx - i0, gy - j0
        c = self.cost
        top = c[i0, j0] * (1 - fx) + c[i1, j0] * fx
        bottom = c[i0, j1] * (1 - fx) + c[i1, j1] * fx
        return top * (1 - fy) + bottom * fy + self.outside_cost * outside

    def block_narrowest(self, path: np.ndarray, radius_m: float) -> np.ndarray | None:
        """Close the narrowest place of `path` (cell centres): the cells within radius_m of it. Where, or None."""
        if len(path) == 0:
            return None
        cells = np.clip(self.cell_of(path), 0, [self.shape[0] - 1, self.shape[1] - 1])
        narrowest = path[int(np.argmin(self.clearance[cells[:, 0], cells[:, 1]]))]
        span = int(math.ceil(radius_m / self.res))
        centre = self.cell_of(narrowest)
        ii, jj = np.meshgrid(np.arange(centre[0] - span, centre[0] + span + 1),
                             np.arange(centre[1] - span, centre[1] + span + 1), indexing="ij")
        keep = ((ii >= 0) & (jj >= 0) & (ii < self.shape[0]) & (jj < self.shape[1])
                & (np.hypot(ii - centre[0], jj - centre[1]) * self.res <= radius_m))
        self.blocked[ii[keep], jj[keep]] = True
        self.changed = True
        return narrowest

    def path_from(self, xy: np.ndarray, max_cells: int = 5000) -> np.ndarray:
        """The Dijkstra path from the cell holding xy to the goal, as cell centres (K, 2); empty if none."""
        nx, ny = self.shape
        cell = np.clip(self.cell_of(xy), 0, [nx - 1, ny - 1])
        if not self.reachable[cell[0], cell[1]]:  # the robot's centre in a lethal cell: the best one nearby
            lo, hi = np.maximum(cell - 3, 0), np.minimum(cell + 4, [nx, ny])
            near = np.where(self.reachable[lo[0]:hi[0], lo[1]:hi[1]], self.cost[lo[0]:hi[0], lo[1]:hi[1]], np.inf)
            if not np.isfinite(near).any():
                return np.zeros((0, 2))
            cell = lo + np.array(np.unravel_index(int(np.argmin(near)), near.shape))
        node = int(cell[0] * ny + cell[1])
        nodes = [node]
        while len(nodes) < max_cells:
            node = int(self.predecessors[node])
            if node < 0:
                break
            nodes.append(node)
        cells = np.column_stack([np.array(nodes) // ny, np.array(nodes) % ny])
        return self.centre_of(cells)


# A ray empties only the cells it passes within this fraction of a cell of their centre. A ray that grazes a
# cell holding an obstacle's edge (BARN's worlds are built of small blocks: every gap is edged so) would
# otherwise empty it, the gap would open, and close again when seen from the front: the robot went back and
# forth between two gaps (measured on barn-tune; a ray through the middle of a cell without a hit shows
# the cell mostly free).
RAY_CLEAR_CORE = 0.35


def _clear_along_rays(occupied: np.ndarray, origin: np.ndarray, ends: np.ndarray, hit: np.ndarray,
                      grid_origin: np.ndarray, res: float) -> None:
    """Empty the cells of samples half a cell apart along each ray from `origin`, up to its end (a hit ray:
    up to half a cell short of it), of those the ray passes within RAY_CLEAR_CORE cells of their centre."""
    step = 0.5 * res
    core = RAY_CLEAR_CORE * res
    nx, ny = occupied.shape
    for r in range(len(ends)):
        dx, dy = ends[r, 0] - origin[0], ends[r, 1] - origin[1]
        length = math.sqrt(dx * dx + dy * dy)
        scale = max(length, 1e-12)
        ux, uy = dx / scale, dy / scale
        limit = length - step if hit[r] else length
        k = 0
        while k * step <= limit:
            along = k * step
            i = math.floor((origin[0] + along * ux - grid_origin[0]) / res)
            j = math.floor((origin[1] + along * uy - grid_origin[1]) / res)
            if 0 <= i < nx and 0 <= j < ny and occupied[i, j]:
                cx = grid_origin[0] + (i + 0.5) * res - origin[0]
                cy = grid_origin[1] + (j + 0.5) * res - origin[1]
                if abs(ux * cy - uy * cx) <= core:
                    occupied[i, j] = False
            k += 1


@dataclass(frozen=True)
class _Kernels:
    clear_along_rays: Callable[..., None]


@lru_cache(maxsize=1)
def _kernels() -> _Kernels:
    """The loop above compiled by numba (cached on disk beside this module), on first use: not at import."""
    return _Kernels(compiled(_clear_along_rays))
