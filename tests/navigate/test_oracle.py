"""The oracle costmap source: raster geometry, BEV sampling at a pose, heading averaging."""

import math
from types import SimpleNamespace

import numpy as np
import pytest

from marstrav.bev_grid import BevGrid
from marstrav.errors import InputError
from marstrav.labels.quality_inputs import TerrainFeatures
from marstrav.navigate.oracle import OracleMap, OracleSource, fit_cost_model, heading_free_cost
from marstrav.testing.terrain import terrain_from_elevation


def _numbered_map() -> OracleMap:
    # 10 x 10 cells of 1 m over x, y in [-5, 5]; cell (row, col) costs (10 row + col) / 100
    return OracleMap(np.add.outer(10 * np.arange(10), np.arange(10)) / 100.0, 1.0)


def _pose(x_m: float, y_m: float, yaw_rad: float, pitch_rad: float = 0.0) -> SimpleNamespace:
    cy, sy, cp, sp = math.cos(yaw_rad), math.sin(yaw_rad), math.cos(pitch_rad), math.sin(pitch_rad)
    T = np.eye(4)
    T[:3, :3] = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]]) @ np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    T[:3, 3] = x_m, y_m, 0.3
    return SimpleNamespace(T_world_base=T)  # the one NavFrame field the oracle reads


def test_sample_reads_the_cell_holding_each_point():
    # 2 x 3 cells of 1 m: column centres x = -1, 0, 1; row centres y = 0.5 (north), -0.5
    m = OracleMap(np.array([[0.1, 0.2, 0.3], [0.4, 0.5, 0.6]]), 1.0)
    got = m.sample(np.array([1.2, -1.49, 0.6, 0.0, 1.6, 0.0]), np.array([-0.7, 0.9, 0.01, -0.2, 0.0, 1.01]))
    # (0.6, 0.01) is in the cell centred at (1, 0.5), (0, -0.2) in the one at (0, -0.5)
    np.testing.assert_allclose(got[:4], [0.6, 0.1, 0.3, 0.5])
    assert np.isnan(got[4:]).all()  # east of x = 1.5, north of y = 1


def test_lattice_holds_whole_cells_of_the_dtm_extent():
    product = terrain_from_elevation("t", np.zeros((81, 80)), 0.05)  # 4.05 m north-south, 4.0 m east-west
    assert OracleMap.lattice_shape(product, 0.2) == (20, 20)


def test_source_places_the_bev_cells_with_the_ground_truth_pose():
    grid = BevGrid(-1.0, 3.0, -1.0, 1.0, -1.0, 1.0, 1.0)  # centres x -0.5 .. 2.5, y -0.5, 0.5
    source = OracleSource(grid, _numbered_map())
    # facing north from (2, -1): cell (3, 0) at base (2.5, -0.5) lies 2.5 m north and
    # 0.5 m east, at (2.5, 1.5): column 2.5 / 1 + 5 - 0.5 = 7, row 5 - 0.5 - 1.5 = 3
    cost, known = source.costmap(_pose(2.0, -1.0, math.pi / 2))
    assert cost.shape == grid.shape and known.all()
    assert cost[3, 0] == pytest.approx(0.37)
    # cell (0, 1) at base (-0.5, 0.5): 0.5 m south and west, (1.5, -1.5): row 6, column 6
    assert cost[0, 1] == pytest.approx(0.66)
    # pitched 20 deg the cells still lie at full distance on the ground plane
    pitched, _ = source.costmap(_pose(2.0, -1.0, math.pi / 2, pitch_rad=math.radians(20)))
    np.testing.assert_array_equal(pitched, cost)
    assert source.needs_image is False and source.name == "oracle"


def test_cells_off_the_map_are_unknown():
    grid = BevGrid(-1.0, 3.0, -1.0, 1.0, -1.0, 1.0, 1.0)
    # facing east from (4, 0): cells at base x 0.5 .. 2.5 reach x 4.5 .. 6.5, past the edge at 5
    cost, known = OracleSource(grid, _numbered_map()).costmap(_pose(4.0, 0.0, 0.0))
    np.testing.assert_array_equal(known, [[True, True], [True, True], [False, False], [False, False]])
    assert cost[0, 0] == pytest.approx(0.58)  # (3.5, -0.5): row 5, column 8
    np.testing.assert_array_equal(cost[2:], 0.5)


class _WallModel:
    """Cost 1.5 when a wheel of the rover on the cell stands on the wall, else -0.5."""

    def predict(self, x):
        # column 0: the raster at the cell; 1: its max over the four wheels (quality.cell_features).
        # Finite on NaN features, as gradient boosting is: the raster must mask them itself.
        return 2.0 * np.nan_to_num(x[:, 1]) - 0.5


def test_raster_is_the_mean_over_headings_of_the_clipped_prediction():
    # 4 m x 4 m of 1 cm DTM cells; the only raster is 1 east of x = 0.35 m (a wall), 0 west
    res = 0.01
    product = terrain_from_elevation("t", np.zeros((400, 400)), res)
    x_cols, _ = product.cell_centres_xy_m()
    wall = np.broadcast_to((x_cols > 0.35).astype(np.float32), (400, 400))[..., None]
    features = TerrainFeatures(wall, ["wall"], product, {}, wheelbase_m=0.6, track_m=0.4)
    got = heading_free_cost(_WallModel(), features, 0.2)
    assert got.cost.shape == (20, 20)
    # wheels reach 0.3 |cos| + 0.2 |sin| east of the cell: 0.3 m at 0 and 180 deg, 0.354 m
    # on the diagonals, 0.2 m at 90 and 270 deg. Column 10 (x = 0.1 m, 0.25 m short of
    # the wall) meets it at six headings of eight: clipped 1 six times, 0 twice: 0.75 (the
    # mean before clipping would be 1). Column 11 (x = 0.3 m) meets it at all eight,
    # column 9 (x = -0.1 m) at none.
    interior = got.cost[5:15]  # rows y = 0.9 .. -0.9 m: every footprint on the DTM
    np.testing.assert_allclose(interior[:, 9:13], np.tile([0.0, 0.75, 1.0, 1.0], (10, 1)))
    # the corner cell (-1.9, 1.9): a wheel 0.3 m ahead is off the DTM at heading 180
    assert np.isnan(got.cost[0, 0])


def test_fit_drops_cells_without_a_finite_label_or_feature():
    rng = np.random.default_rng(0)
    x = rng.uniform(0.0, 1.0, (300, 2))
    tc = np.where(x[:, 0] > 0.5, 0.8, 0.1)
    tc[:5] = np.nan  # a NaN label would stop the fit
    model = fit_cost_model(x, tc, seed=0)
    np.testing.assert_allclose(model.predict(np.array([[0.2, 0.5], [0.8, 0.5]])), [0.1, 0.8], atol=0.02)
    x[24:] = np.nan  # 24 finite rows, 5 of them unlabelled: 19, one short of the minimum
    with pytest.raises(InputError, match="19 training cells"):
        fit_cost_model(x, tc, seed=0)
