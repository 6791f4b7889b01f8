"""BagRecorder: ground truth also on /tf, IMU covariances from the configured noise."""

import dataclasses
from pathlib import Path

import numpy as np
from rosbags.highlevel import AnyReader

from marstrav.io.bags import TYPESTORE, BagWriter, Topics, read_imu, read_odometry
from marstrav.sim.recorder import BagRecorder, imu_covariances
from marstrav.sim.sensors import ImuSample, PoseSample, SensorsConfig
from marstrav.testing.config import typed_config

EPOCH_S = 1_700_000_000.0


def _record(path: Path, sensors: SensorsConfig, topics: Topics) -> None:
    rng = np.random.default_rng(3)
    with BagWriter(path) as bag:
        recorder = BagRecorder(bag, topics, sensors, None, EPOCH_S)
        for k in range(40):  # 200 Hz IMU, 50 Hz ground truth, interleaved as collect does
            t = k / 200.0
            recorder.imu(ImuSample(t, "imu_link", rng.normal(0, 1, 3) + [0, 0, 3.72], rng.normal(0, 0.1, 3)))
            if k % 4 == 0:
                quat_wxyz = rng.normal(size=4)
                recorder.pose(
                    PoseSample(
                        t,
                        "base_link",
                        "map",
                        rng.normal(0, 5, 3),
                        quat_wxyz / np.linalg.norm(quat_wxyz),
                        np.array([0.8, 0, 0]),
                        np.zeros(3),
                    )
                )
        recorder.flush()


def _by_topic(path: Path) -> dict[str, list]:
    out: dict[str, list] = {}
    with AnyReader([path], default_typestore=TYPESTORE) as reader:
        for connection, log_ns, raw in reader.messages():
            out.setdefault(connection.topic, []).append((log_ns, reader.deserialize(raw, connection.msgtype)))
    return out


def test_every_ground_truth_pose_is_also_map_to_base_link_on_tf(tmp_path):
    topics = Topics(tf="/rover/tf")  # the recorder writes where topics.tf says
    _record(tmp_path / "bag", typed_config("sensors"), topics)
    truth = read_odometry(tmp_path / "bag")
    tf = _by_topic(tmp_path / "bag")["/rover/tf"]
    assert len(tf) == len(truth.stamp_ns) == 10
    for (log_ns, msg), stamp, position, quat in zip(tf, truth.stamp_ns, truth.position, truth.quaternion_xyzw):
        (t,) = msg.transforms
        assert (t.header.frame_id, t.child_frame_id) == ("map", "base_link")
        assert log_ns == stamp == t.header.stamp.sec * 10**9 + t.header.stamp.nanosec
        r, q = t.transform.translation, t.transform.rotation
        assert np.array_equal([r.x, r.y, r.z], position) and np.array_equal([q.x, q.y, q.z, q.w], quat)
    assert truth.stamp_ns[1] - truth.stamp_ns[0] == 20_000_000  # 50 Hz


def test_imu_covariances_are_the_squared_white_noise_std_and_readers_see_the_same_samples(tmp_path):
    sensors = dataclasses.replace(
        typed_config("sensors"), imu=typed_config("sensors.imu", accel_noise_std_mps2=0.02, gyro_noise_std_rps=0.003)
    )
    _record(tmp_path / "with", sensors, Topics())
    imu = _by_topic(tmp_path / "with")["/imu/data"]
    msg = imu[17][1]
    # 0.02^2 = 4e-4 (m/s^2)^2 and 0.003^2 = 9e-6 (rad/s)^2 on the diagonal, zero elsewhere
    np.testing.assert_allclose(msg.linear_acceleration_covariance, [4e-4, 0, 0, 0, 4e-4, 0, 0, 0, 4e-4], rtol=1e-12)
    np.testing.assert_allclose(msg.angular_velocity_covariance, [9e-6, 0, 0, 0, 9e-6, 0, 0, 0, 9e-6], rtol=1e-12)
    assert msg.orientation_covariance[0] == -1.0  # no orientation measured (sensor_msgs/Imu)
    assert np.array_equal(imu[0][1].linear_acceleration_covariance, msg.linear_acceleration_covariance)
    # the bias std does not enter: it is one draw per run, not per-sample noise
    biased = imu_covariances(dataclasses.replace(sensors.imu, accel_bias_std_mps2=1.0, gyro_bias_std_rps=1.0))
    for name, cov in imu_covariances(sensors.imu).items():
        assert np.array_equal(biased[name], cov)
    # the IMU reader returns the same samples, covariances or not
    with BagWriter(tmp_path / "without") as bag:
        series = read_imu(tmp_path / "with")
        bag.write_imu_batch("/imu/data", series.stamp_ns, "imu_link", series.accel, series.gyro)
    plain = read_imu(tmp_path / "without")
    assert np.array_equal(plain.stamp_ns, series.stamp_ns) and np.array_equal(plain.accel, series.accel)
    assert np.array_equal(plain.gyro, series.gyro) and plain.frame_id == series.frame_id == "imu_link"
