"""The costmap: points in, free space seen along rays out, inflation for the footprint, the cost-to-go."""

from __future__ import annotations

import math

import numpy as np
import pytest

from planners.costmap import RAY_CLEAR_CORE, Costmap


def _strip(**kw) -> Costmap:
    """1 m cells over [0, 10] x [0, 2]: cell i along x holds x in [i, i + 1)."""
    args = dict(cell_m=1.0, inscribed_m=0.1, inflation_m=0.2, near_weight=0.0, outside_cost=3.0)
    args.update(kw)
    return Costmap((0.0, 0.0, 10.0, 2.0), **args)


def occupied_x(grid: Costmap) -> list[int]:
    return sorted(int(i) for i in np.flatnonzero(grid.occupied[:, 0]))


def test_the_navigation_function_goes_round_an_l_shaped_wall():
    # 1 m cells on [0, 5]^2, the goal in cell (0, 0), walls in cells (2, 0)-(2, 3) and (3, 3), unit cell cost.
    # From cell (4, 0) the cheapest 8-connected way climbs (4,1) (4,2) (4,3), steps diagonally to (3,4),
    # across to (2,4), then diagonally to (1,3) and (0,2) and down (0,1) (0,0): 4 + 1 + sqrt2 ... = 6 + 3 sqrt2.
    grid = Costmap((0.0, 0.0, 5.0, 5.0), 1.0, inscribed_m=0.1, inflation_m=0.2, near_weight=0.0, outside_cost=3.0)
    grid.add_points(np.array([[2.5, 0.5], [2.5, 1.5], [2.5, 2.5], [2.5, 3.5], [3.5, 3.5]]))
    grid.compute(np.array([0.5, 0.5]))
    assert grid.value(np.array([4.5, 0.5])) == pytest.approx(6 + 3 * math.sqrt(2))
    assert grid.value(np.array([0.5, 0.5])) == pytest.approx(0.0)
    assert grid.value(np.array([1.5, 0.5])) == pytest.approx(1.0)
    assert grid.value(np.array([2.5, 4.5])) == pytest.approx(2 + 2 * math.sqrt(2))
    path = grid.path_from(np.array([4.5, 0.5]))
    assert path[0] == pytest.approx([4.5, 0.5]) and path[-1] == pytest.approx([0.5, 0.5])
    assert [2.5, 4.5] in path.tolist()


def test_points_mark_their_cells_once():
    grid = _strip()
    assert grid.add_points(np.array([[3.5, 0.5], [3.2, 0.9], [5.5, 0.5]])) == 2
    assert grid.add_points(np.array([[3.7, 0.1], [-1.0, 0.5], [12.0, 0.5]])) == 0  # marked already, or outside
    assert occupied_x(grid) == [3, 5]


def test_a_ray_empties_the_cells_it_crossed_and_keeps_its_hit():
    grid = _strip()
    grid.add_points(np.array([[3.5, 0.5], [5.5, 0.5], [7.5, 0.5]]))
    grid.changed = False
    emptied = grid.clear_rays(np.array([0.5, 0.5]), np.array([[7.5, 0.5]]), np.array([True]))
    assert emptied == 2 and occupied_x(grid) == [7] and grid.changed


def test_a_ray_that_hit_nothing_clears_its_end_cell_too():
    grid = _strip()
    grid.add_points(np.array([[9.5, 0.5]]))
    assert grid.clear_rays(np.array([0.5, 0.5]), np.array([[9.5, 0.5]]), np.array([False])) == 1
    assert occupied_x(grid) == []


def test_a_scans_own_hits_stay_marked_when_another_ray_passes_them():
    """Clear, then mark (as move_base's obstacle layer): the longer ray crosses the shorter one's hit."""
    grid = _strip()
    grid.add_points(np.array([[3.5, 0.5], [5.5, 0.5]]))
    ends = np.array([[3.5, 0.5], [7.5, 0.5]])
    assert grid.clear_rays(np.array([0.5, 0.5]), ends, np.array([True, True])) == 1
    assert occupied_x(grid) == [3, 7]


def test_a_scan_that_changes_nothing_leaves_the_map_unchanged():
    grid = _strip()
    grid.add_points(np.array([[7.5, 0.5]]))
    grid.changed = False
    assert grid.clear_rays(np.array([0.5, 0.5]), np.array([[6.2, 0.5]]), np.array([True])) == 0
    assert grid.changed and occupied_x(grid) == [6, 7]  # nothing emptied, but the hit at 6.2 is a new cell
    grid.changed = False
    assert grid.clear_rays(np.array([0.5, 0.5]), np.array([[6.2, 0.5]]), np.array([True])) == 0
    assert not grid.changed


def test_inflation_makes_cells_within_the_inscribed_radius_lethal_and_raises_the_cost_beyond():
    """0.1 m cells, one point at (1.05, 1.05); inscribed 0.3 m: a cell centre closer than 0.3 - 0.0707 m
    (half a cell's diagonal of slack) is lethal; the cost rises from 1 at 0.6 m to 1 + 3 at 0.3 m."""
    grid = Costmap((0.0, 0.0, 2.0, 2.0), 0.1, inscribed_m=0.3, inflation_m=0.6, near_weight=3.0, outside_cost=3.0)
    grid.add_points(np.array([[1.05, 1.05]]))
    lethal, cost = grid.cell_costs()
    assert lethal[10, 10] and lethal[12, 10] and not lethal[13, 10]  # 0.2 m away: lethal; 0.3 m: not
    assert cost[13, 10] == pytest.approx(1.0 + 3.0 * ((0.6 - 0.3) / 0.3) ** 2)
    assert cost[16, 10] == pytest.approx(1.0) and cost[10, 17] == pytest.approx(1.0)


def test_a_ray_that_grazes_a_cells_corner_leaves_it_marked_and_one_through_its_middle_empties_it():
    # Cell (3, 0) covers [3, 4) x [0, 1). A ray along y = 0.9 passes 0.4 cells from its centre (3.5, 0.5):
    # beyond RAY_CLEAR_CORE (0.35), so the cell, an obstacle's edge the ray slipped past, stays. Along y = 0.8
    # (0.3 cells from the centre) it is emptied.
    assert RAY_CLEAR_CORE == 0.35
    grid = _strip()
    grid.add_points(np.array([[3.5, 0.5]]))
    assert grid.clear_rays(np.array([0.5, 0.9]), np.array([[9.5, 0.9]]), np.array([False])) == 0
    assert occupied_x(grid) == [3]
    assert grid.clear_rays(np.array([0.5, 0.8]), np.array([[9.5, 0.8]]), np.array([False])) == 1
    assert occupied_x(grid) == []
