"""The rolling local cost map: where a BEV costmap lands in odom, fusion, recentring.

Map: 3 m at 0.2 m = 15 cells, centre cell (7, 7); odom lattice cell k covers [0.2 k, 0.2 (k + 1)).
BEV grid: x in [0, 0.6), y in [-0.2, 0.2): 3 x 2 cells, centres x 0.1, 0.3, 0.5 and y -0.1, 0.1.
"""

import math

import numpy as np
import pytest

from marstrav.bev_grid import BevGrid
from marstrav.configs.navigate import LocalMapConfig
from marstrav.navigate import LocalCostMap

GRID = BevGrid(x_min_m=0.0, x_max_m=0.6, y_min_m=-0.2, y_max_m=0.2, z_min_m=-1.0, z_max_m=1.0, cell_size_m=0.2)
COSTS = np.array([[0.1, 0.2], [0.3, 0.4], [0.5, 0.6]])
ALL = np.ones(GRID.shape, dtype=bool)


def local_map(fusion="latest", centre=(0.0, 0.0), side_m=3.0):
    return LocalCostMap(LocalMapConfig(side_m=side_m, cell_size_m=0.2, fusion=fusion), centre)


def written(m: LocalCostMap) -> dict:
    return {(int(i), int(j)): round(float(m.cost[i, j]), 12) for i, j in zip(*np.nonzero(m.observed))}


def test_a_costmap_at_the_origin_lands_in_the_cells_worked_by_hand():
    # rover at (0, 0): lattice (0, 0) is map (7, 7), origin (-7, -7). BEV cell (i, j) has its
    # centre at (0.1 + 0.2 i, -0.1 + 0.2 j): lattice (i, j - 1), map (7 + i, 6 + j)
    m = local_map()
    assert m.fuse(COSTS, ALL, GRID, (0.0, 0.0, 0.0)) == 6
    assert m.origin_cell == (-7, -7)
    assert written(m) == {(7, 6): 0.1, (7, 7): 0.2, (8, 6): 0.3, (8, 7): 0.4, (9, 6): 0.5, (9, 7): 0.6}
    assert np.isnan(m.cost[~m.observed]).all() and m.count.sum() == 6


def test_a_costmap_rotated_by_90_degrees_and_translated_lands_in_the_cells_worked_by_hand():
    # pose (1.0, 0.4, 90 deg): base_link x runs along odom +y, base_link y along odom -x, so
    # BEV centre (bx, by) is odom (1.0 - by, 0.4 + bx) = (1.1 - 0.2 j, 0.5 + 0.2 i): lattice
    # (5 - j, 2 + i). The rover's lattice cell (5, 2) is map (7, 7): origin (-2, -5), so
    # BEV cell (i, j) is map (7 - j, 7 + i)
    m = local_map()
    m.fuse(COSTS, ALL, GRID, (1.0, 0.4, math.pi / 2))
    assert m.origin_cell == (-2, -5)
    assert written(m) == {(7, 7): 0.1, (6, 7): 0.2, (7, 8): 0.3, (6, 8): 0.4, (7, 9): 0.5, (6, 9): 0.6}
    np.testing.assert_allclose(m.centre_xy_m(7, 9), [1.1, 0.9])  # BEV (2, 0): centre (0.5, -0.1)


def test_unobserved_bev_cells_leave_the_map_as_it_was():
    m = local_map()
    m.fuse(COSTS, ALL, GRID, (0.0, 0.0, 0.0))
    only_first = np.zeros(GRID.shape, dtype=bool)
    only_first[0, 0] = True
    assert m.fuse(np.full(GRID.shape, 0.9), only_first, GRID, (0.0, 0.0, 0.0)) == 1
    assert written(m) == {(7, 6): 0.9, (7, 7): 0.2, (8, 6): 0.3, (8, 7): 0.4, (9, 6): 0.5, (9, 7): 0.6}
    assert m.count[7, 6] == 2 and m.count[7, 7] == 1


def test_mean_fusion_averages_the_observations_of_a_cell():
    m = local_map("mean")
    for value in (0.2, 0.6, 0.1):
        m.fuse(np.full(GRID.shape, value), ALL, GRID, (0.0, 0.0, 0.0))
    # (0.2 + 0.6 + 0.1) / 3 = 0.3 in every cell the grid covers, each seen 3 times
    assert set(written(m).values()) == {0.3} and len(written(m)) == 6
    assert (m.count[m.observed] == 3).all()


def test_mean_fusion_of_two_observations_is_their_mean():
    m = local_map("mean")
    m.fuse(np.full(GRID.shape, 0.2), ALL, GRID, (0.0, 0.0, 0.0))
    m.fuse(np.full(GRID.shape, 0.6), ALL, GRID, (0.0, 0.0, 0.0))
    assert m.cost[8, 7] == pytest.approx(0.4, abs=1e-15) and m.count[8, 7] == 2


def test_latest_fusion_keeps_the_newest_observation():
    m = local_map("latest")
    m.fuse(np.full(GRID.shape, 0.2), ALL, GRID, (0.0, 0.0, 0.0))
    m.fuse(np.full(GRID.shape, 0.6), ALL, GRID, (0.0, 0.0, 0.0))
    assert set(written(m).values()) == {0.6} and m.count[8, 7] == 2


def test_the_map_recentres_by_whole_cells_and_keeps_what_it_knew():
    m = local_map()
    m.fuse(COSTS, ALL, GRID, (0.0, 0.0, 0.0))
    before = {cell: (value, tuple(m.centre_xy_m(*cell))) for cell, value in written(m).items()}
    # rover to (0.5, -0.3): lattice (2, -2) becomes the centre; origin (-7, -7) -> (-5, -9)
    assert m.recentre(0.5, -0.3) == (2, -2)
    assert m.origin_cell == (-5, -9)
    after = written(m)
    assert len(after) == 6
    for (i, j), (value, centre) in before.items():
        # old map cell (i, j) is new map cell (i - 2, j + 2), and it still covers the same ground
        assert after[(i - 2, j + 2)] == value
        np.testing.assert_allclose(m.centre_xy_m(i - 2, j + 2), centre, atol=1e-12)
    assert m.recentre(0.55, -0.25) == (0, 0)  # same lattice cell: no shift


def test_cells_that_leave_the_map_are_forgotten():
    m = local_map()
    m.fuse(COSTS, ALL, GRID, (0.0, 0.0, 0.0))
    # to x = 1.0 (lattice 5): origin x -7 -> -2; BEV rows 7..9 at lattice 0..2 are map 2..4
    m.recentre(1.0, 0.0)
    assert written(m) == {(2, 6): 0.1, (2, 7): 0.2, (3, 6): 0.3, (3, 7): 0.4, (4, 6): 0.5, (4, 7): 0.6}
    m.recentre(2.0, 0.0)  # lattice 10: origin 3, so lattice 0..2 is off the map
    m.recentre(0.0, 0.0)
    assert not m.observed.any() and np.isnan(m.cost).all()


def test_a_footprint_at_an_oblique_heading_fills_its_cells_without_holes():
    # 2 m x 2 m grid at 30 deg on a 6 m map: every map cell whose centre lies inside the rotated
    # square is written, no other
    grid = BevGrid(x_min_m=0.0, x_max_m=2.0, y_min_m=-1.0, y_max_m=1.0, z_min_m=-1.0, z_max_m=1.0, cell_size_m=0.2)
    m = local_map(side_m=6.0)
    yaw = math.radians(30.0)
    m.fuse(np.full(grid.shape, 0.5), np.ones(grid.shape, dtype=bool), grid, (0.05, 0.05, yaw))
    x, y = np.meshgrid(m.centres_x_m() - 0.05, m.centres_y_m() - 0.05, indexing="ij")
    bx, by = math.cos(yaw) * x + math.sin(yaw) * y, -math.sin(yaw) * x + math.cos(yaw) * y
    inside = (bx >= 0) & (bx < 2.0) & (by >= -1.0) & (by < 1.0)
    assert (m.observed == inside).all()
    assert 95 <= inside.sum() <= 105  # ~ 4 m2 / 0.04 m2 = 100 cells
    # carrying the 100 BEV centres into odom instead hits fewer cells: some twice, some never
    cx, cy = np.meshgrid(grid.centres_x_m(), grid.centres_y_m(), indexing="ij")
    ox, oy = 0.05 + math.cos(yaw) * cx - math.sin(yaw) * cy, 0.05 + math.sin(yaw) * cx + math.cos(yaw) * cy
    forward = set(zip(*(a.ravel().tolist() for a in m.cell_index(ox, oy))))
    assert len(forward) < inside.sum()


def test_a_bad_costmap_is_refused():
    m = local_map()
    with pytest.raises(ValueError, match="shape"):
        m.fuse(np.zeros((2, 2)), np.ones((2, 2), dtype=bool), GRID, (0.0, 0.0, 0.0))
    with pytest.raises(ValueError, match=r"\[0, 1\]"):
        m.fuse(np.full(GRID.shape, 1.5), ALL, GRID, (0.0, 0.0, 0.0))
    unobserved_nan = np.full(GRID.shape, np.nan)
    assert m.fuse(unobserved_nan, np.zeros(GRID.shape, dtype=bool), GRID, (0.0, 0.0, 0.0)) == 0
