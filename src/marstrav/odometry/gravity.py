"""The gravity-aligned world frame: initial roll and pitch of the base from the IMU.

At rest an accelerometer measures the specific force f = R_world_imu^T (a - g) =
-R_imu_world g, which points up. Averaged over the first seconds of a bag (rover
still, or slow: any acceleration then tilts the estimate by about |a| / |g| rad) and
rotated into the first base frame, its direction fixes roll and pitch of that frame;
yaw is unobservable from gravity and set to 0.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from marstrav.io.bags import ImuSeries, PoseSeries

from .trajectory import NS_PER_S, covered_mask, interpolate_poses, pose_matrices

# Below this mean specific force there is no usable gravity direction (free fall, or
# an IMU that records zeros); Mars gravity is 3.72 m/s^2.
MIN_SPECIFIC_FORCE_MPS2 = 0.1


def level_rotation(up_in_base: np.ndarray) -> np.ndarray:
    """R_world_base (3x3) with yaw 0 whose world z is the measured up direction.

    ZYX Euler angles (yaw, pitch, roll) = (0, pitch, roll): R = Ry(pitch) Rx(roll), so
    R^T e_z = (-sin pitch, sin roll cos pitch, cos roll cos pitch) = up / |up|.
    """
    fx, fy, fz = np.asarray(up_in_base, dtype=np.float64) / np.linalg.norm(up_in_base)
    roll = np.arctan2(fy, fz)
    pitch = np.arctan2(-fx, np.hypot(fy, fz))
    return Rotation.from_euler("ZYX", [0.0, pitch, roll]).as_matrix()


def mean_specific_force_in_base(
    imu: ImuSeries, R_base_imu: np.ndarray, base_motion: PoseSeries, window_s: float
) -> tuple[np.ndarray, int]:
    """Mean specific force (m/s^2) in the first base frame over the first window_s.

    base_motion: poses of the base relative to its first pose (T_base0_base), so each
    sample is rotated by the base's orientation at its own time and a rover that turns
    during the window still averages correctly. Only samples the poses cover count.
    Returns the mean and the number of samples used (0: none in the window).
    """
    start_ns = int(base_motion.stamp_ns[0])
    in_window = (imu.stamp_ns <= start_ns + int(window_s * NS_PER_S)) & covered_mask(base_motion, imu.stamp_ns)
    in_window &= np.isfinite(imu.accel).all(axis=1)
    if not in_window.any():
        return np.full(3, np.nan), 0
    R_base0_base = pose_matrices(interpolate_poses(base_motion, imu.stamp_ns[in_window]))[:, :3, :3]
    f_base = imu.accel[in_window] @ np.asarray(R_base_imu).T
    f_base0 = np.einsum("nij,nj->ni", R_base0_base, f_base)
    return f_base0.mean(axis=0), int(in_window.sum())
