"""marstrav.data.accumulate and the observed fraction: past sweeps in the current frame, by hand."""

from __future__ import annotations

import dataclasses
from dataclasses import replace

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from marstrav.bev_grid import BevGrid
from marstrav.config_types import to_typed
from marstrav.data.accumulate import AccumulateConfig, Odometer, Sweep, SweepHistory, voxel_merge
from marstrav.data.build import BuildContext, BuildCounts, accumulated_points, scan_sweep
from marstrav.data.colour import Camera
from marstrav.data.shards import FrameMeta
from marstrav.errors import InputError
from marstrav.io.bags import CameraFrame, PointCloud, PoseSeries, Topics
from marstrav.testing.config import typed_config

S = 1_000_000_000
T0 = 1_700_000_000 * S
GRID = BevGrid(x_min_m=-2.0, x_max_m=18.0, y_min_m=-10.0, y_max_m=10.0, z_min_m=-3.0, z_max_m=3.0, cell_size_m=0.2)
# The LiDAR 0.25 m ahead of and 0.45 m above base_link, unrotated.
T_BASE_LIDAR = np.eye(4)
T_BASE_LIDAR[:3, 3] = [0.25, 0.0, 0.45]
# A 5 x 3 px camera at the base origin looking along base x (optical z = base x).
R_LINK_OPTICAL = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
T_BASE_OPTICAL = np.eye(4)
T_BASE_OPTICAL[:3, :3] = R_LINK_OPTICAL
CAMERA = Camera(
    np.array([[100.0, 0.0, 2.0], [0.0, 100.0, 1.0], [0.0, 0.0, 1.0]]), np.zeros(5), "plumb_bob", 5, 3, T_BASE_OPTICAL
)


def _turning_poses() -> PoseSeries:
    """At t0 the base is at the world origin facing +x; 1 s later at (1, 0, 0) facing +y (yaw 90 deg)."""
    quat = Rotation.from_euler("z", [[0.0], [90.0]], degrees=True).as_quat()
    return PoseSeries(np.array([T0, T0 + S]), np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]]), quat, "odom", "base_link")


# One scan per frame: no history, no voxels (the dataset's config before accumulation).
SINGLE_SCAN = AccumulateConfig(window_m=0.0, scan_spacing_m=0.1, voxel_m=0.1, odometer_bandwidth_s=0.0)


def _context(**accumulate) -> BuildContext:
    config = typed_config(
        "dataset",
        out_dir="d",
        metrics_path="m",
        lidar_stride=1,
        accumulate=dataclasses.replace(SINGLE_SCAN, **accumulate),
    )
    return BuildContext(
        config=config, grid=GRID, topics=Topics(), sampling="nearest", fill_value=0.0, seed=0, image_hw=(3, 5)
    )


def _image(stamp_ns: int, value: int) -> CameraFrame:
    return CameraFrame(stamp_ns, "camera_optical", np.full((3, 5, 3), value, np.uint8))


def test_a_past_scan_lands_where_the_poses_put_it():
    poses, ctx = _turning_poses(), _context(window_m=5.0, voxel_m=0.1)
    # The past scan, stamped t0: a point cast at t0 and one at t0 + 0.5 s, when the base was at
    # (0.5, 0, 0) with yaw 45 deg (linear position, Slerp rotation).
    past_cloud = PointCloud(
        T0, "lidar_link", np.array([[2.75, 0.0, -0.45], [0.75, 0.0, -0.45]], np.float32), None, np.array([0.0, 0.5])
    )
    past = scan_sweep(past_cloud, poses, T_BASE_LIDAR, _image(T0, 51), CAMERA, ctx, odometer_m=0.0)
    # In the base at t0 (= world): the first point 3 m ahead; the second at its own base
    # (1, 0, 0), i.e. world (0.5 + cos 45, sin 45, 0).
    c = np.sqrt(0.5)
    np.testing.assert_allclose(past.xyz, [[3.0, 0.0, 0.0], [0.5 + c, c, 0.0]], atol=1e-6)
    # Colour from the past scan's own image (51), seen by the camera at t0: the first point
    # is on the optical axis; the second, 0.71 m left at 1.21 m, is off the 5 px image.
    np.testing.assert_allclose(past.colours, [[0.2, 0.2, 0.2, 1.0], [0.0, 0.0, 0.0, 0.0]], atol=1e-6)

    now_cloud = PointCloud(T0 + S, "lidar_link", np.array([[4.75, 0.0, -0.45]], np.float32), None, np.array([0.0]))
    now = scan_sweep(now_cloud, poses, T_BASE_LIDAR, _image(T0 + S, 204), CAMERA, ctx, odometer_m=1.0)
    counts = BuildCounts()
    points = accumulated_points(now, [past], ctx, "t/r/000010", counts)
    # The base drove 1 m along x and turned left 90 deg: seen from it, world (x, y) is at
    # (y, -(x - 1)). World (3, 0) -> (0, -2): level with the rover, 2 m to its right (the
    # current camera could not see it; it keeps its t0 colour). World (0.5 + c, c) -> (c, 0.5 - c).
    expected_xyz = [[5.0, 0.0, 0.0], [0.0, -2.0, 0.0], [c, 0.5 - c, 0.0]]
    np.testing.assert_allclose(points[:, :3], expected_xyz, atol=1e-6)
    np.testing.assert_allclose(points[:, 3:], [[0.8, 0.8, 0.8, 1.0], [0.2, 0.2, 0.2, 1.0], [0, 0, 0, 0]], atol=1e-6)
    assert points.dtype == np.float32
    assert (counts.points_read, counts.points_from_past, counts.past_scans) == (3, 2, 1)


def test_past_points_outside_the_grid_box_are_cropped():
    ctx = _context(window_m=5.0)
    # The poses of _turning_poses at t0 and t1. World (-2, 0) is, from the base at t1, at
    # (0, 3); world (1, -3) is at (-3, 0): behind the grid.
    T_world_now = np.array([[0.0, -1.0, 0.0, 1.0], [1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0], [0, 0, 0, 1]])
    past = Sweep(T0, 0.0, np.eye(4), np.array([[-2.0, 0.0, 0.0], [1.0, -3.0, 0.0]]), np.zeros((2, 4), np.float32))
    now = Sweep(T0 + S, 1.0, T_world_now, np.array([[5.0, 0.0, 0.0]]), np.zeros((1, 4), np.float32))
    counts = BuildCounts()
    points = accumulated_points(now, [past], ctx, "t/r/000010", counts)
    np.testing.assert_allclose(points[:, :3], [[5.0, 0.0, 0.0], [0.0, 3.0, 0.0]], atol=1e-6)
    assert (counts.points_read, counts.points_outside_grid) == (3, 1)


def test_voxel_merge_keeps_the_scan_whole_and_the_newest_past_point_of_each_empty_voxel():
    # 0.5 m voxels from the origin. Rows 0-1: the frame's own scan, both in voxel (0, 0, 0):
    # both kept. Rows 2-6: past points newest first. Row 2 falls in (0, 0, 0) too: dropped.
    # Rows 3 and 4 share voxel (2, 0, 0): the newer, 3, stays. Row 5 is alone in (2, 0, 1).
    # Row 6 shares (-1, 0, 0) with nobody newer: stays.
    xyz = np.array(
        [
            [0.1, 0.1, 0.1],
            [0.4, 0.4, 0.4],
            [0.2, 0.3, 0.2],
            [1.1, 0.2, 0.0],
            [1.4, 0.4, 0.3],
            [1.1, 0.2, 0.6],
            [-0.1, 0.2, 0.0],
        ]
    )
    np.testing.assert_array_equal(voxel_merge(xyz, 2, 0.5, (0.0, 0.0, 0.0)), [0, 1, 3, 5, 6])
    # Counted from x = 0.25 the voxels split differently: rows 3 (x 1.1) and 4 (x 1.4) fall in
    # voxels 1 and 2 and both stay; rows 2 and 6 (x 0.2, -0.1) now share row 0's voxel -1: gone.
    np.testing.assert_array_equal(voxel_merge(xyz, 2, 0.5, (0.25, 0.0, 0.0)), [0, 1, 3, 4, 5])
    np.testing.assert_array_equal(voxel_merge(np.zeros((0, 3)), 0, 0.5, (0, 0, 0)), [])


def test_history_keeps_scans_by_spacing_and_window():
    history = SweepHistory(dataclasses.replace(SINGLE_SCAN, window_m=1.0, scan_spacing_m=0.25))
    T, xyz, colours = np.eye(4), np.zeros((0, 3)), np.zeros((0, 4), np.float32)
    joined = []
    for k, odometer_m in enumerate([0.0, 0.1, 0.3, 0.5, 0.6, 0.9, 1.2, 1.3]):
        if history.wants(odometer_m):
            history.push(Sweep(k, odometer_m, T, xyz, colours))
            joined.append(k)
    # 0.1, 0.5 and 1.3 come less than 0.25 m after the last scan that joined (0.0, 0.3, 1.2).
    assert joined == [0, 2, 4, 5, 6]
    # The scan at 0.0 left when the one at 1.2 joined: 1.2 m before it, beyond the window.
    assert len(history) == 4
    # Newest first; at 1.25 m the window reaches back to 0.25 m, at 1.35 m to 0.35 m.
    assert [s.stamp_ns for s in history.window(1.25)] == [6, 5, 4, 2]
    assert [s.stamp_ns for s in history.window(1.35)] == [6, 5, 4]
    assert [s.stamp_ns for s in history.window(2.1)] == [6]


def test_odometer_is_the_path_length_along_the_poses():
    # Base at (0,0), (3,0), (3,4) at t = 0, 1, 2 s: 3 m then 4 m.
    poses = PoseSeries(
        T0 + np.array([0, S, 2 * S]),
        np.array([[0.0, 0, 0], [3.0, 0, 0], [3.0, 4.0, 0]]),
        np.tile([0.0, 0, 0, 1], (3, 1)),
        "odom",
        "base_link",
    )
    odometer = Odometer(poses)
    assert [odometer.at(T0 + t) for t in (0, S // 2, S, 3 * S // 2, 2 * S)] == pytest.approx([0, 1.5, 3, 5, 7])


def test_odometer_on_the_smoothed_path_ignores_zigzag_jitter():
    # 0.5 m/s for 20 s at 10 Hz with +-2 cm lateral jitter alternating per pose: the raw
    # polyline is 200 * sqrt(0.05^2 + 0.04^2) = 12.81 m long, the drive 10 m.
    t = np.arange(201)
    y = 0.02 * np.where(t % 2 == 0, 1.0, -1.0)
    poses = PoseSeries(
        T0 + t * (S // 10),
        np.column_stack([0.05 * t, y, np.zeros(201)]),
        np.tile([0.0, 0, 0, 1], (201, 1)),
        "odom",
        "base_link",
    )
    assert Odometer(poses).at(T0 + 20 * S) == pytest.approx(200 * np.hypot(0.05, 0.04), rel=1e-6)
    assert Odometer(poses, bandwidth_s=2.0).at(T0 + 20 * S) == pytest.approx(10.0, rel=0.01)


def test_accumulate_config_refuses_typos_and_bad_values():
    assert not SINGLE_SCAN.enabled and dataclasses.replace(SINGLE_SCAN, window_m=0.5).enabled
    with pytest.raises(InputError, match=r"^dataset\.accumulate\.window: Key 'window' not in 'AccumulateConfig'$"):
        to_typed({"window": 2.0}, AccumulateConfig, "dataset.accumulate")
    with pytest.raises(InputError, match=r"^conf/: dataset\.accumulate\.scan_spacing_m: must be > 0, got 0\.0$"):
        typed_config("dataset", "dataset.accumulate.scan_spacing_m=0")
    config = typed_config("dataset", "dataset.accumulate.window_m=3", "dataset.accumulate.voxel_m=null")
    assert config.accumulate == AccumulateConfig(
        window_m=3.0, scan_spacing_m=0.1, voxel_m=None, odometer_bandwidth_s=2.0
    )


def test_observed_fraction_of_hand_made_frames():
    # 1 m cells, x in [-2, 3) (rows: -2, -1 behind; 0, 1 the first 2 m; 2 beyond), y in [-1, 1).
    grid = BevGrid(x_min_m=-2.0, x_max_m=3.0, y_min_m=-1.0, y_max_m=1.0, z_min_m=-1.0, z_max_m=1.0, cell_size_m=1.0)
    mask = np.zeros((5, 2), bool)
    mask[:, 0] = True  # the right column labelled: cells (i, 0), x centres -1.5 ... 2.5
    mask[1, 1] = True  # and (1, 1), behind on the left
    # Points in cells (0, 0) behind, (2, 0) ahead, (4, 1) (unlabelled), and one in (3, 0) but
    # above z_max (no pillar gets it): labelled and observed 2 of 6; behind 1 of 3; 0-2 m 1 of 2.
    points = np.zeros((4, 7), np.float32)
    points[:, :3] = [[-1.5, -0.5, 0.0], [0.2, -0.9, 0.0], [2.5, 0.5, 0.0], [1.5, -0.5, 1.0]]
    counts = BuildCounts()
    meta = FrameMeta("t/r/000000", "train", "t", "r", "r", 0.5, "r", 0)
    counts.count_frame(meta, points, mask, grid)
    # A val frame: every labelled cell observed (2 of 2, both in the first 2 m).
    val_mask = np.zeros((5, 2), bool)
    val_mask[2:4, 1] = True
    val_points = np.zeros((2, 7), np.float32)
    val_points[:, :3] = [[0.5, 0.5, 0.0], [1.5, 0.5, 0.0]]
    counts.count_frame(replace(meta, frame_id="t/r/000001", split="val"), val_points, val_mask, grid)
    assert counts.summary()["observed_fraction"] == {
        "total": round(4 / 8, 6),
        "train": round(2 / 6, 6),
        "val": 1.0,
        "test": 0.0,
        "behind_x_lt_0m": round(1 / 3, 6),
        "ahead_0_to_2m": round(3 / 4, 6),
    }
