"""The ego-frame BEV grid shared by labels, dataset and network (conf/bev).

Cell (i, j) covers x in [x_min_m + i * cell_size_m, x_min_m + (i + 1) * cell_size_m)
and y in [y_min_m + j * cell_size_m, ...) in ``base_link`` (REP 103: x forward, y left,
z up). Axis 0 runs along x from behind to ahead, axis 1 along y from right to left;
every BEV array (pseudo-image, label, mask, costmap) is indexed [..., i, j]. To draw
one forward-up with the rover's left on the left: ``imshow(a[::-1, ::-1])``.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from marstrav.errors import ConfigError


@dataclass
class BevGrid:
    """``conf/bev``: metric extent and cell size of the BEV grid; z limits bound the pillars.

    The config schema (marstrav.schema) as well as the grid: every field is set in conf/.
    """

    x_min_m: float
    x_max_m: float
    y_min_m: float
    y_max_m: float
    z_min_m: float
    z_max_m: float
    cell_size_m: float

    def __post_init__(self) -> None:
        if self.cell_size_m <= 0:
            raise ConfigError("bev.cell_size_m", f"must be > 0, got {self.cell_size_m}")
        for lo, hi, axis in (
            (self.x_min_m, self.x_max_m, "x"),
            (self.y_min_m, self.y_max_m, "y"),
            (self.z_min_m, self.z_max_m, "z"),
        ):
            if not hi > lo:
                raise ConfigError(f"bev.{axis}_max_m", f"({hi}) must exceed {axis}_min_m ({lo})")
        self._cells_along(self.x_max_m - self.x_min_m, "x")
        self._cells_along(self.y_max_m - self.y_min_m, "y")

    def _cells_along(self, extent_m: float, axis: str) -> int:
        cells = extent_m / self.cell_size_m
        if abs(cells - round(cells)) > 1e-6:
            raise ConfigError(
                "bev.cell_size_m", f"the {axis} extent {extent_m} m is not a whole number of {self.cell_size_m} m cells"
            )
        return int(round(cells))

    @property
    def num_cells_x(self) -> int:
        """H': cells along x (forward), axis 0."""
        return self._cells_along(self.x_max_m - self.x_min_m, "x")

    @property
    def num_cells_y(self) -> int:
        """W': cells along y (left), axis 1."""
        return self._cells_along(self.y_max_m - self.y_min_m, "y")

    @property
    def shape(self) -> tuple[int, int]:
        """(H', W') of every BEV array."""
        return self.num_cells_x, self.num_cells_y

    def centres_x_m(self) -> np.ndarray:
        return self.x_min_m + (np.arange(self.num_cells_x) + 0.5) * self.cell_size_m

    def centres_y_m(self) -> np.ndarray:
        return self.y_min_m + (np.arange(self.num_cells_y) + 0.5) * self.cell_size_m

    def cell_index(self, x_m, y_m):
        """(i, j) of the cells holding points (x_m, y_m) in base_link: floor((x - x_min_m) /
        cell_size_m), likewise for y, in the coordinates' own float precision; int64 numpy
        arrays or torch tensors, as given. Not clipped: points outside the grid get indices
        outside 0 .. shape - 1, for the caller to mask or clamp."""
        return _floor_index(x_m, self.x_min_m, self.cell_size_m), _floor_index(y_m, self.y_min_m, self.cell_size_m)


def _floor_index(values, origin_m: float, cell_size_m: float):
    if hasattr(values, "floor"):  # a torch tensor: python-float constants keep its dtype
        return ((values - origin_m) / cell_size_m).floor().long()
    values = np.asarray(values)
    dtype = values.dtype.type if np.issubdtype(values.dtype, np.floating) else np.float64
    return np.floor((values - dtype(origin_m)) / dtype(cell_size_m)).astype(np.int64)


PLANE_FIELDS = ("x_min_m", "x_max_m", "y_min_m", "y_max_m", "cell_size_m")  # what a dataset's index.json stores


def grid_mismatch(network: BevGrid, dataset: Mapping[str, float]) -> str | None:
    """None when the network's grid has the x-y extent and cell size of a dataset's
    (`bev_grid` of its index.json), else which fields differ: a network of another grid
    would read the dataset's label cells misaligned."""
    differ = [
        f"{k} {getattr(network, k)} vs {dataset[k]}"
        for k in PLANE_FIELDS
        if abs(float(getattr(network, k)) - float(dataset[k])) > 1e-9
    ]
    return None if not differ else "the network's BEV grid (model.grid) is not the dataset's: " + ", ".join(differ)
