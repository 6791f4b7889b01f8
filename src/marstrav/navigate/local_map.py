"""A rolling local cost map in the odometry frame, fed one BEV costmap at a time.

The map is a square of ``num_cells`` x ``num_cells`` cells on a fixed lattice of odom:
lattice cell (ki, kj) covers x in [ki * c, (ki + 1) * c) and y in [kj * c, (kj + 1) * c)
for cell size c. Map cell (i, j) is lattice cell ``origin_cell + (i, j)``; axis 0 runs
along odom x, axis 1 along odom y (as the BEV grid's axes run along base_link x, y).
Recentring moves the origin by whole cells and copies the overlap, so a cell's stored
value is never resampled: it always describes the same square of ground. Cells that
leave the square are forgotten; cells that enter it are unknown.

Per cell the map holds the fused cost in [0, 1] (NaN: never observed) and how many
costmaps observed it.
"""

from __future__ import annotations

import numpy as np

from marstrav.bev_grid import BevGrid
from marstrav.configs.navigate import LocalMapConfig


class LocalCostMap:
    """The fused costs around the rover; `fuse` adds one BEV costmap, `recentre` follows the rover."""

    def __init__(self, cfg: LocalMapConfig, centre_xy_m: tuple[float, float] = (0.0, 0.0)):
        self.cell_size_m = float(cfg.cell_size_m)
        self.num_cells = cfg.num_cells
        self.fusion = cfg.fusion
        self.cost = np.full((self.num_cells, self.num_cells), np.nan)
        self.count = np.zeros((self.num_cells, self.num_cells), dtype=np.int64)
        self.origin_cell = self._origin_for(*centre_xy_m)

    # -- geometry -------------------------------------------------------------------

    def lattice_cell(self, x_m, y_m) -> tuple[np.ndarray, np.ndarray]:
        """Odom lattice indices (floor(x / c), floor(y / c)) of points, int64."""
        c = self.cell_size_m
        return (
            np.floor(np.asarray(x_m, dtype=float) / c).astype(np.int64),
            np.floor(np.asarray(y_m, dtype=float) / c).astype(np.int64),
        )

    def cell_index(self, x_m, y_m) -> tuple[np.ndarray, np.ndarray]:
        """Map cell (i, j) holding odom points (x_m, y_m); not clipped (see `contains`)."""
        ki, kj = self.lattice_cell(x_m, y_m)
        return ki - self.origin_cell[0], kj - self.origin_cell[1]

    def contains(self, i, j) -> np.ndarray:
        """Whether map cell indices lie on the map."""
        i, j = np.asarray(i), np.asarray(j)
        return (i >= 0) & (i < self.num_cells) & (j >= 0) & (j < self.num_cells)

    def centres_x_m(self) -> np.ndarray:
        """Odom x of the cell centres along axis 0."""
        return (self.origin_cell[0] + np.arange(self.num_cells) + 0.5) * self.cell_size_m

    def centres_y_m(self) -> np.ndarray:
        """Odom y of the cell centres along axis 1."""
        return (self.origin_cell[1] + np.arange(self.num_cells) + 0.5) * self.cell_size_m

    def centre_xy_m(self, i, j) -> np.ndarray:
        """Odom (x, y) of the centres of map cells (i, j), shape (..., 2)."""
        c = self.cell_size_m
        return np.stack(
            [(self.origin_cell[0] + np.asarray(i) + 0.5) * c, (self.origin_cell[1] + np.asarray(j) + 0.5) * c], axis=-1
        )

    @property
    def observed(self) -> np.ndarray:
        """Cells some costmap has observed."""
        return self.count > 0

    # -- following the rover ---------------------------------------------------------

    def _origin_for(self, x_m: float, y_m: float) -> tuple[int, int]:
        # the rover's lattice cell becomes map cell (n // 2, n // 2)
        ki, kj = self.lattice_cell(x_m, y_m)
        half = self.num_cells // 2
        return int(ki) - half, int(kj) - half

    def recentre(self, x_m: float, y_m: float) -> tuple[int, int]:
        """Put the cell holding (x_m, y_m) at the map's centre cell (n // 2, n // 2) by a
        whole-cell shift; returns the shift (di, dj) of the origin in cells."""
        new = self._origin_for(x_m, y_m)
        di, dj = new[0] - self.origin_cell[0], new[1] - self.origin_cell[1]
        if di == 0 and dj == 0:
            return 0, 0
        n = self.num_cells
        cost = np.full_like(self.cost, np.nan)
        count = np.zeros_like(self.count)
        # new cell (i, j) is old cell (i + di, j + dj); copy where both are on the map
        src_i, dst_i = slice(max(di, 0), min(n, n + di)), slice(max(-di, 0), min(n, n - di))
        src_j, dst_j = slice(max(dj, 0), min(n, n + dj)), slice(max(-dj, 0), min(n, n - dj))
        if abs(di) < n and abs(dj) < n:
            cost[dst_i, dst_j] = self.cost[src_i, src_j]
            count[dst_i, dst_j] = self.count[src_i, src_j]
        self.cost, self.count, self.origin_cell = cost, count, new
        return di, dj

    # -- fusion ----------------------------------------------------------------------

    def fuse(self, costmap: np.ndarray, observed_mask: np.ndarray, grid: BevGrid, pose: tuple[float, float, float]):
        """Recentre on the rover, then write one BEV costmap into the map.

        ``costmap`` and ``observed_mask`` are on ``grid`` (base_link, [i, j] along x, y);
        ``pose`` is base_link's (x_m, y_m, yaw_rad) in odom. Each map cell takes the BEV
        cell that holds its centre (the centre carried into base_link by the inverse of
        ``pose``), so a footprint at any heading fills its cells without holes and no
        map cell is written twice by one costmap; carrying the BEV cell centres into odom
        instead leaves holes at oblique headings. Map cells whose BEV cell is off the
        grid or not observed keep what they held. `fusion` ``latest``: the new cost
        replaces the old; ``mean``: the running mean of every observation of the cell.
        Returns the number of map cells written.
        """
        costmap = np.asarray(costmap, dtype=float)
        observed_mask = np.asarray(observed_mask, dtype=bool)
        if costmap.shape != grid.shape or observed_mask.shape != grid.shape:
            raise ValueError(
                f"costmap {costmap.shape} and observed_mask {observed_mask.shape} must have the grid's shape {grid.shape}"
            )
        seen = costmap[observed_mask]
        if not (np.isfinite(seen).all() and (seen >= 0).all() and (seen <= 1).all()):
            raise ValueError("observed costmap cells must be finite and in [0, 1]")
        x_m, y_m, yaw_rad = (float(v) for v in pose)
        if not np.isfinite([x_m, y_m, yaw_rad]).all():
            raise ValueError(f"pose must be finite, got {pose}")
        self.recentre(x_m, y_m)

        rows, cols = self._footprint_cells(grid, x_m, y_m, yaw_rad)
        cx, cy = self.centres_x_m()[rows], self.centres_y_m()[cols]
        dx, dy = cx[:, None] - x_m, cy[None, :] - y_m
        cos, sin = np.cos(yaw_rad), np.sin(yaw_rad)
        bi, bj = grid.cell_index(cos * dx + sin * dy, -sin * dx + cos * dy)  # odom -> base_link
        on_grid = (bi >= 0) & (bi < grid.num_cells_x) & (bj >= 0) & (bj < grid.num_cells_y)
        bi, bj = np.where(on_grid, bi, 0), np.where(on_grid, bj, 0)
        write = on_grid & observed_mask[bi, bj]
        new = costmap[bi, bj]

        block = (slice(rows.start, rows.stop), slice(cols.start, cols.stop))
        old, count = self.cost[block], self.count[block]
        if self.fusion == "latest":
            fused = new
        else:  # mean: old * n / (n + 1) + new / (n + 1); a first observation (n = 0) is itself
            fused = np.where(count > 0, old + (new - np.nan_to_num(old)) / (count + 1), new)
        self.cost[block] = np.where(write, fused, old)
        self.count[block] = count + write
        return int(write.sum())

    def _footprint_cells(self, grid: BevGrid, x_m: float, y_m: float, yaw_rad: float) -> tuple[slice, slice]:
        """Map rows and cols of the bounding box of the BEV grid's rectangle in odom (clipped)."""
        corners = np.array(
            [
                [grid.x_min_m, grid.y_min_m],
                [grid.x_min_m, grid.y_max_m],
                [grid.x_max_m, grid.y_min_m],
                [grid.x_max_m, grid.y_max_m],
            ]
        )
        cos, sin = np.cos(yaw_rad), np.sin(yaw_rad)
        ox = x_m + cos * corners[:, 0] - sin * corners[:, 1]
        oy = y_m + sin * corners[:, 0] + cos * corners[:, 1]
        i, j = self.cell_index(ox, oy)
        n = self.num_cells
        return (
            slice(int(np.clip(i.min(), 0, n)), int(np.clip(i.max() + 1, 0, n))),
            slice(int(np.clip(j.min(), 0, n)), int(np.clip(j.max() + 1, 0, n))),
        )
