"""Sensor samples -> one ROS 2 bag (the seam: everything after reads only bags)."""

from __future__ import annotations

import numpy as np

from marstrav.io.bags import BagWriter, Topics
from marstrav.sim.sensors import (
    CameraFrame,
    CameraIntrinsics,
    ImuConfig,
    ImuSample,
    LidarScan,
    PoseSample,
    SensorsConfig,
    static_transforms,
)


def stamp_ns(epoch_s: float, t_s: float) -> int:
    """ROS stamp of simulation time `t_s`, counted from a fixed epoch (same bags each run)."""
    return int(round((epoch_s + t_s) * 1e9))


def wxyz_to_xyzw(quat_wxyz: np.ndarray) -> np.ndarray:
    return np.asarray(quat_wxyz, dtype=float)[[1, 2, 3, 0]]


def imu_covariances(imu: ImuConfig) -> dict[str, np.ndarray]:
    """sensor_msgs/Imu covariances (3x3, row-major) of the simulated IMU's white noise.

    Diagonal (noise std)^2, axes independent, as Imu draws them. The turn-on bias is left
    out: it is one draw per run, the same in every sample, not the independent per-sample
    error a consumer takes this field for (averaging n samples divides that variance by n;
    a bias does not average out), and estimators carry a bias as a state of its own.
    Orientation: none is measured, so imu_msg writes orientation_covariance[0] = -1.
    """
    return {
        "linear_acceleration_covariance": np.eye(3) * imu.accel_noise_std_mps2**2,
        "angular_velocity_covariance": np.eye(3) * imu.gyro_noise_std_rps**2,
    }


class BagRecorder:
    """Writes each sensor's samples to its topic; IMU samples go out in one batch.

    Ground-truth poses go out twice: nav_msgs/Odometry on topics.odometry and
    map -> base_link on topics.tf at the same stamp, so a viewer can place the scans.
    """

    def __init__(
        self, bag: BagWriter, topics: Topics, sensors: SensorsConfig, intrinsics: CameraIntrinsics, epoch_s: float
    ):
        self.bag, self.topics, self.sensors, self.intrinsics, self.epoch_s = bag, topics, sensors, intrinsics, epoch_s
        self.imu_stamps: list[int] = []
        self.imu_accel: list[np.ndarray] = []
        self.imu_gyro: list[np.ndarray] = []
        self.counts = {"lidar": 0, "camera": 0, "imu": 0, "odometry": 0}

    def write_static_transforms(self) -> None:
        self.bag.write_tf_static(
            [(parent, child, xyz, wxyz_to_xyzw(quat)) for parent, child, xyz, quat in static_transforms(self.sensors)]
        )

    def lidar(self, scan: LidarScan) -> None:
        self.bag.write_pointcloud(
            self.topics.lidar,
            stamp_ns(self.epoch_s, scan.stamp_s),
            scan.frame_id,
            scan.points_m,
            scan.intensity,
            scan.time_offset_s,
        )
        self.counts["lidar"] += 1

    def camera(self, frame: CameraFrame) -> None:
        stamp = stamp_ns(self.epoch_s, frame.stamp_s)
        self.bag.write_image(self.topics.camera, stamp, frame.frame_id, frame.rgb)
        k = self.intrinsics  # a real driver publishes CameraInfo with every image
        self.bag.write_camera_info(
            self.topics.camera_info, stamp, frame.frame_id, k.width_px, k.height_px, k.K, k.D, k.distortion_model
        )
        self.counts["camera"] += 1

    def imu(self, sample: ImuSample) -> None:
        self.imu_stamps.append(stamp_ns(self.epoch_s, sample.stamp_s))
        self.imu_accel.append(sample.specific_force_mps2)
        self.imu_gyro.append(sample.angular_rate_rps)
        self.counts["imu"] += 1

    def pose(self, sample: PoseSample) -> None:
        # Covariances stay zero: this is the simulator's exact state, so a variance of 0 is
        # the truth, not "unknown"; any positive number would be invented.
        stamp, quat = stamp_ns(self.epoch_s, sample.stamp_s), wxyz_to_xyzw(sample.quat_wxyz)
        self.bag.write_odometry(
            self.topics.odometry,
            stamp,
            sample.parent_frame_id,
            sample.frame_id,
            sample.position_m,
            quat,
            sample.linear_velocity_mps,
            sample.angular_velocity_rps,
        )
        self.bag.write_tf(stamp, sample.parent_frame_id, sample.frame_id, sample.position_m, quat, topic=self.topics.tf)
        self.counts["odometry"] += 1

    def flush(self) -> None:
        if self.imu_stamps:
            self.bag.write_imu_batch(
                self.topics.imu,
                np.array(self.imu_stamps),
                self.sensors.imu.frame_id,
                np.array(self.imu_accel),
                np.array(self.imu_gyro),
                **imu_covariances(self.sensors.imu),
            )
