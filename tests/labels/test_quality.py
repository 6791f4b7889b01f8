"""Label-quality figures: worked numbers."""

import numpy as np
import pytest

from marstrav.labels import quality as q
from marstrav.labels.bgk import GridGeometry, TCMap
from marstrav.labels.quality_stage import to_map_frame


def _map(origin, values, mask=None, resolution=0.05):
    values = np.asarray(values, dtype=float)
    mask = np.isfinite(values) if mask is None else mask
    return TCMap(
        np.where(mask, values, np.nan), mask, mask.astype(float), GridGeometry(origin, resolution, values.shape)
    )


def test_cross_drive_errors_by_hand():
    pairs = q.PairedValues(np.array([0.1, 0.3]), np.array([0.2, 0.1]))
    got = q.cross_drive_errors(pairs, constant=0.2)
    assert got["cross_drive_mae"] == pytest.approx((0.1 + 0.2) / 2)
    # |0.1-0.2|, |0.3-0.2|, |0.2-0.2|, |0.1-0.2|
    assert got["constant_mae"] == pytest.approx(0.3 / 4)
    assert got["n_cells"] == 2


def test_shared_cells_sample_both_maps_at_label_cell_centres():
    # Two 0.2 m-resolution maps (element centres at 0.1, 0.3, ...) overlapping in x.
    a = _map((0.1, 0.1), [[0.5, 0.6], [0.7, np.nan], [0.9, 1.0]], resolution=0.2)
    b = _map((0.3, 0.1), [[0.4, 0.2], [0.1, 0.3]], resolution=0.2)
    pairs = q.shared_cells(a, b, 0.2)
    # Shared lattice x in {0.3, 0.5}, y in {0.1, 0.3}; a is unlabelled at (0.3, 0.3).
    np.testing.assert_allclose(np.sort(pairs.a), [0.7, 0.9, 1.0])
    np.testing.assert_allclose(pairs.b[np.argsort(pairs.a)], [0.4, 0.1, 0.3])


def test_curvature_of_a_circle_is_one_over_its_radius():
    theta = np.linspace(0, np.pi, 2000)
    xy = 5.0 * np.column_stack([np.cos(theta), np.sin(theta)])
    points, k = q.path_curvature_per_m(xy)
    interior = k[20:-20]
    np.testing.assert_allclose(interior, 0.2, rtol=0.01)


def test_curvature_of_a_straight_line_is_zero():
    xy = np.column_stack([np.linspace(0, 10, 50), np.linspace(0, 5, 50)])
    _, k = q.path_curvature_per_m(xy)
    np.testing.assert_allclose(k, 0.0, atol=1e-9)


def test_odometry_frame_to_map_frame():
    # Odometry x is the start heading: 1 m ahead of a start at (10, 20) facing north.
    got = to_map_frame(np.array([[1.0, 0.0], [0.0, 2.0]]), np.array([10.0, 20.0]), np.pi / 2)
    np.testing.assert_allclose(got, [[10.0, 21.0], [8.0, 20.0]], atol=1e-12)


def test_dtm_features_of_a_tilted_plane():
    res = 0.05
    x = np.arange(200) * res
    z = np.tile(x * np.tan(np.radians(10.0)), (200, 1))  # rises along columns
    rasters, names = q.dtm_feature_rasters(z, res, scales_m=(0.2,), micro_windows_m=(0.8,))
    inner = rasters[30:-30, 30:-30]
    assert names == ["slope_deg_0.2m", "roughness_m_0.2m", "step_m_0.2m", "micro_roughness_m_0.8m"]
    np.testing.assert_allclose(inner[..., 0], 10.0, atol=1e-6)
    np.testing.assert_allclose(inner[..., 1], 0.0, atol=1e-6)
    np.testing.assert_allclose(inner[..., 3], 0.0, atol=1e-6)  # a plane has no micro-relief
    # a 5-cell window spans 4 * 0.05 m along the slope
    np.testing.assert_allclose(inner[..., 2], 4 * res * np.tan(np.radians(10.0)), rtol=1e-6)


def test_micro_roughness_of_a_checkerboard_is_its_amplitude():
    # +-1 cm alternating cells: the Gaussian (sigma 4 cells) removes all but ~1e-6 of
    # it, so the residual RMS over any window is the 1 cm amplitude
    z = 0.01 * np.where((np.add.outer(np.arange(120), np.arange(120)) % 2) == 0, 1.0, -1.0)
    rasters, _ = q.dtm_feature_rasters(z, 0.05, scales_m=(), micro_windows_m=(0.8, 2.0))
    np.testing.assert_allclose(rasters[50:-50, 50:-50], 0.01, rtol=1e-3)


def test_spearman_of_a_monotone_relation_is_one():
    x = np.linspace(0, 1, 30)
    assert q.spearman_r(x, np.exp(3 * x)) == pytest.approx(1.0)
    assert q.spearman_r(x, -(x**3)) == pytest.approx(-1.0)


def test_oracle_beats_the_constant_when_the_label_follows_the_terrain():
    rng = np.random.default_rng(0)
    x_train, x_test = rng.uniform(0, 1, (2000, 2)), rng.uniform(0, 1, (500, 2))
    tc = lambda x: np.clip(0.8 * x[:, 0] ** 2, 0, 1)  # noqa: E731
    got = q.oracle_errors(x_train, tc(x_train), x_test, tc(x_test))
    # the constant (training mean 0.8/3) scores ~0.18; a regression on x0 nearly 0
    assert got["oracle_constant_mae"] == pytest.approx(np.mean(np.abs(tc(x_test) - tc(x_train).mean())))
    assert got["oracle_mae"] < 0.1 * got["oracle_constant_mae"]


def test_wheel_contacts_of_a_rover_facing_north():
    # wheelbase 0.5 m, track 0.7 m, base at (10, 20) heading +y: front-left is 0.25 m
    # ahead (north) and 0.35 m to the left (west)
    got = q.wheel_contacts_m(np.array([[10.0, 20.0]]), np.array([np.pi / 2]), 0.5, 0.7)[:, 0]
    np.testing.assert_allclose(got, [[9.65, 20.25], [10.35, 20.25], [9.65, 19.75], [10.35, 19.75]], atol=1e-12)


@pytest.mark.parametrize("yaw, pitch, roll", [(0.0, 0.1, 0.0), (np.pi / 2, 0.0, -0.1), (np.pi, -0.1, 0.0)])
def test_attitude_on_a_plane_rising_along_x(yaw, pitch, roll):
    # z = 0.1 x: facing +x the rover pitches up 0.1 m per m; facing +y its left side
    # (-x) is lower, roll -0.1; a plane has no twist
    wheels = q.wheel_contacts_m(np.array([[3.0, 4.0]]), np.array([yaw]), 0.5, 0.7)
    got = q.attitude_from_wheels(0.1 * wheels[..., 0], 0.5, 0.7)
    np.testing.assert_allclose(got, [[pitch, roll, 0.0]], atol=1e-12)


def test_twist_is_the_height_of_one_lifted_wheel():
    z = np.array([[0.04], [0.0], [0.0], [0.0]])  # the front-left wheel on a 4 cm stone
    np.testing.assert_allclose(q.attitude_from_wheels(z, 0.5, 0.7), [[0.04 / 1.0, 0.04 / 1.4, 0.04]])


def test_heading_follows_the_nearest_stretch_of_path():
    path = np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0], [2.0, 1.0], [2.0, 2.0]])  # east, then north
    got = q.heading_along_path(np.array([[0.4, 0.1], [2.1, 1.9]]), path)
    np.testing.assert_allclose(got, [0.0, np.pi / 2], atol=1e-12)


def test_points_behind_a_cell_lie_back_along_its_heading():
    xy = np.array([[1.0, 2.0], [0.0, 0.0]])
    got = q.along_heading_m(xy, np.array([0.0, np.pi / 2]), 0.4)  # east, then north
    np.testing.assert_allclose(got, [[0.6, 2.0], [0.0, -0.4]], atol=1e-12)
    np.testing.assert_allclose(q.along_heading_m(xy[:1], np.array([0.0]), -0.2), [[1.2, 2.0]], atol=1e-12)


def test_wheel_features_see_a_stone_the_cell_misses():
    # a 10 cm stone in the 5 cm cell centred at (1.675, 2.025); the rover's base 0.35 m to
    # its right and 0.25 m ahead of it, so heading east its rear-left wheel is on the stone
    res = 0.05
    z = np.zeros((80, 80))
    z[40, 33] = 0.1

    def to_rowcol(x, y):  # integers at cell centres, as TerrainProduct.xy_to_rowcol
        return np.asarray(y) / res - 0.5, np.asarray(x) / res - 0.5

    base = np.array([[1.925, 1.675]])
    assert q.features_at(z[..., None], to_rowcol(*base.T))[0, 0] == 0.0  # the cell itself is flat
    east = q.wheel_features(z[..., None], z, to_rowcol, base, np.array([0.0]), 0.5, 0.7)
    # max and mean over the wheels 0.1 and 0.025; pitch -0.1 / (2 x 0.5); roll 0.1 / (2 x 0.7); twist 0.1
    np.testing.assert_allclose(east, [[0.1, 0.025, -0.1, 0.1 / 1.4, 0.1]], atol=1e-12)
    north = q.wheel_features(z[..., None], z, to_rowcol, base, np.array([np.pi / 2]), 0.5, 0.7)
    np.testing.assert_allclose(north, 0.0, atol=1e-12)  # heading north, no wheel meets it


def test_features_at_takes_the_nearest_cell_centre():
    # integers at centres: 2.4 and 2.6 lie in cells 2 and 3; -0.6 and rows/cols beyond are off
    raster = np.arange(16, dtype=float).reshape(4, 4, 1)
    got = q.features_at(raster, (np.array([2.4, 2.6, 0.0, -0.6, 3.49]), np.array([1.0, 1.0, 3.4, 0.0, 3.6])))[:, 0]
    np.testing.assert_array_equal(got[:3], [9.0, 13.0, 3.0])
    assert np.isnan(got[3]) and np.isnan(got[4])
