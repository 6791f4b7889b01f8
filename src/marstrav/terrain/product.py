"""The terrain product: what the terrain stage writes and the simulator reads.

Local frame (REP 103, ENU): x east, y north, z up, metres, origin at the centre of the
DTM. Row 0 of every grid is the northern edge (GeoTIFF order), column 0 the western
edge; cell (row, col) has its centre at
``x = (col + 0.5 - cols / 2) * resolution_m``, ``y = (rows / 2 - row - 0.5) * resolution_m``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

# Terrain units of the semantic class map (values in classes.png).
TERRAIN_UNITS = ("bedrock", "regolith", "sand", "rock")

ROCK_COLUMNS = ("x_m", "y_m", "diameter_m", "height_m")


def nearest_cell(row_f, col_f) -> tuple[np.ndarray, np.ndarray]:
    """Integer (row, col) of the cell holding fractional (row, col) from `xy_to_rowcol`.

    Integers there are cell centres, so the holding cell is the nearest integer,
    floor(v + 0.5); floor(v) is half a cell up and to the left."""
    row, col = (np.floor(np.asarray(v, dtype=np.float64) + 0.5).astype(np.int64) for v in (row_f, col_f))
    return row, col


@dataclass
class TerrainProduct:
    """One terrain: elevation, aligned texture and classes, rock bodies, metadata."""

    name: str
    elevation_m: np.ndarray  # float32 (rows, cols); NaN where unknown
    resolution_m: float
    texture_rgb: np.ndarray  # uint8 (rows, cols, 3), same grid as elevation_m
    classes: np.ndarray  # uint8 (rows, cols), index into TERRAIN_UNITS
    rocks: np.ndarray  # float64 (n, 4): ROCK_COLUMNS, rocks kept as separate bodies
    meta: dict = field(default_factory=dict)

    @property
    def shape(self) -> tuple[int, int]:
        return self.elevation_m.shape

    @property
    def extent_m(self) -> tuple[float, float]:
        """(width east-west, height north-south) in metres."""
        rows, cols = self.shape
        return cols * self.resolution_m, rows * self.resolution_m

    def cell_centres_xy_m(self) -> tuple[np.ndarray, np.ndarray]:
        """1-D x of the columns and y of the rows, in the local frame."""
        rows, cols = self.shape
        x = (np.arange(cols) + 0.5 - cols / 2) * self.resolution_m
        y = (rows / 2 - np.arange(rows) - 0.5) * self.resolution_m
        return x, y

    def xy_to_rowcol(self, x_m: np.ndarray, y_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Fractional (row, col) of local points; integers at cell centres (the cell: floor(v + 0.5))."""
        rows, cols = self.shape
        col = np.asarray(x_m) / self.resolution_m + cols / 2 - 0.5
        row = rows / 2 - 0.5 - np.asarray(y_m) / self.resolution_m
        return row, col
