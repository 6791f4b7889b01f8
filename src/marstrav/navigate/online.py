"""What the rover knows while it drives: odometry scan by scan, and frames as the dataset builds them.

`OnlineOdometry` runs the odometry stage's KISS-ICP (`marstrav.odometry.kiss`, same
config: ICP start, voxel, range, gyro-turned guess) on each scan as it arrives and
gives base_link poses in ``odom``: the first base pose (the drive's start), not
gravity-levelled. With ``odometry.source: ground_truth`` (the smoke experiment, whose
24 m map is too small for KISS-ICP) the poses are the simulator's, in the same frame. The local map is 2-D and the start tilt a few degrees, so the
levelling the odometry stage adds (from the IMU's first second) would move cells by
millimetres; a live rover would not wait for it.

`OnlineFrames` builds each replanning frame with the dataset stage's own functions
(`marstrav.data.build.scan_sweep` and `accumulated_points`, `marstrav.data.accumulate`):
the scan deskewed with the odometry poses, the scans of the last ``window_m`` metres
moved into it, colours from the nearest camera frame, the image resized as stored. A
scan is used once the poses cover its whole sweep, which is one scan (0.1 s) after
it was taken: a frame is never built from extrapolated poses.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np

from marstrav.data.accumulate import Odometer, Sweep, SweepHistory
from marstrav.data.build import BuildContext, BuildCounts, accumulated_points, scan_span_ns, scan_sweep
from marstrav.data.colour import Camera, stored_image
from marstrav.data.frames import poses_cover
from marstrav.io.bags import CameraFrame, PointCloud, PoseSeries
from marstrav.odometry.config import OdometryConfig
from marstrav.odometry.kiss import GyroRotations, make_kiss_icp, point_times_s, pose_stamp_ns
from marstrav.odometry.trajectory import invert_transforms, pose_series

IMU_KEEP_S = 1.0  # gyro history kept for the ICP's rotation guess (scans are 0.1 s apart)
IMAGES_KEPT = 4  # camera frames kept for colouring (5 Hz: 0.8 s)


@dataclass
class _ImuWindow:
    """The few gyro samples `GyroRotations` needs between two scans (ImuSeries' fields)."""

    stamp_ns: np.ndarray
    gyro: np.ndarray


class OnlineOdometry:
    """KISS-ICP over scans as they come; `poses()` is the base trajectory in odom so far."""

    def __init__(self, config: OdometryConfig, T_base_lidar: np.ndarray, T_base_imu: np.ndarray) -> None:
        self.config = config
        self.kiss = make_kiss_icp(config)
        self.T_base_lidar = np.asarray(T_base_lidar, dtype=np.float64)
        self._T_lidar_base = invert_transforms(self.T_base_lidar)
        self._R_lidar_imu = self.T_base_lidar[:3, :3].T @ np.asarray(T_base_imu, dtype=np.float64)[:3, :3]
        self._imu_ns: deque[int] = deque()
        self._imu_gyro: deque[np.ndarray] = deque()
        self._stamps_ns: list[int] = []
        self._T_odom_base: list[np.ndarray] = []

    def imu(self, stamp_ns: int, gyro_radps: np.ndarray) -> None:
        self._imu_ns.append(int(stamp_ns))
        self._imu_gyro.append(np.asarray(gyro_radps, dtype=np.float64))
        while self._imu_ns and self._imu_ns[0] < stamp_ns - IMU_KEEP_S * 1e9:
            self._imu_ns.popleft()
            self._imu_gyro.popleft()

    def _rotation_guess(self, stamp_ns: int) -> np.ndarray:
        if self.config.initial_guess != "gyro" or not self._stamps_ns or len(self._imu_ns) < 2:
            return np.eye(4)
        window = _ImuWindow(np.array(self._imu_ns, dtype=np.int64), np.array(self._imu_gyro))
        guess = np.eye(4)
        guess[:3, :3] = GyroRotations(window, self._R_lidar_imu).between(self._stamps_ns[-1], stamp_ns)
        return guess

    def scan(self, cloud: PointCloud, T_world_base_now: np.ndarray) -> np.ndarray | None:
        """Register one scan; its base pose T_odom_base (4, 4), or None when its stamp is not
        later than the last (a repeated scan). T_world_base_now: the simulator's pose now,
        used only with ``source: ground_truth``."""
        if self.config.source == "ground_truth":
            return self._ground_truth(int(cloud.stamp_ns), np.asarray(T_world_base_now, dtype=np.float64))
        moving = not np.array_equal(self.kiss.last_delta, np.eye(4))
        deskewed = self.config.deskew and cloud.time_offset_s is not None and len(cloud.xyz) > 1 and moving
        stamp = pose_stamp_ns(cloud, deskewed)
        if self._stamps_ns and stamp <= self._stamps_ns[-1]:
            return None
        if self.config.initial_guess == "gyro":
            self.kiss.guess_delta = self._rotation_guess(stamp)
        self.kiss.register_frame(np.asarray(cloud.xyz, dtype=np.float64), point_times_s(cloud))
        T = self.T_base_lidar @ self.kiss.last_pose @ self._T_lidar_base
        self._stamps_ns.append(stamp)
        self._T_odom_base.append(T)
        return T

    def _ground_truth(self, stamp_ns: int, T_world_base: np.ndarray) -> np.ndarray | None:
        if self._stamps_ns and stamp_ns <= self._stamps_ns[-1]:
            return None
        if not self._stamps_ns:
            self._T_world_odom = T_world_base.copy()
        T = invert_transforms(self._T_world_odom) @ T_world_base
        self._stamps_ns.append(stamp_ns)
        self._T_odom_base.append(T)
        return T

    @property
    def latest(self) -> np.ndarray | None:
        return self._T_odom_base[-1] if self._T_odom_base else None

    def poses(self, frame_id: str, child_frame_id: str) -> PoseSeries:
        return pose_series(
            np.array(self._stamps_ns, dtype=np.int64), np.array(self._T_odom_base), frame_id, child_frame_id
        )


@dataclass(frozen=True)
class BuiltFrame:
    stamp_ns: int
    points: np.ndarray  # (n, 7) float32, shards.POINT_FIELDS
    image: np.ndarray  # (H, W, 3) uint8 at the dataset's stored size
    T_odom_base: np.ndarray  # (4, 4) at stamp_ns


class OnlineFrames:
    """Scans and images in, the newest dataset-like frame out (module doc)."""

    def __init__(self, ctx: BuildContext, camera: Camera, T_base_lidar: np.ndarray) -> None:
        self.ctx, self.camera, self.T_base_lidar = ctx, camera, np.asarray(T_base_lidar, dtype=np.float64)
        self.history = SweepHistory(ctx.config.accumulate)
        self.counts = BuildCounts()
        self._pending: deque[PointCloud] = deque()
        self._images: deque[CameraFrame] = deque(maxlen=IMAGES_KEPT)
        self._latest: tuple[Sweep, CameraFrame, list[Sweep]] | None = None
        self._used = 0

    def add_image(self, frame: CameraFrame) -> None:
        self._images.append(frame)

    def add_scan(self, cloud: PointCloud) -> None:
        self._pending.append(cloud)

    def _nearest_image(self, stamp_ns: int, poses: PoseSeries) -> CameraFrame | None:
        max_dt_ns = self.ctx.config.max_camera_dt_s * 1e9
        usable = [
            f for f in self._images if abs(f.stamp_ns - stamp_ns) <= max_dt_ns and poses_cover(poses, [f.stamp_ns])
        ]
        return min(usable, key=lambda f: abs(f.stamp_ns - stamp_ns)) if usable else None

    def update(self, poses: PoseSeries) -> None:
        """Turn every pending scan the poses now cover into a sweep (pushed when it is due)."""
        if len(poses.stamp_ns) < 2:
            return
        accumulate = self.ctx.config.accumulate
        odometer = Odometer(poses, accumulate.odometer_bandwidth_s) if accumulate.enabled else None
        while self._pending and poses_cover(poses, scan_span_ns(self._pending[0], self.ctx.config.deskew)):
            cloud = self._pending.popleft()
            image = self._nearest_image(int(cloud.stamp_ns), poses)
            if image is None:
                continue  # as the dataset skips a scan without a camera frame near it
            odometer_m = odometer.at(int(cloud.stamp_ns)) if odometer is not None else 0.0
            sweep = scan_sweep(cloud, poses, self.T_base_lidar, image, self.camera, self.ctx, odometer_m)
            past = self.history.window(odometer_m) if accumulate.enabled else []
            self._latest = (sweep, image, past)  # the frame's window excludes the sweep itself
            if accumulate.enabled and self.history.wants(odometer_m):
                self.history.push(sweep)
        # scans older than the poses' start can never be covered
        while self._pending and self._pending[0].stamp_ns < poses.stamp_ns[0]:
            self._pending.popleft()

    def latest(self) -> BuiltFrame | None:
        """The newest usable scan as a frame (points, image), or None before the first."""
        if self._latest is None:
            return None
        sweep, image, past = self._latest
        self._used += 1
        frame_id = f"navigate/{self._used:06d}"
        points = accumulated_points(sweep, past, self.ctx, frame_id, self.counts)
        return BuiltFrame(sweep.stamp_ns, points, stored_image(image.rgb, self.ctx.image_hw), sweep.T_world_base)
