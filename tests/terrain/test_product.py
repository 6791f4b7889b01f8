"""The terrain product's grid: cell centres, fractional (row, col) and the cell holding a point."""

import numpy as np

from marstrav.terrain.product import TerrainProduct, nearest_cell


def product(rows=4, cols=6, resolution_m=0.5):
    z = np.zeros((rows, cols), np.float32)
    return TerrainProduct(
        name="grid",
        elevation_m=z,
        texture_rgb=np.zeros((rows, cols, 3), np.uint8),
        classes=np.zeros((rows, cols), np.uint8),
        rocks=np.zeros((0, 4)),
        resolution_m=resolution_m,
    )


def test_nearest_cell_rounds_half_up_from_centre_based_coordinates():
    row, col = nearest_cell(np.array([0.49, 0.5, -0.5, -0.51, 2.0]), np.array([1.49, 1.5, 0.0, 3.7, -0.2]))
    assert row.tolist() == [0, 1, 0, -1, 2]
    assert col.tolist() == [1, 2, 0, 4, 0]
    assert row.dtype == np.int64


def test_cell_centres_map_to_their_own_cell_and_edges_to_the_cell_beyond():
    p = product()  # 4 x 6 cells of 0.5 m: x from -1.5 to 1.5, y from -1 to 1
    x, y = p.cell_centres_xy_m()
    assert x.tolist() == [-1.25, -0.75, -0.25, 0.25, 0.75, 1.25]
    assert y.tolist() == [0.75, 0.25, -0.25, -0.75]
    # the north-west corner cell's centre, a point 5 cm inside its corner, and one just east of its edge
    row, col = nearest_cell(*p.xy_to_rowcol(np.array([-1.25, -1.45, -0.99]), np.array([0.75, 0.95, 0.75])))
    assert row.tolist() == [0, 0, 0]
    assert col.tolist() == [0, 0, 1]
