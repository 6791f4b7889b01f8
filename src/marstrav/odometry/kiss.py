"""Rover trajectory from a bag: KISS-ICP over the LiDAR scans, or the bag's ground truth.

Output frames (REP 103/105): the pose of ``base_frame`` (x forward, z up) in a
gravity-aligned ``world_frame`` whose origin is the base_link origin at the first
pose, whose z points against gravity (IMU), and whose x is the first base pose's
heading: the first pose has position (0, 0, 0) and ZYX yaw 0, with the roll and pitch
it had relative to gravity.

How it gets there. KISS-ICP reports T_lidar0_lidar, the LiDAR pose relative to the
first (tilted) LiDAR pose. With the mount T_base_lidar from /tf_static,
T_base0_base = T_base_lidar T_lidar0_lidar T_base_lidar^-1, and
T_world_base = [R_world_base0 | 0] T_base0_base, where R_world_base0 levels the first
base frame with the IMU's mean specific force over ``gravity_init_s`` (gravity.py).

Pose stamps. KISS-ICP deskews a scan to the time of its latest point, with the
constant-velocity motion of the last two poses; the first scans (no motion known
yet, or deskew off, or no per-point times) are registered as they are, which places
them near the middle of their sweep. Each pose is stamped accordingly: header stamp
plus the largest point time offset when deskewed, plus the mid offset otherwise.

ICP start. KISS-ICP starts each registration at the constant-velocity prediction;
``initial_guess: last_pose`` (`LastPoseKissICP`) starts it at the last pose, which
keeps a slow rover on near-flat ground from running away; ``gyro`` starts it at the
last pose turned by the rotation the IMU's gyro measured since the last scan
(`gyro_rotations`), a loosely coupled use of the IMU: on near-flat ground a scan
constrains yaw weakly, and the gyro knows it to a milliradian.

Nothing here looks at ground truth: KISS-ICP runs with our range, voxel, ICP-start
and deskew settings and its own defaults for everything else.
"""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
from kiss_icp.kiss_icp import KissICP
from tqdm import tqdm

from marstrav.io.bags import (
    BagError,
    PointCloud,
    PoseSeries,
    Topics,
    bag_topics,
    iter_pointclouds,
    read_extrinsic,
    read_imu,
    read_odometry,
)

from .config import OdometryConfig
from .gravity import MIN_SPECIFIC_FORCE_MPS2, level_rotation, mean_specific_force_in_base
from .trajectory import NS_PER_S, invert_transforms, path_length_m, pose_matrices, pose_series

log = logging.getLogger("marstrav")


def trajectory_for_labels(bag, topics: Topics, config: OdometryConfig) -> PoseSeries:
    """The base trajectory the labels use: ``config.source`` kiss_icp or ground_truth."""
    if config.source == "ground_truth":
        return ground_truth_trajectory(bag, topics, config)
    return kiss_icp_trajectory(bag, topics, config)


def kiss_icp_trajectory(bag, topics: Topics, config: OdometryConfig) -> PoseSeries:
    """KISS-ICP poses of base_frame in the gravity-aligned world_frame (see module doc)."""
    _scan_count(bag, topics.lidar, config.min_frames)  # fail on the LiDAR topic before anything else
    T_base_lidar = read_extrinsic(bag, config.base_frame, config.lidar_frame, topics.tf_static)
    T_base_imu = read_extrinsic(bag, config.base_frame, config.imu_frame, topics.tf_static)
    rotation_guess = None
    if config.initial_guess == "gyro":
        R_lidar_imu = T_base_lidar[:3, :3].T @ T_base_imu[:3, :3]
        rotation_guess = GyroRotations(read_imu(bag, topics.imu), R_lidar_imu)
    stamp_ns, T_lidar0_lidar = lidar_odometry(bag, topics.lidar, config, rotation_guess)
    base_motion = pose_series(
        stamp_ns,
        T_base_lidar @ T_lidar0_lidar @ invert_transforms(T_base_lidar),
        f"{config.base_frame}@first",
        config.base_frame,
    )
    R_world_base0 = initial_level(bag, topics.imu, T_base_imu[:3, :3], base_motion, config)
    T_world_base0 = np.eye(4)
    T_world_base0[:3, :3] = R_world_base0
    poses = pose_series(stamp_ns, T_world_base0 @ pose_matrices(base_motion), config.world_frame, config.base_frame)
    log.info(
        "KISS-ICP: %d poses over %.1f s, %.2f m travelled (%s)",
        len(stamp_ns),
        (stamp_ns[-1] - stamp_ns[0]) / NS_PER_S,
        path_length_m(poses.position)[-1],
        bag,
    )
    return poses


def ground_truth_trajectory(bag, topics: Topics, config: OdometryConfig) -> PoseSeries:
    """The bag's nav_msgs/Odometry, as the pose of base_frame (via /tf_static if needed)."""
    poses = read_odometry(bag, topics.odometry)
    if len(poses.stamp_ns) == 0:
        raise BagError(Path(bag), f"no messages on {topics.odometry}")
    steps = np.diff(poses.stamp_ns)
    if (steps <= 0).any():
        raise BagError(Path(bag), f"{topics.odometry}: {int((steps <= 0).sum())} pose(s) not later than the one before")
    child = poses.child_frame_id.lstrip("/") or config.base_frame
    if child == config.base_frame:
        return poses._replace(child_frame_id=config.base_frame)
    T_child_base = read_extrinsic(bag, child, config.base_frame, topics.tf_static)
    T_frame_base = pose_matrices(poses) @ T_child_base
    return pose_series(poses.stamp_ns, T_frame_base, poses.frame_id, config.base_frame)


# ---- KISS-ICP over the scans ---------------------------------------------------------


def kiss_config(config: OdometryConfig):
    """KISS-ICP's defaults (load_config(None)) with our range, voxel, deskew and threads."""
    from kiss_icp.config import load_config

    kiss = load_config(None)
    kiss.data.max_range = float(config.max_range_m)
    kiss.data.min_range = float(config.min_range_m)
    kiss.data.deskew = bool(config.deskew)
    # load_config derived its voxel from its own max_range; redo it from ours
    kiss.mapping.voxel_size = (
        float(config.voxel_size_m) if config.voxel_size_m is not None else config.max_range_m / 100.0
    )
    kiss.registration.max_num_threads = int(config.max_threads)
    return kiss


def make_kiss_icp(config: OdometryConfig) -> KissICP:
    """KISS-ICP with ``config.initial_guess``: its constant-velocity prediction, or the last
    pose (``gyro``: the last pose, turned by ``guess_delta`` set before each scan)."""
    kiss = kiss_config(config)
    return KissICP(kiss) if config.initial_guess == "constant_velocity" else LastPoseKissICP(kiss)


class LastPoseKissICP(KissICP):
    """KISS-ICP 1.3's register_frame, with the ICP started at the last pose.

    Why: a rover moves 3-9 cm per 10 Hz scan, so the constant-velocity prediction gains
    little, and on near-flat ground, where a scan constrains x, y and yaw weakly, it
    feeds every slip of the registration into the next prediction: plains training
    routes ran away to 2-3x their length (README, "Odometry settings"). Deskewing still
    uses the last registered motion, as KISS-ICP does. ``guess_delta`` (identity unless
    the caller sets it, e.g. to the gyro's rotation since the last scan) moves the start.
    """

    guess_delta = np.eye(4)

    def register_frame(self, frame, timestamps):
        frame = self.preprocessor.preprocess(frame, timestamps, self.last_delta)
        source, frame_downsample = self.voxelize(frame)
        sigma = self.adaptive_threshold.get_threshold()
        initial_guess = self.last_pose @ self.guess_delta
        new_pose = self.registration.align_points_to_map(
            points=source,
            voxel_map=self.local_map,
            initial_guess=initial_guess,
            max_correspondance_distance=3 * sigma,
            kernel=sigma,
        )
        self.adaptive_threshold.update_model_deviation(np.linalg.inv(initial_guess) @ new_pose)
        self.local_map.update(frame_downsample, new_pose)
        self.last_delta = np.linalg.inv(self.last_pose) @ new_pose
        self.last_pose = new_pose
        return frame, source


def lidar_odometry(
    bag, topic: str, config: OdometryConfig, rotation_guess: GyroRotations | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """(stamp_ns (n,), T_lidar0_lidar (n, 4, 4)): KISS-ICP over every scan on topic.

    rotation_guess: with ``initial_guess: gyro``, the LiDAR's rotation between two
    stamps from the gyro; each ICP then starts at the last pose turned by it."""
    total = _scan_count(bag, topic, config.min_frames)
    odometry = make_kiss_icp(config)
    if config.initial_guess == "gyro" and rotation_guess is None:
        raise ValueError("odometry.initial_guess gyro needs the IMU's rotations (rotation_guess)")
    stamps, poses = [], []
    for cloud in tqdm(iter_pointclouds(bag, topic), total=total, desc="KISS-ICP", unit="scan"):
        _check_frame(bag, topic, cloud.frame_id, config.lidar_frame, "lidar_frame")
        # KISS-ICP deskews with last_delta; identity (the first scans) leaves the scan as is
        moving = not np.array_equal(odometry.last_delta, np.eye(4))
        deskewed = config.deskew and _has_sweep(cloud) and moving
        stamp = pose_stamp_ns(cloud, deskewed)
        if rotation_guess is not None and stamps:
            odometry.guess_delta = np.eye(4)
            odometry.guess_delta[:3, :3] = rotation_guess.between(stamps[-1], stamp)
        odometry.register_frame(cloud.xyz.astype(np.float64), point_times_s(cloud))
        stamps.append(stamp)
        poses.append(odometry.last_pose.copy())
    stamp_ns = np.array(stamps, dtype=np.int64)
    if (np.diff(stamp_ns) <= 0).any():
        raise BagError(Path(bag), f"scans on {topic} are not in strictly increasing time order")
    return stamp_ns, np.array(poses).reshape(-1, 4, 4)


class GyroRotations:
    """The LiDAR frame's rotation between two stamps, from the gyro integrated over them.

    imu: the bag's IMU series (rates in the IMU frame); R_lidar_imu: the mount rotation
    of the IMU in the LiDAR frame. Orientation is the product of exp(w dt) over samples
    (each rate held until the next sample), slerped at the stamps; outside the IMU's span
    it is held at the ends. The rotation of the IMU frame conjugated by the mount is the
    LiDAR's: R_lidar(a)^-1 R_lidar(b) = R_li R_imu(a)^-1 R_imu(b) R_li^T.
    """

    def __init__(self, imu, R_lidar_imu: np.ndarray):
        from scipy.spatial.transform import Rotation, Slerp

        finite = np.isfinite(imu.gyro).all(axis=1)
        t_ns = np.asarray(imu.stamp_ns, dtype=np.int64)[finite]
        if len(t_ns) < 2:
            raise ValueError("initial_guess gyro needs at least 2 finite IMU samples")
        self._origin_ns = int(t_ns[0])
        t = (t_ns - self._origin_ns) / NS_PER_S
        steps = Rotation.from_rotvec(imu.gyro[finite][:-1] * np.diff(t)[:, None])
        quats = np.empty((len(t), 4))
        current = Rotation.identity()
        quats[0] = current.as_quat()
        for i, step in enumerate(steps):  # body-frame rates: right-multiply
            current = current * step
            quats[i + 1] = current.as_quat()
        self._slerp = Slerp(t, Rotation.from_quat(quats))
        self._span = (t[0], t[-1])
        self._R_li = np.asarray(R_lidar_imu, dtype=np.float64)

    def _at(self, stamp_ns: int):
        return self._slerp(np.clip((int(stamp_ns) - self._origin_ns) / NS_PER_S, *self._span))

    def between(self, stamp_a_ns: int, stamp_b_ns: int) -> np.ndarray:
        """(3, 3) rotation of the LiDAR frame at b in the LiDAR frame at a."""
        R_imu = (self._at(stamp_a_ns).inv() * self._at(stamp_b_ns)).as_matrix()
        return self._R_li @ R_imu @ self._R_li.T


def point_times_s(cloud: PointCloud) -> np.ndarray:
    """Absolute time (s) of each point, stamp + offset; empty without per-point times.

    KISS-ICP min-max normalises these per scan, so they only need to be ordered.
    """
    if cloud.time_offset_s is None:
        return np.zeros(0)
    return cloud.stamp_ns / NS_PER_S + cloud.time_offset_s.astype(np.float64)


def pose_stamp_ns(cloud: PointCloud, deskewed: bool) -> int:
    """The time a KISS-ICP pose refers to: sweep end if deskewed, sweep middle if not."""
    if not _has_sweep(cloud):
        return int(cloud.stamp_ns)
    first, last = float(cloud.time_offset_s.min()), float(cloud.time_offset_s.max())
    offset_s = last if deskewed else 0.5 * (first + last)
    return int(cloud.stamp_ns) + int(round(offset_s * NS_PER_S))


def _has_sweep(cloud: PointCloud) -> bool:
    offsets = cloud.time_offset_s
    return offsets is not None and len(offsets) > 1 and float(offsets.max()) > float(offsets.min())


def _scan_count(bag, topic: str, min_frames: int) -> int:
    topics = bag_topics(bag)
    if topic not in topics:
        have = ", ".join(topics) or "none"
        raise BagError(Path(bag), f"no LiDAR topic {topic} (topics: {have})")
    count = topics[topic][1]
    if count < min_frames:
        raise BagError(Path(bag), f"{count} scan(s) on {topic}; odometry needs at least {min_frames}")
    return count


def _check_frame(bag, topic: str, frame_id: str, expected: str, key: str) -> None:
    # a silent mismatch would apply the wrong extrinsic
    frame = frame_id.lstrip("/")
    if frame and frame != expected:
        raise BagError(Path(bag), f"{topic} is in frame {frame}, but odometry.{key} is {expected}")


# ---- gravity alignment ---------------------------------------------------------------


def initial_level(
    bag, topic: str, R_base_imu: np.ndarray, base_motion: PoseSeries, config: OdometryConfig
) -> np.ndarray:
    """R_world_base0: the first base frame levelled by the IMU's mean specific force."""
    imu = read_imu(bag, topic)
    if len(imu.stamp_ns) == 0:
        raise BagError(Path(bag), f"no messages on {topic}: the IMU gives the gravity direction")
    _check_frame(bag, topic, imu.frame_id, config.imu_frame, "imu_frame")
    force, used = mean_specific_force_in_base(imu, R_base_imu, base_motion, config.gravity_init_s)
    if used == 0:
        raise BagError(
            Path(bag),
            f"no finite IMU samples on {topic} within {config.gravity_init_s} s after the first "
            f"LiDAR pose ({base_motion.stamp_ns[0]} ns)",
        )
    magnitude = float(np.linalg.norm(force))
    if magnitude < MIN_SPECIFIC_FORCE_MPS2:
        raise BagError(Path(bag), f"mean specific force on {topic} is {magnitude:.3g} m/s^2: no gravity direction")
    up = np.round(force / magnitude, 4)
    log.info("gravity: %.3f m/s^2 from %d IMU samples, up in base %s", magnitude, used, up)
    return level_rotation(force)
