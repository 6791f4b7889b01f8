"""The navigation figure: crop box, pixel window and tint by hand; the PNG's layout."""

import numpy as np
import pytest

from marstrav.navigate.figure import crop_box_m, pixel_window, save_navigation_figure, tinted_hillshade
from marstrav.navigate.results import DriveRecord
from marstrav.testing.terrain import terrain_from_elevation


def test_crop_box_is_the_grown_bounding_box_squared_about_its_centre():
    points = np.array([[0.0, 0.0], [4.0, 1.0], [2.0, -1.0]])
    # grown by 1 m: x -1..5 (6 m), y -2..2 (4 m); squared: y -3..3 about its centre 0
    assert crop_box_m(points, 1.0, (20.0, 8.0)) == (-1.0, 5.0, -3.0, 3.0)
    # a DTM 8 m x 5 m spans x -4..4, y -2.5..2.5: the box is clipped to it
    assert crop_box_m(points, 1.0, (8.0, 5.0)) == (-1.0, 4.0, -2.5, 2.5)


def test_pixel_window_covers_the_box_with_whole_cells():
    # 10 rows x 20 cols at 0.5 m: x -5..5, y -2.5..2.5
    # x -1.2 -> col floor(-2.4 + 10) = 7, x 0.7 -> ceil(1.4 + 10) = 12
    # y 1.1 (north) -> row floor(5 - 2.2) = 2, y -0.3 -> ceil(5 + 0.6) = 6
    rows, cols, extent = pixel_window((-1.2, 0.7, -0.3, 1.1), (10, 20), 0.5)
    assert (rows, cols) == (slice(2, 6), slice(7, 12))
    assert extent == (-1.5, 1.0, -0.5, 1.5)  # cols 7..11 span x -1.5..1.0; rows 2..5 span y 1.5 down to -0.5
    rows, cols, extent = pixel_window((-9.0, 9.0, -9.0, 9.0), (10, 20), 0.5)  # past the edges: the whole grid
    assert (rows, cols, extent) == (slice(0, 10), slice(0, 20), (-5.0, 5.0, -2.5, 2.5))


def test_the_tint_blends_each_unit_colour_with_white_under_the_shade():
    shade = np.array([[0.5, 1.0]])
    classes = np.array([[0, 1]])
    colours = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    image = tinted_hillshade(shade, classes, colours, 0.4)
    # 0.5 x (0.6 + 0.4 x (1, 0, 0)) = (0.5, 0.3, 0.3); 1.0 x (0.6 + 0.4 x (0, 0, 1)) = (0.6, 0.6, 1.0)
    np.testing.assert_allclose(image, [[[0.5, 0.3, 0.3], [0.6, 0.6, 1.0]]])


def drive(pair, source, path, success=True, terrain="dunes"):
    return DriveRecord(
        terrain=terrain,
        pair_id=pair,
        source=source,
        success=success,
        status="ok" if success else "failed",
        reason=None if success else "stuck: slip",
        realised_tc=0.2,
        n_tc_cells=10,
        path_length_m=5.0,
        time_s=30.0,
        straight_line_m=4.0,
        final_goal_error_m=0.1,
        n_replans=1,
        start_xy_m=path[0],
        goal_xy_m=(path[0][0] + 4.0, path[0][1]),
        path_xy_m=list(path),
        bag=f"{pair}/{source}",
    )


def tiny_terrain():
    # 40 x 60 cells at 0.25 m: 15 m x 10 m, a bump in the middle, sand in the east half
    y, x = np.mgrid[0:40, 0:60]
    elevation = 0.5 * np.exp(-((x - 30) ** 2 + (y - 20) ** 2) / 60.0)
    product = terrain_from_elevation("dunes", elevation, 0.25)
    product.classes[:, 30:] = 2
    return product


DRIVES = [
    drive("d00", "constant", [(-4.0, 0.0), (-2.0, 0.0), (0.0, 0.0)]),
    drive("d00", "oracle", [(-4.0, 0.0), (-2.0, 1.0), (0.0, 0.0)], success=False),
    drive("d01", "constant", [(1.0, -2.0), (5.0, -2.0)]),
    drive("d01", "oracle", [(1.0, -2.0), (3.0, -1.0), (5.0, -2.0)]),
]


def test_the_figure_has_one_panel_per_pair_and_one_row_per_terrain(tmp_path):
    import matplotlib.image

    out = save_navigation_figure(DRIVES, {"dunes": tiny_terrain()}, tmp_path / "nav.png")
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # 1 row x 2 panels of 4.2 in, plus 0.8 in of legend, at 110 dpi: 924 x 550 px
    assert matplotlib.image.imread(out).shape == (550, 924, 4)
    one = save_navigation_figure(DRIVES, {"dunes": tiny_terrain()}, tmp_path / "one.png", max_pairs_per_terrain=1)
    assert matplotlib.image.imread(one).shape == (550, 462, 4)


def test_the_figure_refuses_a_terrain_it_has_no_product_for(tmp_path):
    with pytest.raises(ValueError, match=r"no terrain product for \['dunes'\]"):
        save_navigation_figure(DRIVES, {}, tmp_path / "nav.png")
    with pytest.raises(ValueError, match="no drive records"):
        save_navigation_figure([], {}, tmp_path / "nav.png")
