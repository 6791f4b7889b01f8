"""Ego-frame BEV crops of the world TC map: orientation, yaw, sampling, mask."""

from pathlib import Path

import numpy as np
import pytest
import yaml

from marstrav.labels.bev import BevGrid, bev_centres_in_world, bev_label, observed_cells
from marstrav.labels.bgk import GridGeometry, TCMap, interpolate_tc_grid
from marstrav.testing.config import typed_config

ROOT = Path(__file__).resolve().parents[2]


def _hand_map():
    # 5 x 5 world map at 1 m, node [i, j] at (x, y) = (i, j), value 10 i + j.
    i, j = np.meshgrid(np.arange(5), np.arange(5), indexing="ij")
    values = (10 * i + j).astype(np.float64)
    mask = np.ones((5, 5), dtype=bool)
    return TCMap(values=values, mask=mask, support=np.ones((5, 5)), geometry=GridGeometry((0.0, 0.0), 1.0, (5, 5)))


# 3 x 3 BEV cells of 1 m centred on the rover: centres x, y in {-1, 0, 1}.
GRID = BevGrid(x_min_m=-1.5, x_max_m=1.5, y_min_m=-1.5, y_max_m=1.5, z_min_m=-3.0, z_max_m=3.0, cell_size_m=1.0)


def test_yaw_90_by_hand():
    # Rover at (2, 2) facing north (yaw 90 deg): forward (+x_base) = north (+y world),
    # left (+y_base) = west (-x world). BEV cell (x_b, y_b) -> world (2 - y_b, 2 + x_b).
    label, mask = bev_label(_hand_map(), (2.0, 2.0, np.pi / 2), GRID)
    assert mask.all()
    # label[i, j]: i along x_b = -1, 0, 1; j along y_b = -1, 0, 1.
    #   (x_b, y_b) = (1, 0)  -> world (2, 3) -> 23   (ahead = north)
    #   (0, 1)     -> world (1, 2) -> 12             (left = west)
    #   (-1, -1)   -> world (3, 1) -> 31             (behind right = south-east)
    #   (1, 1)     -> world (1, 3) -> 13
    assert label[2, 1] == 23 and label[1, 2] == 12 and label[0, 0] == 31 and label[2, 2] == 13
    expected = np.array([[31, 21, 11], [32, 22, 12], [33, 23, 13]], dtype=np.float32)
    np.testing.assert_array_equal(label, expected)


def test_yaw_0_is_a_translation():
    # Facing east: base x = world x, base y = world y; centre (2, 2) -> 22.
    label, mask = bev_label(_hand_map(), (2.0, 2.0, 0.0), GRID)
    np.testing.assert_array_equal(label, [[11, 12, 13], [21, 22, 23], [31, 32, 33]])


def test_outside_map_and_unsupported_nodes_are_masked():
    tc_map = _hand_map()
    label, mask = bev_label(tc_map, (0.0, 2.0, np.pi / 2), GRID, fill_value=0.0)
    # World x = 0 - y_b: y_b = +1 (left) -> x = -1 is off the map.
    assert not mask[:, 2].any() and (label[:, 2] == 0).all()
    assert mask[:, :2].all()
    tc_map.mask[1, 2] = False  # world (1, 2): the rover's left cell at (2, 2), yaw 90
    tc_map.values[1, 2] = np.nan
    label, mask = bev_label(tc_map, (2.0, 2.0, np.pi / 2), GRID, fill_value=-1.0)
    assert not mask[1, 2] and label[1, 2] == -1.0 and mask.sum() == 8
    assert np.isfinite(label).all()


def test_bilinear_is_exact_on_a_plane_and_respects_the_mask():
    # Plane TC = 0.5 + 0.1 x - 0.05 y on a 0.1 m map; bilinear reproduces it at any point.
    geom = GridGeometry((-3.0, -3.0), 0.1, (61, 61))
    gx, gy = np.meshgrid(geom.centres_x_m(), geom.centres_y_m(), indexing="ij")
    values = 0.5 + 0.1 * gx - 0.05 * gy
    tc_map = TCMap(values=values, mask=np.ones_like(values, dtype=bool), support=np.ones_like(values), geometry=geom)
    grid = BevGrid(-1.0, 1.0, -1.0, 1.0, z_min_m=-3.0, z_max_m=3.0, cell_size_m=0.25)
    pose = (0.33, -0.21, 0.7)
    label, mask = bev_label(tc_map, pose, grid, sampling="bilinear")
    xw, yw = bev_centres_in_world(grid, pose)
    assert mask.all()
    np.testing.assert_allclose(label, 0.5 + 0.1 * xw - 0.05 * yw, atol=1e-6)
    # One unsupported node removes exactly the BEV cells that interpolate from it.
    fi, fj = geom.fractional_index(xw, yw)
    tc_map.mask[30, 30] = False
    tc_map.values[30, 30] = np.nan
    label, mask = bev_label(tc_map, pose, grid, sampling="bilinear")
    touches = (np.floor(fi) <= 30) & (np.floor(fi) + 1 >= 30) & (np.floor(fj) <= 30) & (np.floor(fj) + 1 >= 30)
    assert touches.any()
    np.testing.assert_array_equal(mask, ~touches)
    assert np.isfinite(label).all()


def test_batched_poses_and_config_grid():
    grid = typed_config("bev")
    assert grid.shape == (100, 100)
    assert grid.centres_x_m()[0] == pytest.approx(-1.9) and grid.centres_y_m()[-1] == pytest.approx(9.9)
    rng = np.random.default_rng(0)
    ix = np.arange(0, 60)
    tc_map = interpolate_tc_grid(
        ix, np.zeros_like(ix), rng.uniform(0, 1, 60), 0.2, typed_config("labels.bgk", resolution_m=0.05)
    )
    poses = np.array([[2.0, 0.1, 0.0], [5.0, 0.1, np.pi], [8.0, 0.3, 0.2]])
    labels, masks = bev_label(tc_map, poses, grid)
    assert labels.shape == masks.shape == (3, 100, 100) and labels.dtype == np.float32
    for k in range(3):
        one, m = bev_label(tc_map, poses[k], grid)
        np.testing.assert_array_equal(labels[k], one)
        np.testing.assert_array_equal(masks[k], m)
    # Driving east along y = 0.1: ahead of the first pose is labelled, far left is not.
    assert masks[0][60, 50] and not masks[0][60, 99]


def test_bad_grid_and_sampling():
    with pytest.raises(ValueError, match="whole number"):
        BevGrid(0.0, 1.0, 0.0, 1.0, z_min_m=-3.0, z_max_m=3.0, cell_size_m=0.3)
    with pytest.raises(ValueError, match="sampling"):
        bev_label(_hand_map(), (0.0, 0.0, 0.0), GRID, sampling="cubic")
    crop = yaml.safe_load((ROOT / "conf" / "labels" / "default.yaml").read_text())["crop"]
    bev_label(_hand_map(), (2.0, 2.0, 0.0), GRID, **crop)


def test_observed_cells_bins_points_as_the_pillars_do():
    # GRID: 1 m cells, x and y in [-1.5, 1.5), z in [-3, 3). Cell (i, j) holds x in
    # [-1.5 + i, -0.5 + i): (-1.5, -1.5) is cell (0, 0), (1.49, 0.0) is (2, 1),
    # (0.0, 1.2) is (1, 2). Out: x = 1.5 (the box is half open), z = 3.0, and NaN.
    points = np.array(
        [
            [-1.5, -1.5, 0.0],
            [1.49, 0.0, 0.0],
            [0.0, 1.2, -2.9],
            [0.1, 1.3, 0.0],
            [1.5, 0.0, 0.0],
            [0.0, 0.0, 3.0],
            [np.nan, 0.0, 0.0],
        ],
        dtype=np.float32,
    )
    expected = np.zeros((3, 3), bool)
    expected[0, 0] = expected[2, 1] = expected[1, 2] = True
    np.testing.assert_array_equal(observed_cells(points, GRID), expected)
    # x, y only: no z box, so (0, 0, 3.0) now observes the centre cell (1, 1).
    expected[1, 1] = True
    np.testing.assert_array_equal(observed_cells(points[:, :2], GRID), expected)
    assert not observed_cells(np.zeros((0, 3)), GRID).any()


def test_observed_cells_are_the_cells_the_pillar_net_makes_pillars_of():
    import torch

    from marstrav.models.pillars import PillarFeatureNet

    grid = BevGrid(x_min_m=-2.0, x_max_m=18.0, y_min_m=-10.0, y_max_m=10.0, z_min_m=-3.0, z_max_m=3.0, cell_size_m=0.2)
    rng = np.random.default_rng(0)
    # Points across and just beyond the box, a quarter of them on cell edges (k * 0.2 m).
    points = rng.uniform([-3, -11, -4], [19, 11, 4], size=(4000, 3)).astype(np.float32)
    points[::4, :2] = (np.round(points[::4, :2] / 0.2) * 0.2).astype(np.float32)
    cells = (
        PillarFeatureNet(grid, use_color=False)
        .point_features(torch.from_numpy(points)[None], torch.ones(1, len(points), dtype=torch.bool))
        .flat_cell_index.numpy()
    )
    pillars = np.zeros(grid.num_cells_x * grid.num_cells_y, bool)
    pillars[cells] = True
    observed = observed_cells(points, grid)
    assert 1000 < observed.sum() < 4000
    np.testing.assert_array_equal(observed.ravel(), pillars)
