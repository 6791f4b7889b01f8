"""A* on the local cost map: the cheapest 8-connected path to the goal.

A step from a cell to one of its 8 neighbours costs its length (c or c * sqrt(2) for
cell size c) times (1 + alpha * cost of the cell entered), so alpha = 0 gives the
shortest path and a larger alpha trades length for cheaper ground. The start cell's own
cost is not counted. Cells never observed cost ``unknown_cost``.
"""

from __future__ import annotations

import heapq
import math
from dataclasses import dataclass

import numpy as np

from marstrav.configs.navigate import PlannerConfig
from marstrav.navigate.local_map import LocalCostMap

SQRT2 = math.sqrt(2.0)
# neighbour offsets (di, dj) in a fixed order: part of the deterministic tie-breaking
NEIGHBOURS = ((-1, 0), (1, 0), (0, -1), (0, 1), (-1, -1), (-1, 1), (1, -1), (1, 1))


class PlanningError(Exception):
    """No plan: the start is off the map, or the goal cannot be reached from it."""


@dataclass(frozen=True)
class Plan:
    """A planned path in odom: cell centres from the start's cell to the goal's."""

    points_xy_m: np.ndarray  # (n, 2); n = 1 when start and goal share a cell
    cells: np.ndarray  # (n, 2) map cells (i, j) at the time of planning
    cost: float  # sum of the edge costs
    length_m: float  # sum of the step lengths
    goal_xy_m: np.ndarray  # the goal planned to: the given one, or its projection onto the map
    goal_projected: bool  # the given goal was off the map


def astar(
    cell_cost: np.ndarray, start: tuple[int, int], goal: tuple[int, int], alpha: float, cell_size_m: float
) -> tuple[list[tuple[int, int]], float]:
    """The cheapest 8-connected path of cells from ``start`` to ``goal`` and its cost.

    ``cell_cost``: (rows, cols) costs >= 0; +inf marks a cell that cannot be entered.
    Step cost = step length_m * (1 + alpha * cell_cost[entered cell]).

    Heuristic: the octile distance (the length of the shortest 8-connected path on an
    empty grid, never below the Euclidean one) times the cheapest multiplier on the
    grid, 1 + alpha * min(cell_cost). No path to the goal is cheaper, and it is
    consistent, so the first time the goal leaves the queue its path is optimal.

    Ties are broken deterministically: equal f by smaller heuristic (the cell nearer
    the goal), then by smaller flat index; neighbours are relaxed in `NEIGHBOURS`
    order and a parent is replaced only by a strictly cheaper one. The same input
    gives the same path. Raises `PlanningError` when start or goal is off the grid,
    the goal cannot be entered, or no path exists.
    """
    cell_cost = np.asarray(cell_cost, dtype=float)
    rows, cols = cell_cost.shape
    for name, (i, j) in (("start", start), ("goal", goal)):
        if not (0 <= i < rows and 0 <= j < cols):
            raise PlanningError(f"{name} cell {(i, j)} is off the {rows} x {cols} grid")
    if np.isnan(cell_cost).any() or (cell_cost < 0).any():
        raise ValueError("cell costs must be >= 0 or +inf, not NaN")
    if not np.isfinite(cell_cost[goal]):
        raise PlanningError(f"goal cell {tuple(goal)} cannot be entered (infinite cost)")

    # padded by a ring of impassable cells, so a neighbour never needs a bounds check
    width = cols + 2
    multiplier = np.full((rows + 2, width), np.inf)
    multiplier[1:-1, 1:-1] = 1.0 + alpha * cell_cost
    passable = np.isfinite(multiplier)
    min_multiplier = float(multiplier[passable].min())
    gi, gj = goal[0] + 1, goal[1] + 1
    di = np.abs(np.arange(rows + 2) - gi)[:, None]
    dj = np.abs(np.arange(width) - gj)[None, :]
    heuristic = (cell_size_m * min_multiplier * (np.maximum(di, dj) + (SQRT2 - 1.0) * np.minimum(di, dj))).ravel()

    step_m = [cell_size_m * (SQRT2 if a and b else 1.0) for a, b in NEIGHBOURS]
    offsets = [a * width + b for a, b in NEIGHBOURS]
    edges = list(zip(offsets, step_m))
    mult = multiplier.ravel().tolist()
    h = heuristic.tolist()
    start_flat, goal_flat = (start[0] + 1) * width + start[1] + 1, gi * width + gj
    g = [math.inf] * len(mult)
    parent = [-1] * len(mult)
    closed = bytearray(len(mult))
    g[start_flat] = 0.0
    queue = [(h[start_flat], h[start_flat], start_flat)]
    while queue:
        _, _, u = heapq.heappop(queue)
        if closed[u]:
            continue
        if u == goal_flat:
            break
        closed[u] = 1
        gu = g[u]
        for offset, step in edges:
            v = u + offset
            if closed[v]:
                continue
            gv = gu + step * mult[v]  # inf for the ring and impassable cells
            if gv < g[v]:
                g[v], parent[v] = gv, u
                heapq.heappush(queue, (gv + h[v], h[v], v))
    if not math.isfinite(g[goal_flat]):
        raise PlanningError(f"no path from cell {tuple(start)} to cell {tuple(goal)}")

    path, u = [], goal_flat
    while u != -1:
        path.append((u // width - 1, u % width - 1))
        u = parent[u]
    return path[::-1], g[goal_flat]


def project_goal(local_map: LocalCostMap, start_xy_m, goal_xy_m) -> tuple[np.ndarray, bool]:
    """The goal if it is on the map, else the last point of the segment start -> goal
    inside the box of the map's outermost cell centres (so its cell is an edge cell on
    the line to the goal); and whether it was projected. ``start_xy_m`` must be on the map."""
    start, goal = np.asarray(start_xy_m, dtype=float), np.asarray(goal_xy_m, dtype=float)
    if bool(local_map.contains(*local_map.cell_index(*goal))):
        return goal, False
    xs, ys = local_map.centres_x_m(), local_map.centres_y_m()
    lo, hi = np.array([xs[0], ys[0]]), np.array([xs[-1], ys[-1]])
    start_in_box = np.clip(start, lo, hi)  # the start's cell centre is in the box, the start itself maybe not
    direction = goal - start_in_box
    t = 1.0
    for axis in range(2):  # the largest t in [0, 1] keeping start + t * direction in [lo, hi]
        if direction[axis] > 0:
            t = min(t, (hi[axis] - start_in_box[axis]) / direction[axis])
        elif direction[axis] < 0:
            t = min(t, (lo[axis] - start_in_box[axis]) / direction[axis])
    return np.clip(start_in_box + max(t, 0.0) * direction, lo, hi), True


def map_cell_costs(local_map: LocalCostMap, unknown_cost: float) -> np.ndarray:
    """The map's fused costs with never-observed cells at ``unknown_cost``."""
    return np.where(local_map.observed, local_map.cost, unknown_cost)


def plan_on_map(local_map: LocalCostMap, start_xy_m, goal_xy_m, cfg: PlannerConfig) -> Plan:
    """A* from the cell of ``start_xy_m`` (odom) to the cell of ``goal_xy_m`` on the map.

    A goal off the map is replaced by its projection (`project_goal`): the map cell on
    the straight line from the start to the goal where that line leaves the map. Raises
    `PlanningError` when the start is off the map.
    """
    start = np.asarray(start_xy_m, dtype=float)
    si, sj = (int(v) for v in local_map.cell_index(*start))
    if not local_map.contains(si, sj):
        raise PlanningError(f"start {tuple(start)} is off the local map (cell {(si, sj)})")
    goal, projected = project_goal(local_map, start, goal_xy_m)
    gi, gj = (int(v) for v in local_map.cell_index(*goal))
    cells, cost = astar(
        map_cell_costs(local_map, cfg.unknown_cost), (si, sj), (gi, gj), cfg.alpha, local_map.cell_size_m
    )
    cells = np.array(cells, dtype=np.int64)
    points = local_map.centre_xy_m(cells[:, 0], cells[:, 1])
    steps = np.abs(np.diff(cells, axis=0))
    length_m = float(local_map.cell_size_m * np.where(steps.sum(axis=1) == 2, SQRT2, 1.0).sum())
    return Plan(points, cells, float(cost), length_m, goal, projected)


# ---- what the rover follows: the plan without the grid's zigzags --------------------

SAMPLES_PER_CELL = 4  # a segment's cost is read this often per cell length along it


def polyline_cost(points_xy_m: np.ndarray, local_map: LocalCostMap, cell_cost: np.ndarray, alpha: float) -> float:
    """Cost of driving the polyline: its length times (1 + alpha x the cost of the cells it
    crosses), read every cell / SAMPLES_PER_CELL along it (the A* step cost, continuous).
    +inf when it leaves the map or crosses a cell that cannot be entered."""
    points = np.asarray(points_xy_m, dtype=float).reshape(-1, 2)
    total = 0.0
    for a, b in zip(points[:-1], points[1:]):
        length = float(np.hypot(*(b - a)))
        if length == 0.0:
            continue
        n = max(1, int(math.ceil(length / local_map.cell_size_m * SAMPLES_PER_CELL)))
        t = (np.arange(n) + 0.5) / n  # sample midpoints: each stands for length / n of the segment
        i, j = local_map.cell_index(a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1]))
        if not local_map.contains(i, j).all():
            return math.inf
        total += length / n * float(np.sum(1.0 + alpha * cell_cost[i, j]))
    return total


def smoothed_points(plan: Plan, local_map: LocalCostMap, cfg: PlannerConfig) -> np.ndarray:
    """The plan's waypoints with its grid zigzags pulled straight (greedy line of sight).

    From each kept cell centre the path runs straight to the farthest later one whose
    straight segment costs no more than the plan between the two (`polyline_cost` against
    the plan's own polyline): a straight line never trades cheap ground for dear, and an
    8-connected path's 45 degree zigzags on even ground become one segment, which a
    skid-steer rover drives without turning (turning is what its IMU cost also measures).
    """
    points = plan.points_xy_m
    if len(points) <= 2:
        return points
    cost = map_cell_costs(local_map, cfg.unknown_cost)
    steps = [polyline_cost(points[k : k + 2], local_map, cost, cfg.alpha) for k in range(len(points) - 1)]
    along = np.concatenate([[0.0], np.cumsum(steps)])  # the plan's own cost from its start to each point
    kept, i = [0], 0
    while i < len(points) - 1:
        j = i + 1
        while j + 1 < len(points):
            straight = polyline_cost(points[[i, j + 1]], local_map, cost, cfg.alpha)
            if straight > along[j + 1] - along[i] + 1e-9:
                break
            j += 1
        kept.append(j)
        i = j
    return points[kept]
