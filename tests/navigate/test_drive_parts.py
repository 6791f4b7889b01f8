"""The drive loop's small pieces, with numbers worked by hand."""

import numpy as np
import pytest

from marstrav.configs.navigate import LocalMapConfig
from marstrav.navigate.bag import local_map_grid, path_msg
from marstrav.navigate.drive import decimated_path, sensor_rig, to_odom, xy_yaw
from marstrav.navigate.local_map import LocalCostMap
from marstrav.navigate.pairs import draw_pairs, inside_box
from marstrav.navigate.realised import mean_cell_tc
from marstrav.navigate.sources import ConstantSource, NavFrame, PredictorSource, occupied_cells
from marstrav.testing.config import typed_config


def test_decimated_path_keeps_a_point_every_spacing_and_the_end():
    path = np.column_stack([np.round(np.arange(0.0, 1.01, 0.1), 10), np.zeros(11)])  # 0, 0.1, ..., 1.0
    kept = decimated_path(path, 0.25)  # the first point 0.25 or more past the last kept
    np.testing.assert_allclose(kept[:, 0], [0.0, 0.3, 0.6, 0.9, 1.0], atol=1e-9)
    tail = np.array([[0.0, 0.0], [0.3, 0.0], [0.35, 0.0]])  # the end is kept though 0.05 from the last
    np.testing.assert_allclose(decimated_path(tail, 0.2), [[0.0, 0.0], [0.3, 0.0], [0.35, 0.0]])


def test_to_odom_puts_the_start_at_the_origin_facing_x():
    start = (2.0, 1.0, np.pi / 2)  # at (2, 1) facing +y
    np.testing.assert_allclose(to_odom((2.0, 3.0), start), [2.0, 0.0], atol=1e-12)  # 2 m ahead
    np.testing.assert_allclose(to_odom((1.0, 1.0), start), [0.0, 1.0], atol=1e-12)  # 1 m to the left


def test_xy_yaw_of_a_pose_matrix():
    T = np.eye(4)
    c, s = np.cos(0.3), np.sin(0.3)
    T[:2, :2] = [[c, -s], [s, c]]
    T[:3, 3] = [1.5, -2.0, 0.1]
    assert xy_yaw(T) == pytest.approx((1.5, -2.0, 0.3))


def test_sensor_rig_matches_the_configured_mounts():
    sensors = typed_config("sensors")
    T_base_lidar, T_base_imu, camera = sensor_rig(sensors)
    np.testing.assert_allclose(T_base_lidar[:3, 3], sensors.lidar.extrinsic.xyz_m)
    np.testing.assert_allclose(T_base_lidar[:3, :3], sensors.lidar.extrinsic.rotation(), atol=1e-9)
    np.testing.assert_allclose(T_base_imu[:3, 3], sensors.imu.extrinsic.xyz_m)
    # the optical z axis (viewing direction) is the camera link's x axis in base_link
    np.testing.assert_allclose(camera.T_base_optical[:3, 2], sensors.camera.extrinsic.rotation()[:, 0], atol=1e-9)
    assert (camera.width_px, camera.height_px) == (sensors.camera.width_px, sensors.camera.height_px)


def test_mean_cell_tc_ignores_non_finite_cells():
    cost = mean_cell_tc(np.array([0.1, 0.3, np.nan, 0.8]))
    assert cost.mean_tc == pytest.approx(0.4) and cost.n_cells == 3
    assert mean_cell_tc(np.array([])).mean_tc is None


def test_local_map_grid_covers_the_maps_cells_in_odom():
    local = LocalCostMap(LocalMapConfig(side_m=2.0, cell_size_m=0.2, fusion="latest"), centre_xy_m=(5.0, -1.0))
    grid = local_map_grid(local)
    assert grid.shape == (10, 10)
    np.testing.assert_allclose(grid.centres_x_m(), local.centres_x_m(), atol=1e-9)
    np.testing.assert_allclose(grid.centres_y_m(), local.centres_y_m(), atol=1e-9)


def test_path_message_poses_face_along_the_path():
    msg = path_msg(5, "odom", np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]]))
    assert msg.header.frame_id == "odom" and len(msg.poses) == 3
    yaws = [2 * np.arctan2(p.pose.orientation.z, p.pose.orientation.w) for p in msg.poses]
    np.testing.assert_allclose(yaws, [0.0, np.pi / 2, np.pi / 2], atol=1e-12)
    assert msg.poses[2].pose.position.x == 1.0 and msg.poses[2].pose.position.y == 1.0


class _AllFree:
    """A hazard map whose every cell is free (HazardMap's lookup face)."""

    free = None

    def lookup(self, mask, x_m, y_m):
        return np.ones(len(np.atleast_1d(x_m)), dtype=bool)


def test_pairs_lie_in_the_box_at_the_asked_distances_and_repeat():
    box = [10.0, 20.0, -30.0, 30.0]
    pairs = draw_pairs("plains", _AllFree(), box, 6, 10.0, 25.0, seed=3)
    assert [p.pair_id for p in pairs] == [f"plains-nav{k:02d}" for k in range(6)]
    for p in pairs:
        assert inside_box(*p.start_xy_m, box) and inside_box(*p.goal_xy_m, box)
        assert 10.0 <= p.straight_line_m <= 25.0
        heading = np.arctan2(p.goal_xy_m[1] - p.start_xy_m[1], p.goal_xy_m[0] - p.start_xy_m[0])
        assert np.cos(heading - p.start_yaw_rad) == pytest.approx(1.0)  # facing the goal
    assert pairs == draw_pairs("plains", _AllFree(), box, 6, 10.0, 25.0, seed=3)
    assert pairs != draw_pairs("plains", _AllFree(), box, 6, 10.0, 25.0, seed=4)


def test_a_box_too_small_for_the_distance_is_an_input_error():
    from marstrav.errors import InputError

    with pytest.raises(InputError, match="no start-goal pair"):
        draw_pairs("plains", _AllFree(), [0.0, 2.0, 0.0, 2.0], 1, 10.0, 25.0, seed=0)


def _frame(points):
    return NavFrame(0, points, None, np.eye(4), np.eye(4))


def test_constant_source_knows_every_cell_and_a_points_source_only_cells_with_points():
    grid = typed_config("bev")
    cost, known = ConstantSource(grid, 0.25).costmap(_frame(np.zeros((0, 7), np.float32)))
    assert cost.shape == grid.shape and np.all(cost == 0.25) and known.all()

    class Half:
        def predict(self, xyz, valid):
            return np.full(grid.shape, 1.5)  # clipped to 1

    points = np.zeros((2, 7), np.float32)
    points[:, 0] = [grid.x_min_m + 0.5 * grid.cell_size_m, grid.x_min_m + 2.5 * grid.cell_size_m]
    points[:, 1] = grid.y_min_m + 0.5 * grid.cell_size_m
    cost, known = PredictorSource(grid, Half(), "geometric").costmap(_frame(points))
    assert np.all(cost == 1.0)
    assert np.argwhere(known).tolist() == [[0, 0], [2, 0]]
    assert occupied_cells(points, grid).sum() == 2
    with pytest.raises(ValueError):
        ConstantSource(grid, 1.5)
