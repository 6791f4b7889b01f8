"""marstrav.labels.from_bag: IMU samples placed on a trajectory, counted drops, gravity."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from marstrav.errors import InputError
from marstrav.io.bags import BagWriter, PoseSeries, Topics
from marstrav.labels.from_bag import (
    TC_CELLS_COLUMNS,
    label_bag,
    label_cells_from_bag,
    tc_cells_csv,
    valid_poses,
)
from marstrav.testing.config import typed_config

S = 1_000_000_000
T0_NS = 1_000 * S
MARS_G = 3.72076
TOPICS = Topics(imu="/my/imu", odometry="/my/odom")


def _poses(stamps_s, positions, quats=None):
    stamps_ns = T0_NS + np.round(np.asarray(stamps_s) * S).astype(np.int64)
    positions = np.asarray(positions, float)
    quats = np.tile([0.0, 0.0, 0.0, 1.0], (len(stamps_ns), 1)) if quats is None else np.asarray(quats, float)
    return PoseSeries(stamps_ns, positions, quats, "odom", "base")


def _line_poses(t_end_s=1.3, speed_mps=0.5, quat=(0.0, 0.0, 0.0, 1.0)):
    """Straight drive along +x at 0.5 m/s from x = 0.025, 20 Hz, starting 0.1 s early."""
    t = np.arange(-0.1, t_end_s + 1e-9, 0.05)
    x = 0.025 + speed_mps * t
    return _poses(t, np.column_stack([x, np.zeros_like(x), np.zeros_like(x)]), np.tile(quat, (len(t), 1)))


def _write_bag(path, accel, gyro, imu_frame="imu", tf=None, dt_s=0.1):
    stamps = T0_NS + np.round(np.arange(len(accel)) * dt_s * S).astype(np.int64)
    with BagWriter(path) as bag:
        if tf is not None:
            bag.write_tf_static([tf])
        bag.write_imu_batch(TOPICS.imu, stamps, imu_frame, accel, gyro)
    return path


# ---- poses (interpolation: tests/odometry/test_trajectory.py) ------------------------


def test_invalid_poses_are_dropped_and_counted():
    poses = _poses([0.0, 1.0, 1.0, 2.0, 1.5, 3.0], np.arange(18.0).reshape(6, 3))
    poses.position[3, 1] = np.nan
    kept, dropped = valid_poses(poses)
    # 1.0 repeated, the NaN one at 2.0, 1.5 after 1.0 is still later than every kept stamp.
    assert dropped == 2
    assert ((kept.stamp_ns - T0_NS) / S).tolist() == [0.0, 1.0, 1.5, 3.0]


# ---- labels of a bag -----------------------------------------------------------------


def test_samples_outside_the_pose_span_are_counted_and_dropped(tmp_path):
    accel = np.tile([0.0, 0.0, 3.0], (12, 1))
    bag = _write_bag(tmp_path / "bag", accel, np.zeros((12, 3)))
    # Poses end at 0.75 s: IMU samples 8-11 (0.8 s ... 1.1 s) have no position.
    labels = label_bag(bag, TOPICS, typed_config("labels"), _line_poses(t_end_s=0.75))
    assert labels.report["n_outside_pose_span"] == 4
    assert labels.report["n_imu_samples"] == 12 and labels.report["n_samples_used"] == 8
    assert labels.cells.ix.tolist() == [0, 1] and labels.cells.tc_raw == pytest.approx([3.0, 3.0])


def test_cells_only_is_the_same_computation(tmp_path):
    rng = np.random.default_rng(3)
    bag = _write_bag(tmp_path / "bag", rng.normal(size=(12, 3)), rng.normal(size=(12, 3)))
    cells = label_cells_from_bag(bag, TOPICS, typed_config("labels", cell_size_m=0.2, eps_m=1e-4), _line_poses())
    np.testing.assert_array_equal(
        cells.tc_raw, label_bag(bag, TOPICS, typed_config("labels"), _line_poses()).cells.tc_raw
    )
    assert len(cells) == 3 and cells.n_samples.tolist() == [4, 4, 4]


def _specific_force_at_constant_velocity(R_world_base, R_base_imu, n):
    """What an ideal IMU reads on a rover at constant velocity: -g, in the IMU frame."""
    f_world = np.array([0.0, 0.0, MARS_G])
    return np.tile((R_world_base * R_base_imu).inv().apply(f_world), (n, 1))


def test_gravity_is_removed_with_the_imu_extrinsic_from_tf_static(tmp_path):
    # Base pitched 10 deg, IMU rolled 90 deg on its mount: the recorded force points along
    # neither z axis, and only the full chain world <- base <- imu takes gravity out.
    R_world_base = Rotation.from_euler("y", 10.0, degrees=True)
    R_base_imu = Rotation.from_euler("x", 90.0, degrees=True)
    accel = _specific_force_at_constant_velocity(R_world_base, R_base_imu, 12)
    tf = ("base", "imu", (0.1, 0.0, 0.3), R_base_imu.as_quat())
    bag = _write_bag(tmp_path / "bag", accel, np.zeros((12, 3)), tf=tf)
    config = typed_config("labels", include_gravity=False)
    labels = label_bag(bag, TOPICS, config, _line_poses(quat=R_world_base.as_quat()))
    assert labels.cells.accel_rms_mps2 == pytest.approx([0.0] * 3, abs=1e-9)
    assert labels.report["gravity"] == "removed, base->IMU rotation from /tf_static base->imu"
    # As recorded (the default), |a| is the full specific force: g.
    included = label_bag(bag, TOPICS, typed_config("labels"), _line_poses(quat=R_world_base.as_quat()))
    assert included.cells.accel_rms_mps2 == pytest.approx([MARS_G] * 3, rel=1e-12)


def test_without_tf_static_the_imu_is_taken_as_aligned_with_the_base(tmp_path):
    R_base_imu = Rotation.from_euler("x", 90.0, degrees=True)
    accel = _specific_force_at_constant_velocity(Rotation.identity(), R_base_imu, 12)  # (0, g, 0)
    bag = _write_bag(tmp_path / "bag", accel, np.zeros((12, 3)))
    labels = label_bag(bag, TOPICS, typed_config("labels", include_gravity=False), _line_poses())
    assert labels.report["gravity"].startswith("removed, base->IMU rotation from identity (")
    # (0, g, 0) + (0, 0, -g): the wrong mount leaves |a| = g sqrt(2), as identity implies.
    assert labels.cells.accel_rms_mps2 == pytest.approx([MARS_G * np.sqrt(2.0)] * 3, rel=1e-12)


def test_a_parked_rover_is_an_input_error(tmp_path):
    bag = _write_bag(tmp_path / "bag", np.ones((12, 3)), np.zeros((12, 3)))
    poses = _line_poses(speed_mps=0.0)
    poses.position[:, 0] += np.linspace(0, 0.012, len(poses.stamp_ns))  # odometry creep
    with pytest.raises(InputError) as err:
        label_bag(bag, TOPICS, typed_config("labels"), poses)
    assert str(err.value) == f"{bag}: rover never moved (0.012 m travelled; a label cell is 0.2 m)"


def test_all_samples_unusable_is_an_input_error_with_the_counts(tmp_path):
    accel = np.full((12, 3), np.nan)
    bag = _write_bag(tmp_path / "bag", accel, np.zeros((12, 3)))
    with pytest.raises(InputError) as err:
        label_bag(bag, TOPICS, typed_config("labels"), _line_poses())
    assert str(err.value).startswith(f"{bag}: no cell labelled (12 IMU samples; dropped:")
    assert "nonfinite 12" in str(err.value)


def test_a_missing_imu_topic_lists_the_topics(tmp_path):
    bag = _write_bag(tmp_path / "bag", np.ones((12, 3)), np.zeros((12, 3)))
    with pytest.raises(InputError) as err:
        label_bag(bag, Topics(imu="/imu/data"), typed_config("labels"), _line_poses())
    assert str(err.value) == f"{bag}: no topic /imu/data (topics: /my/imu)"


def test_csv_has_the_promised_columns_and_one_row_per_cell(tmp_path):
    bag = _write_bag(tmp_path / "bag", np.tile([0.0, 0.0, 3.0], (12, 1)), np.zeros((12, 3)))
    cells = label_cells_from_bag(bag, TOPICS, typed_config("labels"), _line_poses())
    text = tc_cells_csv(cells, [0.0, 0.5, 1.0])
    assert text.splitlines() == [
        ",".join(TC_CELLS_COLUMNS),
        "0.100000,0.100000,3,0,4",
        "0.300000,0.100000,3,0.5,4",
        "0.500000,0.100000,3,1,4",
    ]


def test_stamps_inside_a_long_pose_gap_are_marked():
    from marstrav.labels.from_bag import in_pose_gaps

    poses = _poses([0.0, 0.1, 0.2, 1.0, 1.1, 2.5], np.zeros((6, 3)))
    at = T0_NS + np.round(np.array([0.05, 0.2, 0.5, 1.0, 1.05, 1.2, 2.5, 3.0]) * S).astype(np.int64)
    inside, gaps = in_pose_gaps(poses, at, 0.5)
    # Gaps 0.2-1.0 s (0.8) and 1.1-2.5 s (1.4) are long; the poses' own stamps are not inside.
    assert inside.tolist() == [False, False, True, False, False, True, False, False]
    assert gaps == pytest.approx([0.8, 1.4])
    assert not in_pose_gaps(poses, at, None)[0].any()
    assert in_pose_gaps(poses, at, 1.0)[0].tolist() == [False] * 5 + [True, False, False]
