"""A* on the local map: exact costs of paths worked out by hand (cells of 0.2 m)."""

import math

import numpy as np
import pytest

from marstrav.configs.navigate import LocalMapConfig, PlannerConfig
from marstrav.navigate import LocalCostMap, PlanningError, astar, map_cell_costs, plan_on_map, project_goal

C = 0.2
R2 = math.sqrt(2.0)


def steps(path):
    """(straight, diagonal) step counts; checks every step goes to one of the 8 neighbours."""
    d = np.abs(np.diff(np.array(path), axis=0))
    assert (d.max(axis=1) == 1).all(), path
    diagonal = int((d.sum(axis=1) == 2).sum())
    return len(d) - diagonal, diagonal


def band_grid():
    # 5 x 7 cells, cost 0 except a band of cost 1 in column 3, rows 1..3; start (2, 0), goal (2, 6)
    cost = np.zeros((5, 7))
    cost[1:4, 3] = 1.0
    return cost


def free_map(centre=(0.1, 0.1)):
    # 3 m at 0.2 m: 15 x 15 cells; the rover's lattice cell (0, 0) is map (7, 7), origin (-7, -7),
    # so map cell (i, j) has its centre at (0.2 (i - 7) + 0.1, 0.2 (j - 7) + 0.1)
    m = LocalCostMap(LocalMapConfig(side_m=3.0, cell_size_m=C, fusion="latest"), centre)
    m.cost[:] = 0.0
    m.count[:] = 1
    return m


def test_on_a_uniform_map_the_path_has_the_octile_length_and_its_cost():
    # (1, 1) -> (4, 8): di = 3, dj = 7: 3 diagonal and 4 straight steps, 0.2 (4 + 3 sqrt 2) m;
    # every cell entered costs 0.25, so each step costs its length x (1 + 2 x 0.25) = 1.5 x
    path, cost = astar(np.full((10, 10), 0.25), (1, 1), (4, 8), alpha=2.0, cell_size_m=C)
    assert path[0] == (1, 1) and path[-1] == (4, 8)
    assert steps(path) == (4, 3)
    assert cost == pytest.approx(1.5 * C * (4 + 3 * R2), rel=1e-12)


def test_a_cheap_band_crossing_is_taken_when_alpha_is_small():
    # straight along row 2: 6 steps of 0.2 m, one of them into a band cell of cost 1:
    # 0.2 (6 + alpha) = 1.4 at alpha 1. The cheapest detour enters column 3 at row 0 or 4:
    # (2, 0) -> (0, 3) is 1 straight + 2 diagonal, twice: 0.2 (2 + 4 sqrt 2) = 1.531 > 1.4
    path, cost = astar(band_grid(), (2, 0), (2, 6), alpha=1.0, cell_size_m=C)
    assert path == [(2, j) for j in range(7)]
    assert cost == pytest.approx(C * 7.0, rel=1e-12)


def test_a_costly_band_is_detoured_when_alpha_is_large():
    # alpha 3: straight costs 0.2 (6 + 3) = 1.8 > the detour's 0.2 (2 + 4 sqrt 2) = 1.531
    # (the two cost the same at alpha = 4 sqrt 2 - 4 = 1.657)
    path, cost = astar(band_grid(), (2, 0), (2, 6), alpha=3.0, cell_size_m=C)
    assert cost == pytest.approx(C * (2 + 4 * R2), rel=1e-12)
    assert steps(path) == (2, 4)
    assert {i for i, j in path if j == 3} <= {0, 4}  # crosses column 3 outside the band
    assert band_grid()[tuple(np.array(path).T)].sum() == 0


@pytest.mark.parametrize("alpha, unknown_cost", [(4.0, 0.5), (2.0, 1.0), (4.0, 0.0)])
def test_unknown_cells_cost_unknown_cost(alpha, unknown_cost):
    # nothing observed: (7, 7) -> (12, 9) is 3 straight + 2 diagonal, each step x (1 + alpha u)
    m = LocalCostMap(LocalMapConfig(side_m=3.0, cell_size_m=C, fusion="mean"), (0.1, 0.1))
    plan = plan_on_map(m, (0.1, 0.1), (1.1, 0.5), PlannerConfig(alpha=alpha, unknown_cost=unknown_cost))
    assert plan.length_m == pytest.approx(C * (3 + 2 * R2), rel=1e-12)
    assert plan.cost == pytest.approx((1 + alpha * unknown_cost) * C * (3 + 2 * R2), rel=1e-12)
    assert (map_cell_costs(m, unknown_cost) == unknown_cost).all()


def test_an_unknown_band_is_crossed_or_detoured_by_its_unknown_cost():
    # observed free ground except column 7 rows 1..13, never seen; start (7, 4), goal (7, 10).
    # straight: 6 steps, one into the band: 0.2 (6 + alpha u). Detour by row 0 or 14:
    # (7, 4) -> (0, 7) is 4 straight + 3 diagonal, twice: 0.2 (8 + 6 sqrt 2) = 3.297
    m = free_map()
    m.cost[1:14, 7], m.count[1:14, 7] = np.nan, 0
    start, goal = m.centre_xy_m(7, 4), m.centre_xy_m(7, 10)
    crossing = plan_on_map(m, start, goal, PlannerConfig(alpha=4.0, unknown_cost=0.5))
    assert crossing.cost == pytest.approx(C * 8.0, rel=1e-12)
    assert [tuple(c) for c in crossing.cells] == [(7, j) for j in range(4, 11)]
    detour = plan_on_map(m, start, goal, PlannerConfig(alpha=12.0, unknown_cost=1.0))  # straight: 0.2 x 18
    assert detour.cost == pytest.approx(C * (8 + 6 * R2), rel=1e-12)
    assert detour.length_m == pytest.approx(C * (8 + 6 * R2), rel=1e-12)
    assert m.observed[tuple(detour.cells.T)].all()


def test_the_plan_runs_from_the_start_cell_centre_to_the_goal_cell_centre():
    m = free_map()
    plan = plan_on_map(m, (0.13, 0.05), (0.62, 0.41), PlannerConfig(alpha=4.0, unknown_cost=0.5))
    # start (0.13, 0.05) is in map cell (7, 7), centre (0.1, 0.1); goal in (10, 9), centre (0.7, 0.5)
    np.testing.assert_allclose(plan.points_xy_m[0], [0.1, 0.1], atol=1e-12)
    np.testing.assert_allclose(plan.points_xy_m[-1], [0.7, 0.5], atol=1e-12)
    assert not plan.goal_projected
    np.testing.assert_allclose(plan.goal_xy_m, [0.62, 0.41])
    assert plan.cost == pytest.approx(C * (1 + 2 * R2), rel=1e-12)  # di 3, dj 2, free ground


def test_start_and_goal_in_one_cell_give_a_one_point_plan_of_cost_zero():
    plan = plan_on_map(free_map(), (0.1, 0.1), (0.15, 0.05), PlannerConfig(alpha=4.0, unknown_cost=0.5))
    assert plan.points_xy_m.shape == (1, 2) and plan.cost == 0.0 and plan.length_m == 0.0


@pytest.mark.parametrize(
    "goal, projected, cell",
    [
        # box of the outermost centres: x, y in [-1.3, 1.5]. Along +x from (0.1, 0.1): (1.5, 0.1)
        ((10.1, 0.1), (1.5, 0.1), (14, 7)),
        # direction (5, 3): x leaves first, at t = 1.4 / 5 = 0.28: (1.5, 0.1 + 0.84) = (1.5, 0.94),
        # lattice y floor(0.94 / 0.2) = 4: map cell (14, 11), centre (1.5, 0.9)
        ((5.1, 3.1), (1.5, 0.94), (14, 11)),
        # behind: along -x to x = -1.3: map cell (0, 7)
        ((-10.0, 0.1), (-1.3, 0.1), (0, 7)),
    ],
)
def test_a_goal_off_the_map_is_projected_onto_it_along_the_line_from_the_rover(goal, projected, cell):
    m = free_map()
    point, was_projected = project_goal(m, (0.1, 0.1), goal)
    assert was_projected
    np.testing.assert_allclose(point, projected, atol=1e-12)
    plan = plan_on_map(m, (0.1, 0.1), goal, PlannerConfig(alpha=4.0, unknown_cost=0.5))
    assert plan.goal_projected and tuple(plan.cells[-1]) == cell
    np.testing.assert_allclose(plan.points_xy_m[-1], m.centre_xy_m(*cell), atol=1e-12)


def test_the_projected_goal_of_the_worked_case_costs_its_octile_length():
    # (7, 7) -> (14, 11): di 7, dj 4: 3 straight + 4 diagonal on free ground
    plan = plan_on_map(free_map(), (0.1, 0.1), (5.1, 3.1), PlannerConfig(alpha=4.0, unknown_cost=0.5))
    assert plan.cost == pytest.approx(C * (3 + 4 * R2), rel=1e-12)


def test_a_start_off_the_map_or_an_unreachable_goal_is_a_planning_error():
    with pytest.raises(PlanningError, match="start .* off the local map"):
        plan_on_map(free_map(), (5.0, 0.0), (0.1, 0.1), PlannerConfig(alpha=4.0, unknown_cost=0.5))
    walled = np.zeros((5, 5))
    walled[:, 2] = np.inf  # a wall no step may enter
    with pytest.raises(PlanningError, match="no path"):
        astar(walled, (2, 0), (2, 4), alpha=1.0, cell_size_m=C)
    with pytest.raises(PlanningError, match="cannot be entered"):
        astar(walled, (2, 0), (2, 2), alpha=1.0, cell_size_m=C)
    with pytest.raises(PlanningError, match="off the 5 x 5 grid"):
        astar(np.zeros((5, 5)), (2, 0), (2, 5), alpha=1.0, cell_size_m=C)


def test_a_gap_in_a_wall_is_found():
    # wall in column 2 except row 4: (0, 0) -> (0, 4) must pass (4, 2): (0, 0) -> (4, 2) is
    # 2 straight + 2 diagonal, twice: 0.2 (4 + 4 sqrt 2) on free ground
    walled = np.zeros((5, 5))
    walled[:4, 2] = np.inf
    path, cost = astar(walled, (0, 0), (0, 4), alpha=1.0, cell_size_m=C)
    assert (4, 2) in path and cost == pytest.approx(C * (4 + 4 * R2), rel=1e-12)


def test_ties_are_broken_the_same_way_every_time():
    # (0, 0) -> (1, 2) on free ground: (0, 1) then (1, 2), or (1, 1) then (1, 2), both
    # 0.2 (1 + sqrt 2). Equal f goes to the smaller heuristic, then the smaller flat index
    grid = np.zeros((4, 4))
    paths = {tuple(astar(grid, (0, 0), (1, 2), alpha=1.0, cell_size_m=C)[0]) for _ in range(3)}
    paths.add(tuple(astar(np.asfortranarray(grid), (0, 0), (1, 2), alpha=1.0, cell_size_m=C)[0]))
    assert paths == {((0, 0), (1, 1), (1, 2))}
    band = {tuple(astar(band_grid(), (2, 0), (2, 6), alpha=3.0, cell_size_m=C)[0]) for _ in range(3)}
    assert len(band) == 1


def dijkstra_cost(cost: np.ndarray, start, goal, alpha: float) -> float:
    """The same graph's cheapest path by scipy's Dijkstra (no heuristic), as a reference."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import dijkstra

    rows, cols = cost.shape
    src, dst, weight = [], [], []
    for i in range(rows):
        for j in range(cols):
            for a in (-1, 0, 1):
                for b in (-1, 0, 1):
                    k, m = i + a, j + b
                    if (a or b) and 0 <= k < rows and 0 <= m < cols and np.isfinite(cost[k, m]):
                        src.append(i * cols + j)
                        dst.append(k * cols + m)
                        weight.append(C * (R2 if a and b else 1.0) * (1 + alpha * cost[k, m]))
    graph = coo_matrix((weight, (src, dst)), shape=(rows * cols, rows * cols)).tocsr()
    return float(dijkstra(graph, indices=start[0] * cols + start[1])[goal[0] * cols + goal[1]])


@pytest.mark.parametrize("seed", range(5))
def test_astar_finds_the_cheapest_path_that_dijkstra_finds(seed):
    rng = np.random.default_rng(seed)
    cost = rng.uniform(0.0, 1.0, (30, 30))
    cost[rng.uniform(size=cost.shape) < 0.15] = np.inf  # scattered cells no step may enter
    start, goal = (0, 0), (29, 29)
    cost[start] = cost[goal] = 0.0
    path, total = astar(cost, start, goal, alpha=4.0, cell_size_m=C)
    assert total == pytest.approx(dijkstra_cost(cost, start, goal, 4.0), rel=1e-12)
    d = np.diff(np.array(path), axis=0)
    replayed = sum(C * (R2 if a and b else 1.0) * (1 + 4.0 * cost[k, m]) for (a, b), (k, m) in zip(d, path[1:]))
    assert replayed == pytest.approx(total, rel=1e-12)


def test_polyline_cost_is_length_times_the_cost_of_the_cells_crossed():
    from marstrav.navigate.planner import polyline_cost

    m = free_map()  # map cell (i, j) centre: (0.2 (i - 7) + 0.1, 0.2 (j - 7) + 0.1)
    cost = np.zeros((m.num_cells, m.num_cells))
    cost[:, 9] = 0.5  # map column 9: y in [0.4, 0.6)
    # along x at y = 0.1: 1 m of free ground costs 1 m
    assert polyline_cost(np.array([[0.05, 0.1], [1.05, 0.1]]), m, cost, alpha=4.0) == pytest.approx(1.0)
    # along y from 0.0 to 0.8 at x = 0.1: 0.2 m of it in the dear column: 0.6 + 0.2 x (1 + 4 x 0.5)
    assert polyline_cost(np.array([[0.1, 0.0], [0.1, 0.8]]), m, cost, alpha=4.0) == pytest.approx(1.2)
    assert polyline_cost(np.array([[0.1, 0.1], [-5.0, 0.1]]), m, cost, alpha=4.0) == np.inf  # off the map


def test_smoothing_pulls_a_zigzag_straight_on_even_ground_but_not_across_dear_cells():
    from marstrav.navigate.planner import map_cell_costs, polyline_cost, smoothed_points

    m = free_map()
    cfg = PlannerConfig(alpha=4.0, unknown_cost=0.0)
    plan = plan_on_map(m, (-1.3, -1.3), (1.5, -0.5), cfg)  # 8-connected: diagonal steps, then straight
    assert len(plan.points_xy_m) > 2
    np.testing.assert_allclose(smoothed_points(plan, m, cfg), plan.points_xy_m[[0, -1]])  # one segment
    # a wall of dear cells across the straight line: the plan goes round, and so must the smoothing
    dear = PlannerConfig(alpha=40.0, unknown_cost=0.0)
    m.cost[6:9, 2:12] = 1.0  # x in [-0.1, 0.5), y in [-0.9, 1.1)
    plan = plan_on_map(m, (-1.3, 0.1), (1.5, 0.1), dear)
    kept = smoothed_points(plan, m, dear)
    cell_cost = map_cell_costs(m, 0.0)
    assert polyline_cost(kept, m, cell_cost, 40.0) <= polyline_cost(plan.points_xy_m, m, cell_cost, 40.0) + 1e-9
    assert 3 <= len(kept) < len(plan.points_xy_m)  # it bends round the wall, with fewer waypoints
    assert polyline_cost(kept[[0, -1]], m, cell_cost, 40.0) > polyline_cost(kept, m, cell_cost, 40.0)
