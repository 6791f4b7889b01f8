"""Costmap sources of the closed-loop drive: what the rover plans on.

Every source answers one question per replanning tick: given what the rover senses
now (`NavFrame`), the BEV costmap on the network's grid (conf/bev, ``base_link``) and
which of its cells it claims to know. The drive loop fuses the answer into the
rolling local map at the rover's odometry pose (`local_map.LocalCostMap.fuse`).

- `ConstantSource`: the training mean everywhere the grid reaches: every cell costs the
  same, so A* finds the shortest path (the issue's constant source).
- `PredictorSource`: a per-frame predictor with ``predict(points, point_valid)`` (the
  geometric costmap, `marstrav.evaluation.baselines`); knows only cells holding points.
- `NetworkSource`: the learned model (`marstrav.predict.network.predict_costmap`) on the
  frame's points and camera image; knows the cells the labels could cover, all of them.
- The oracle (`marstrav.navigate.oracle`) reads the true terrain at the ground-truth pose.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from marstrav.bev_grid import BevGrid


@dataclass(frozen=True)
class NavFrame:
    """What the rover has at one replanning tick."""

    stamp_ns: int
    points: np.ndarray  # (n, 7) float32 x, y, z, r, g, b, colour_valid in base_link (shards.POINT_FIELDS)
    image: np.ndarray | None  # (H, W, 3) uint8 at the dataset's stored size; None when the source needs none
    T_odom_base: np.ndarray  # (4, 4) the odometry's estimate: the frame the local map lives in
    T_world_base: np.ndarray  # (4, 4) ground truth in the terrain's map frame: for the oracle only


class CostmapSource(Protocol):
    name: str
    needs_image: bool

    def costmap(self, frame: NavFrame) -> tuple[np.ndarray, np.ndarray]:
        """(cost (H, W) float in [0, 1], known (H, W) bool) on the BEV grid in base_link."""
        ...


def occupied_cells(points: np.ndarray, grid: BevGrid) -> np.ndarray:
    """(H, W) bool: the BEV cells holding at least one point."""
    i, j = grid.cell_index(points[:, 0], points[:, 1])
    inside = (i >= 0) & (i < grid.num_cells_x) & (j >= 0) & (j < grid.num_cells_y)
    known = np.zeros(grid.shape, dtype=bool)
    known[i[inside], j[inside]] = True
    return known


class ConstantSource:
    """The training mean on every cell of the grid: planning on it is the shortest path."""

    needs_image = False

    def __init__(self, grid: BevGrid, mean_tc: float, name: str = "constant") -> None:
        if not 0.0 <= mean_tc <= 1.0:
            raise ValueError(f"constant source: mean TC must be in [0, 1], got {mean_tc}")
        self.grid, self.mean_tc, self.name = grid, float(mean_tc), name

    def costmap(self, frame: NavFrame) -> tuple[np.ndarray, np.ndarray]:
        return np.full(self.grid.shape, self.mean_tc), np.ones(self.grid.shape, dtype=bool)


class PredictorSource:
    """A points-only predictor (``predict(points_xyz, point_valid) -> (H, W)``): the cells it
    can speak for are those holding points; the rest stay unknown to the planner."""

    needs_image = False

    def __init__(self, grid: BevGrid, predictor, name: str) -> None:
        self.grid, self.predictor, self.name = grid, predictor, name

    def costmap(self, frame: NavFrame) -> tuple[np.ndarray, np.ndarray]:
        xyz = frame.points[:, :3]
        cost = np.clip(np.asarray(self.predictor.predict(xyz, None), dtype=float), 0.0, 1.0)
        return cost, occupied_cells(xyz, self.grid)


class NetworkSource:
    """The learned costmap network on the frame's points and image. It predicts every
    cell of the grid, as it is trained and scored to (the labels cover cells with no
    point too), so all cells are known."""

    def __init__(self, grid: BevGrid, network, name: str, needs_image: bool = True) -> None:
        self.grid, self.network, self.name, self.needs_image = grid, network, name, needs_image

    def costmap(self, frame: NavFrame) -> tuple[np.ndarray, np.ndarray]:
        from marstrav.predict.network import predict_costmap

        cost = predict_costmap(self.network, frame.points, frame.image)
        return np.clip(np.asarray(cost, dtype=float), 0.0, 1.0), np.ones(self.grid.shape, dtype=bool)
