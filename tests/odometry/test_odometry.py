"""KISS-ICP over synthetic bags: gravity-aligned base poses against ground truth, bad bags."""

from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from marstrav.config_types import to_typed
from marstrav.errors import InputError
from marstrav.io.bags import TOPICS, BagError, BagWriter, ImuSeries, PointCloud, read_imu, read_odometry
from marstrav.odometry import (
    OdometryConfig,
    ground_truth_trajectory,
    kiss_icp_trajectory,
    trajectory_for_labels,
    trajectory_metrics,
)
from marstrav.odometry.gravity import level_rotation
from marstrav.odometry.kiss import (
    GyroRotations,
    LastPoseKissICP,
    kiss_config,
    lidar_odometry,
    make_kiss_icp,
    pose_stamp_ns,
)
from marstrav.testing.config import typed_config
from marstrav.testing.lidar_bag import MARS_GRAVITY_MPS2, Drive, Mounts, write_synthetic_bag

# The synthetic scene's obstacles lie within ~18 m: a 20 m range (voxel 0.2 m by
# KISS-ICP's rule) suits it, as a real config suits its sensor and site.
SCENE_OVERRIDES = {"max_range_m": 20.0}
DRIVE = Drive(duration_s=5.0)


ODOMETRY = typed_config("odometry")  # conf/odometry


def default_config(**overrides) -> OdometryConfig:
    return typed_config("odometry", **overrides)


@pytest.fixture(scope="module")
def drive_bag(tmp_path_factory) -> Path:
    """A 5 s drive: 0.6 s still, ramp to 0.5 m/s, arc at 0.15 rad/s; base rolled 1.7, pitched -2.3 deg."""
    return write_synthetic_bag(tmp_path_factory.mktemp("odometry") / "drive", DRIVE)


@pytest.fixture(scope="module")
def kiss_poses(drive_bag):
    return kiss_icp_trajectory(drive_bag, TOPICS, default_config(**SCENE_OVERRIDES))


# ---- the synthetic bag is what it claims ---------------------------------------------


def test_synthetic_imu_is_consistent_with_ground_truth_motion(drive_bag):
    """Specific force = R_world_imu^T (a - g), a from finite differences of the poses."""
    gt = read_odometry(drive_bag)
    imu = read_imu(drive_bag)
    dt = 1 / 50
    a_world = (gt.position[2:] - 2 * gt.position[1:-1] + gt.position[:-2]) / dt**2
    R_world_imu = Rotation.from_quat(gt.quaternion_xyzw[1:-1]) * Mounts().imu_rotation()
    expected = R_world_imu.inv().apply(a_world - MARS_GRAVITY_MPS2)
    at_gt = np.searchsorted(imu.stamp_ns, gt.stamp_ns[1:-1])
    # lever arm of the IMU (a few mm/s^2) and the finite differences are the only gap
    np.testing.assert_allclose(imu.accel[at_gt], expected, atol=0.02)
    assert np.linalg.norm(imu.accel[0]) == pytest.approx(3.721, abs=1e-9)


# ---- KISS-ICP in the gravity-aligned base frame --------------------------------------


def test_kiss_icp_matches_ground_truth(drive_bag, kiss_poses):
    gt = ground_truth_trajectory(drive_bag, TOPICS, ODOMETRY)
    m = trajectory_metrics(kiss_poses, gt, typed_config("odometry.metrics", segment_length_m=1.0))
    assert m.n_poses == 49 and m.n_unmatched == 0
    assert m.distance_m == pytest.approx(1.9, abs=0.05)
    assert m.ate_rmse_m < 0.04
    assert m.final_drift_pct < 5.0
    assert m.rpe_translation_pct < 5.0


def test_kiss_icp_poses_are_gravity_aligned_base_poses(drive_bag, kiss_poses):
    """Origin at the first base pose, yaw 0 there, the true roll/pitch, height kept ~0.

    A missed LiDAR tilt (15 deg) or base tilt (2.3 deg) would climb 0.5 m or 8 cm over
    the 1.9 m drive.
    """
    assert (kiss_poses.frame_id, kiss_poses.child_frame_id) == ("odom", "base_link")
    np.testing.assert_allclose(kiss_poses.position[0], 0.0, atol=1e-9)
    yaw, pitch, roll = Rotation.from_quat(kiss_poses.quaternion_xyzw[0]).as_euler("ZYX")
    assert yaw == pytest.approx(0.0, abs=1e-9)
    assert roll == pytest.approx(DRIVE.roll_rad, abs=np.radians(0.2))
    assert pitch == pytest.approx(DRIVE.pitch_rad, abs=np.radians(0.2))
    assert np.abs(kiss_poses.position[:, 2]).max() < 0.04
    # the arc turns left: the base ends up ahead (+x) and to the left (+y)
    gt_end = ground_truth_trajectory(drive_bag, TOPICS, ODOMETRY).position[-1] - [0, 0, DRIVE.base_height_m]
    np.testing.assert_allclose(kiss_poses.position[-1], gt_end, atol=0.1)


def test_pose_stamps_are_sweep_end_when_deskewed_else_sweep_middle():
    offsets = np.linspace(0.0, 0.1, 11)
    cloud = PointCloud(5_000_000_000, "lidar_link", np.zeros((11, 3), np.float32), None, offsets)
    assert pose_stamp_ns(cloud, deskewed=True) == 5_100_000_000
    assert pose_stamp_ns(cloud, deskewed=False) == 5_050_000_000
    assert pose_stamp_ns(cloud._replace(time_offset_s=None), deskewed=True) == 5_000_000_000


def _registered_twice_after_a_fake_1m_motion(initial_guess: str) -> np.ndarray:
    """Last pose after the same flat-ground scan is registered twice, the first
    registration followed by a pretended 1 m forward motion (last_delta)."""
    rng = np.random.default_rng(0)
    ground = np.column_stack([rng.uniform(-10, 10, (4000, 2)), np.zeros(4000)])
    odometry = make_kiss_icp(typed_config("odometry", initial_guess=initial_guess, max_range_m=20.0, voxel_size_m=0.5))
    odometry.register_frame(ground, np.zeros(0))
    odometry.last_delta = np.eye(4)
    odometry.last_delta[0, 3] = 1.0
    odometry.register_frame(ground, np.zeros(0))
    return odometry.last_pose


def test_last_pose_guess_does_not_carry_a_slip_along_flat_ground():
    """A plane constrains z, roll and pitch only: ICP keeps whatever x it starts from.

    KISS-ICP's constant-velocity guess starts the unchanged scan 1 m ahead and stays
    most of the way there (only the edges of the 20 m patch pull it back); starting at
    the last pose keeps the rover where it was (what the plains routes needed, README
    "Odometry settings").
    """
    assert isinstance(make_kiss_icp(typed_config("odometry")), LastPoseKissICP)
    slipped = _registered_twice_after_a_fake_1m_motion("constant_velocity")[0, 3]
    assert slipped > 0.5, f"constant-velocity guess kept only {slipped:.3f} m of the 1 m slip"
    last_pose = _registered_twice_after_a_fake_1m_motion("last_pose")
    np.testing.assert_allclose(last_pose[:3, 3], 0.0, atol=0.02)


def _constant_rate_imu(rate_radps, duration_s=2.0, hz=200) -> ImuSeries:
    n = int(duration_s * hz) + 1
    stamps = 1_000_000_000 + np.arange(n, dtype=np.int64) * (1_000_000_000 // hz)
    return ImuSeries(stamps, np.zeros((n, 3)), np.tile(np.asarray(rate_radps, float), (n, 1)), "imu_link")


def test_gyro_rotation_between_stamps_is_rate_times_time_in_the_lidar_frame():
    """0.5 rad/s about the IMU's z for 1 s turns it by 0.5 rad; a LiDAR mounted with the
    IMU's z along its -y (a 90 deg roll, R_lidar_imu = Rx(90)) sees the same 0.5 rad
    about (0, -1, 0). Outside the IMU's span the orientation is held: no rotation."""
    imu = _constant_rate_imu([0.0, 0.0, 0.5])
    same = GyroRotations(imu, np.eye(3)).between(1_200_000_000, 2_200_000_000)
    np.testing.assert_allclose(Rotation.from_matrix(same).as_rotvec(), [0.0, 0.0, 0.5], atol=1e-9)
    R_lidar_imu = Rotation.from_euler("x", 90, degrees=True).as_matrix()
    mounted = GyroRotations(imu, R_lidar_imu)
    np.testing.assert_allclose(
        Rotation.from_matrix(mounted.between(1_200_000_000, 2_200_000_000)).as_rotvec(), [0.0, -0.5, 0.0], atol=1e-9
    )
    # a quarter of a sample interval (1.25 ms) is slerped, not rounded: 0.5 x 0.00125 rad
    np.testing.assert_allclose(
        Rotation.from_matrix(mounted.between(1_000_000_000, 1_001_250_000)).as_rotvec(),
        [0.0, -0.000625, 0.0],
        atol=1e-12,
    )
    np.testing.assert_allclose(mounted.between(0, 900_000_000), np.eye(3), atol=1e-12)


def test_gyro_guess_tracks_the_synthetic_drive_and_needs_the_imu(drive_bag):
    """The arc turns 0.15 rad/s: ICP started from the gyro's turn lands on ground truth as
    the last-pose start does; without the IMU's rotations the setting is refused."""
    config = default_config(**SCENE_OVERRIDES, initial_guess="gyro")
    poses = kiss_icp_trajectory(drive_bag, TOPICS, config)
    m = trajectory_metrics(
        poses,
        ground_truth_trajectory(drive_bag, TOPICS, ODOMETRY),
        typed_config("odometry.metrics", segment_length_m=1.0),
    )
    assert m.n_poses == 49 and m.ate_rmse_m < 0.04, m
    with pytest.raises(ValueError, match="gyro needs the IMU"):
        lidar_odometry(drive_bag, TOPICS.lidar, config)


def test_initial_guess_must_be_known():
    with pytest.raises(ValueError, match="initial_guess"):
        typed_config("odometry", initial_guess="imu")


def test_level_rotation_recovers_roll_and_pitch_with_zero_yaw():
    R = Rotation.from_euler("ZYX", [0.0, 0.2, -0.3])
    up_in_base = R.inv().apply([0.0, 0.0, 3.721])
    np.testing.assert_allclose(level_rotation(up_in_base), R.as_matrix(), atol=1e-12)


def test_kiss_config_overrides_and_derives_voxel_size():
    kiss = kiss_config(typed_config("odometry", max_range_m=30.0, min_range_m=1.0, deskew=False, voxel_size_m=None))
    assert (kiss.data.max_range, kiss.data.min_range, kiss.data.deskew) == (30.0, 1.0, False)
    assert kiss.mapping.voxel_size == pytest.approx(0.3)
    assert kiss_config(typed_config("odometry", voxel_size_m=0.25)).mapping.voxel_size == 0.25
    assert kiss_config(typed_config("odometry")).mapping.voxel_size == 0.6  # the default (README, "Odometry settings")


# ---- config and source choice --------------------------------------------------------


def test_conf_file_builds_the_config_and_refuses_typos():
    assert default_config() == ODOMETRY and ODOMETRY.voxel_size_m == 0.6 and ODOMETRY.initial_guess == "gyro"
    with pytest.raises(ValueError, match=r"^odometry\.voxel_size: Key 'voxel_size' not in 'OdometryConfig'$"):
        to_typed({"voxel_size": 0.5}, OdometryConfig, "odometry")
    with pytest.raises(ValueError, match="source"):
        typed_config("odometry", source="fast_lio")


def test_trajectory_for_labels_picks_ground_truth_from_config(drive_bag):
    poses = trajectory_for_labels(drive_bag, TOPICS, typed_config("odometry", source="ground_truth"))
    gt = read_odometry(drive_bag)
    np.testing.assert_array_equal(poses.stamp_ns, gt.stamp_ns)
    np.testing.assert_array_equal(poses.position, gt.position)
    assert poses.child_frame_id == "base_link"


def test_ground_truth_of_another_frame_is_moved_to_base_link(tmp_path):
    """Odometry of lidar_link (as some rigs record it) -> base_link via /tf_static."""
    T_base_lidar = np.eye(4)
    T_base_lidar[:3, 3] = [0.3, 0.0, 0.5]
    q_lidar = Rotation.from_euler("y", 15, degrees=True)
    T_base_lidar[:3, :3] = q_lidar.as_matrix()
    T_map_base = np.eye(4)
    T_map_base[:3, 3] = [2.0, 1.0, 0.0]
    T_map_lidar = T_map_base @ T_base_lidar
    bag = tmp_path / "lidar_odom"
    with BagWriter(bag) as writer:
        writer.write_tf_static([("base_link", "lidar_link", T_base_lidar[:3, 3], q_lidar.as_quat())])
        for stamp in (1_000, 2_000):
            q = Rotation.from_matrix(T_map_lidar[:3, :3]).as_quat()
            writer.write_odometry(TOPICS.odometry, stamp, "map", "lidar_link", T_map_lidar[:3, 3], q)
    poses = ground_truth_trajectory(bag, TOPICS, ODOMETRY)
    assert poses.child_frame_id == "base_link"
    np.testing.assert_allclose(poses.position, [[2.0, 1.0, 0.0]] * 2, atol=1e-12)


# ---- bad input -----------------------------------------------------------------------


def test_bag_without_lidar_topic_is_one_line_error(tmp_path):
    bag = write_synthetic_bag(tmp_path / "no_lidar", Drive(duration_s=1.0), with_lidar=False)
    with pytest.raises(BagError, match="no LiDAR topic /livox/lidar") as err:
        kiss_icp_trajectory(bag, TOPICS, ODOMETRY)
    assert str(bag) in str(err.value) and "\n" not in str(err.value)
    assert isinstance(err.value, InputError)


def test_too_few_scans_is_one_line_error(tmp_path):
    bag = write_synthetic_bag(tmp_path / "one_scan", Drive(duration_s=0.25))
    with pytest.raises(BagError, match=r"1 scan\(s\) on /livox/lidar; odometry needs at least 2"):
        kiss_icp_trajectory(bag, TOPICS, ODOMETRY)


def test_lidar_frame_other_than_configured_is_an_error(drive_bag):
    """A wrong frame name with an extrinsic of its own would otherwise pass silently."""
    with pytest.raises(BagError, match="in frame lidar_link, but odometry.lidar_frame is imu_link"):
        kiss_icp_trajectory(drive_bag, TOPICS, typed_config("odometry", lidar_frame="imu_link"))


def test_missing_extrinsic_is_one_line_error(drive_bag):
    with pytest.raises(BagError, match="no transform chain from base_link to camera_link"):
        kiss_icp_trajectory(drive_bag, TOPICS, typed_config("odometry", imu_frame="camera_link"))


def test_rover_that_never_moves_is_reported_not_divided_by_zero(tmp_path):
    bag = write_synthetic_bag(tmp_path / "still", Drive(duration_s=1.0, speed_mps=0.0))
    poses = kiss_icp_trajectory(bag, TOPICS, default_config(**SCENE_OVERRIDES))
    # KISS-ICP jitters by ~1 cm per scan on a never-repeating pattern, without a trend
    assert np.abs(poses.position).max() < 0.05
    m = trajectory_metrics(poses, ground_truth_trajectory(bag, TOPICS, ODOMETRY), typed_config("odometry.metrics"))
    assert m.final_drift_pct is None and m.rpe_translation_pct is None
    assert m.notes and m.notes[0].startswith("stationary")
    assert m.ate_rmse_m < 0.03


def test_ground_truth_out_of_order_is_one_line_error(tmp_path):
    bag = tmp_path / "odd_odom"
    with BagWriter(bag) as writer:
        for stamp in (1_000, 1_000):
            writer.write_odometry(TOPICS.odometry, stamp, "map", "base_link", (0, 0, 0), (0, 0, 0, 1))
    with pytest.raises(BagError, match="1 pose\\(s\\) not later than the one before"):
        ground_truth_trajectory(bag, TOPICS, ODOMETRY)
