"""The oracle costmap source: the label-quality oracle's regression read off the true terrain.

`fit_oracle` fits the regression of `marstrav.labels.quality.oracle_errors` (same model,
same features, the default labels of the training routes only, pooled over terrains) and
predicts, per terrain, a cost raster on a lattice of the labels' cell size over the whole
DTM. A planner does not know the heading at which it will cross a cell, so a raster cell
holds the mean over `HEADINGS_RAD` of the clipped prediction with the wheels (and the
path offsets) at that heading. `OracleSource` samples the raster at the BEV cell centres
placed by the ground-truth pose: it sees every cell the rover's grid covers.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from marstrav.bev_grid import BevGrid
from marstrav.errors import InputError
from marstrav.labels import quality as q
from marstrav.labels.bev import bev_centres_in_world
from marstrav.terrain.product import nearest_cell

if TYPE_CHECKING:
    from omegaconf import DictConfig

    from marstrav.labels.quality_inputs import TerrainFeatures
    from marstrav.navigate.sources import NavFrame
    from marstrav.terrain.product import TerrainProduct

HEADINGS_RAD = np.arange(8) * (math.pi / 4)  # 0, 45, ..., 315 deg
MIN_TRAIN_CELLS = 20  # as oracle_errors: fewer finite cells fit no useful trees
CHUNK_CELLS = 40_000  # cells per feature block: ~45 MB of float64 features


@dataclass(frozen=True)
class OracleMap:
    """A heading-free cost raster over one terrain's map frame, on TerrainProduct's
    convention: origin at the centre, row 0 the northern edge, column 0 the western, cell
    (row, col) centred at x = (col + 0.5 - cols / 2) c, y = (rows / 2 - row - 0.5) c."""

    cost: np.ndarray  # (rows, cols) in [0, 1]; NaN where a feature's footprint leaves the DTM
    cell_size_m: float

    @staticmethod
    def lattice_shape(product: TerrainProduct, cell_size_m: float) -> tuple[int, int]:
        """(rows, cols) of whole cells of cell_size_m inside the DTM's extent (centred on it)."""
        width_m, height_m = product.extent_m
        return int(math.floor(height_m / cell_size_m + 1e-9)), int(math.floor(width_m / cell_size_m + 1e-9))

    def cell_centres_xy_m(self) -> tuple[np.ndarray, np.ndarray]:
        """1-D x of the columns and y of the rows."""
        rows, cols = self.cost.shape
        c = self.cell_size_m
        return (np.arange(cols) + 0.5 - cols / 2) * c, (rows / 2 - np.arange(rows) - 0.5) * c

    def xy_to_rowcol(self, x_m, y_m) -> tuple[np.ndarray, np.ndarray]:
        """Fractional (row, col) of map points; integers at cell centres."""
        rows, cols = self.cost.shape
        col = np.asarray(x_m, dtype=np.float64) / self.cell_size_m + cols / 2 - 0.5
        row = rows / 2 - 0.5 - np.asarray(y_m, dtype=np.float64) / self.cell_size_m
        return row, col

    def sample(self, x_m, y_m) -> np.ndarray:
        """Cost of the cell holding each point; NaN off the map or where the cost is unknown."""
        row, col = nearest_cell(*self.xy_to_rowcol(x_m, y_m))
        rows, cols = self.cost.shape
        inside = (row >= 0) & (row < rows) & (col >= 0) & (col < cols)
        out = np.full(row.shape, np.nan)
        out[inside] = self.cost[row[inside], col[inside]]
        return out


def fit_cost_model(x: np.ndarray, tc: np.ndarray, seed: int):
    """`quality.oracle_model` fitted on the rows whose features and label are all finite."""
    ok = np.isfinite(x).all(axis=1) & np.isfinite(tc)
    if ok.sum() < MIN_TRAIN_CELLS:
        raise InputError(
            None, f"oracle source: {int(ok.sum())} training cells with finite features, need {MIN_TRAIN_CELLS}"
        )
    return q.oracle_model(seed).fit(x[ok], tc[ok])


def heading_free_cost(
    model, features: TerrainFeatures, cell_size_m: float, headings_rad: np.ndarray = HEADINGS_RAD
) -> OracleMap:
    """The mean over headings of the model's clipped prediction at every lattice cell.

    Each heading's prediction is clipped before the mean, as the label-quality oracle
    clips what it scores. A cell is NaN when any heading's features are not all finite
    (a wheel or path offset off the DTM): the model was fitted on finite rows only.
    """
    lattice = OracleMap(np.empty(OracleMap.lattice_shape(features.product, cell_size_m)), cell_size_m)
    x_cols, y_rows = lattice.cell_centres_xy_m()
    x, y = np.meshgrid(x_cols, y_rows)  # (rows, cols), row-major as the raster
    xy = np.column_stack([x.ravel(), y.ravel()])
    total, finite = np.zeros(len(xy)), np.ones(len(xy), dtype=bool)
    for yaw in headings_rad:
        for start in range(0, len(xy), CHUNK_CELLS):
            part = slice(start, start + CHUNK_CELLS)
            f = q.cell_features(
                features.rasters,
                features.product.elevation_m,
                features.product.xy_to_rowcol,
                xy[part],
                np.full(len(xy[part]), yaw),
                features.wheelbase_m,
                features.track_m,
            )
            finite[part] &= np.isfinite(f).all(axis=1)
            total[part] += np.clip(model.predict(f), 0.0, 1.0)
    cost = np.where(finite, total / len(headings_rad), np.nan)
    return OracleMap(cost.reshape(x.shape), cell_size_m)


def fit_oracle(cfg: DictConfig) -> dict[str, OracleMap]:
    """Per terrain of cfg.terrains, the oracle's cost raster from the training routes' labels."""
    from marstrav.labels import quality_inputs as qs

    features = qs.terrain_features(cfg)
    train = [b for b in qs.stored_labels(cfg) if b.segment.split == "train"]
    if not train:
        raise InputError(None, "oracle source: no training bags to fit on")
    # As the label-quality stage's default labels: they lie in the map frame only with ground-truth poses.
    in_map_frame = cfg.odometry.source == "ground_truth"
    x = np.concatenate([qs.cell_features_of(b, features[b.terrain], in_map_frame) for b in train])
    model = fit_cost_model(x, np.concatenate([b.tc for b in train]), int(cfg.seed))
    cell_size_m = float(cfg.labels.cell_size_m)
    return {terrain: heading_free_cost(model, features[terrain], cell_size_m) for terrain in cfg.terrains}


class OracleSource:
    """The oracle raster at the BEV cell centres, placed by the ground-truth pose on the
    ground plane (x, y, yaw, as the labels' BEV crops are). Cells off the raster are unknown."""

    needs_image = False

    def __init__(self, grid: BevGrid, oracle_map: OracleMap, name: str = "oracle") -> None:
        self.grid, self.oracle_map, self.name = grid, oracle_map, name

    def costmap(self, frame: NavFrame) -> tuple[np.ndarray, np.ndarray]:
        T = np.asarray(frame.T_world_base, dtype=np.float64)
        yaw_rad = math.atan2(T[1, 0], T[0, 0])  # base x axis on the ground plane
        x_m, y_m = bev_centres_in_world(self.grid, (T[0, 3], T[1, 3], yaw_rad))
        cost = self.oracle_map.sample(x_m, y_m)
        known = np.isfinite(cost)
        return np.where(known, cost, 0.5), known
