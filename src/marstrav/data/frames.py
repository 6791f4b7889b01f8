"""One LiDAR scan in base_link at its stamp: deskew with the poses, crop, cap, pose vector.

The paper writes the points in the LiDAR frame; the BEV grid (labels and network) is
in ``base_link``, so the dataset transforms each scan once, here. A scan is swept over
about 0.1 s while the rover drives, so each point is moved into the base frame of the
scan's stamp t0 with the rover's motion from the poses (SE(3) interpolation):

    p_base(t0) = T_wb(t0)^-1 T_wb(t_i) T_bl p_l

with T_wb the base_link pose in the odometry frame, T_bl the LiDAR mount (/tf_static)
and t_i the point's own time. Points of one time slice share one transform, so the
poses are interpolated once per distinct point time, not once per point.
"""

from __future__ import annotations

import zlib

import numpy as np

from marstrav.bev_grid import BevGrid
from marstrav.io.bags import PoseSeries
from marstrav.odometry import covered_mask, interpolate_poses
from marstrav.odometry.trajectory import NS_PER_S, invert_transforms, pose_matrices


def point_stamps_ns(stamp_ns: int, time_offset_s: np.ndarray | None, n_points: int) -> np.ndarray:
    """(n,) int64 absolute time of each point: the scan stamp plus its offset (0 without offsets)."""
    if time_offset_s is None:
        return np.full(n_points, int(stamp_ns), dtype=np.int64)
    offsets_ns = np.rint(np.asarray(time_offset_s, dtype=np.float64) * NS_PER_S).astype(np.int64)
    return np.int64(stamp_ns) + offsets_ns


def poses_cover(poses: PoseSeries, stamps_ns) -> bool:
    """True when every stamp lies inside the pose series' time span (no extrapolation)."""
    stamps_ns = np.atleast_1d(np.asarray(stamps_ns, dtype=np.int64))
    return bool(covered_mask(poses, stamps_ns).all())


def poses_window(poses: PoseSeries, start_ns: int, end_ns: int) -> PoseSeries:
    """The poses needed to interpolate inside [start_ns, end_ns]: those inside plus one each side.

    Keeps the interpolation of one scan independent of the length of the whole drive.
    """
    first = max(int(np.searchsorted(poses.stamp_ns, start_ns, side="right")) - 1, 0)
    last = min(int(np.searchsorted(poses.stamp_ns, end_ns, side="left")) + 1, len(poses.stamp_ns))
    keep = slice(first, last)
    return poses._replace(
        stamp_ns=poses.stamp_ns[keep], position=poses.position[keep], quaternion_xyzw=poses.quaternion_xyzw[keep]
    )


def motion_since(poses: PoseSeries, ref_stamp_ns: int, stamps_ns) -> np.ndarray:
    """(k, 4, 4) T_b(ref)_b(t) = T_wb(ref)^-1 T_wb(t): the base at each t seen from the base at ref."""
    stamps_ns = np.atleast_1d(np.asarray(stamps_ns, dtype=np.int64))
    window = poses_window(poses, min(int(stamps_ns.min()), ref_stamp_ns), max(int(stamps_ns.max()), ref_stamp_ns))
    T_world_base = pose_matrices(interpolate_poses(window, np.concatenate([[ref_stamp_ns], stamps_ns])))
    return invert_transforms(T_world_base[:1]) @ T_world_base[1:]


def deskew_to_base(
    xyz_lidar: np.ndarray, stamps_ns: np.ndarray, ref_stamp_ns: int, poses: PoseSeries, T_base_lidar: np.ndarray
) -> np.ndarray:
    """(n, 3) float64 points in base_link at ref_stamp_ns: p = T_wb(t0)^-1 T_wb(t_i) T_bl p_l.

    xyz_lidar (n, 3) in the LiDAR frame, stamps_ns (n,) each point's time; every stamp and
    ref_stamp_ns must lie inside the poses' span (`poses_cover`).
    """
    xyz = np.asarray(xyz_lidar, dtype=np.float64).reshape(-1, 3)
    if len(xyz) == 0:
        return xyz
    times_ns, slice_of_point = np.unique(np.asarray(stamps_ns, dtype=np.int64), return_inverse=True)
    per_slice = motion_since(poses, int(ref_stamp_ns), times_ns) @ T_base_lidar
    R, t = per_slice[slice_of_point, :3, :3], per_slice[slice_of_point, :3, 3]
    return np.einsum("nij,nj->ni", R, xyz) + t


def to_base(xyz_lidar: np.ndarray, T_base_lidar: np.ndarray) -> np.ndarray:
    """(n, 3) float64 points in base_link without motion: T_bl p_l (deskew off)."""
    xyz = np.asarray(xyz_lidar, dtype=np.float64).reshape(-1, 3)
    return xyz @ T_base_lidar[:3, :3].T + T_base_lidar[:3, 3]


def inside_grid_box(xyz_base: np.ndarray, grid: BevGrid) -> np.ndarray:
    """(n,) True for points inside the grid's [min, max) box on x, y and z (the pillar volume)."""
    x, y, z = xyz_base[:, 0], xyz_base[:, 1], xyz_base[:, 2]
    return (
        (x >= grid.x_min_m)
        & (x < grid.x_max_m)
        & (y >= grid.y_min_m)
        & (y < grid.y_max_m)
        & (z >= grid.z_min_m)
        & (z < grid.z_max_m)
    )


def subsample_indices(n_points: int, max_points: int | None, seed: int, frame_id: str) -> np.ndarray:
    """Sorted indices of at most max_points of n_points, drawn without replacement.

    Seeded by (seed, frame_id) only, so a frame keeps the same points whatever else is
    in the dataset and in whatever order it is built.
    """
    if max_points is None or n_points <= max_points:
        return np.arange(n_points)
    rng = np.random.default_rng([int(seed), zlib.crc32(frame_id.encode())])
    return np.sort(rng.choice(n_points, size=int(max_points), replace=False))


def yaw_from_quaternion(quaternion_xyzw) -> float:
    """Heading (rad) of the base x axis on the ground plane: ZYX yaw, atan2(R10, R00)."""
    x, y, z, w = (float(v) for v in quaternion_xyzw)
    return float(np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z)))


def pose_at(poses: PoseSeries, stamp_ns: int) -> np.ndarray:
    """(7,) float64 x, y, z, qx, qy, qz, qw of base_link at stamp_ns (interpolated)."""
    window = poses_window(poses, stamp_ns, stamp_ns)
    at = interpolate_poses(window, np.array([stamp_ns], dtype=np.int64))
    return np.concatenate([at.position[0], at.quaternion_xyzw[0]])


def pose_matrix_at(poses: PoseSeries, stamp_ns: int) -> np.ndarray:
    """(4, 4) T_wb of base_link at stamp_ns (interpolated)."""
    window = poses_window(poses, stamp_ns, stamp_ns)
    return pose_matrices(interpolate_poses(window, np.array([stamp_ns], dtype=np.int64)))[0]


def pose_xy_yaw(pose7: np.ndarray) -> np.ndarray:
    """(3,) x_m, y_m, yaw_rad of a (7,) pose: what the BEV crop uses."""
    return np.array([pose7[0], pose7[1], yaw_from_quaternion(pose7[3:7])])
