"""Odometry error against ground truth: ATE, KITTI-style relative error, final drift.

Association: ground truth is interpolated (SE(3), trajectory.py) to the estimate's
stamps; estimated poses outside the ground truth's time range are left out and
counted. Distances are measured along the ground-truth path.

- ATE RMSE (m): RMS position error after the rigid (rotation + translation, no
  scale) least-squares alignment of the estimate onto ground truth (Umeyama 1991
  with s = 1, i.e. Kabsch/Horn).
- Relative error per segment (KITTI): for every start pose i, the first pose j at
  least ``segment_length_m`` further along the path; the error of the relative
  motion E = (G_i^-1 G_j)^-1 (P_i^-1 P_j); mean of |t(E)| / d_ij in %, and mean of
  angle(E) / d_ij in deg/m. None when the path is shorter than one segment.
- Final drift (%): |position error of the last pose| / path length, with the
  estimate anchored at the first ground-truth pose (T = G_0 P_0^-1), not best-fit
  aligned, so it is the error accumulated from a known start.

A trajectory that travels less than ``min_distance_m`` is reported as stationary
(relative error and drift None, and a note); nothing divides by zero.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from marstrav.errors import InputError
from marstrav.io.bags import PoseSeries

from .config import MetricsConfig
from .trajectory import (
    covered_mask,
    interpolate_poses,
    invert_transforms,
    path_length_m,
    pose_matrices,
    pose_series,
)


@dataclass(frozen=True)
class TrajectoryMetrics:
    ate_rmse_m: float
    rpe_translation_pct: float | None  # mean over segments of segment_length_m
    rpe_rotation_deg_per_m: float | None
    rpe_segments: int
    segment_length_m: float
    final_drift_pct: float | None
    final_error_m: float
    distance_m: float  # ground-truth path length over the matched poses
    n_poses: int  # estimated poses matched to ground truth
    n_unmatched: int  # estimated poses outside the ground truth's time range
    notes: tuple[str, ...] = ()

    def to_dict(self) -> dict:
        out = asdict(self)
        out["notes"] = list(self.notes)
        return out


def trajectory_metrics(estimated: PoseSeries, ground_truth: PoseSeries, config: MetricsConfig) -> TrajectoryMetrics:
    """Score an estimate against ground truth (see module doc)."""
    P, G, unmatched = matched_poses(estimated, ground_truth)
    distance = path_length_m(G[:, :3, 3])
    notes = []
    stationary = distance[-1] < config.min_distance_m
    if stationary:
        notes.append(
            f"stationary: travelled {distance[-1]:.3f} m < {config.min_distance_m} m; no drift or relative error"
        )
    R, t = rigid_alignment(P[:, :3, 3], G[:, :3, 3])
    rpe_t, rpe_r, segments = (None, None, 0) if stationary else relative_errors(P, G, distance, config.segment_length_m)
    if not stationary and segments == 0:
        notes.append(f"path {distance[-1]:.2f} m is shorter than one {config.segment_length_m} m segment")
    final_error = final_position_error_m(P, G)
    return TrajectoryMetrics(
        ate_rmse_m=ate_rmse_m(P[:, :3, 3] @ R.T + t, G[:, :3, 3]),
        rpe_translation_pct=rpe_t,
        rpe_rotation_deg_per_m=rpe_r,
        rpe_segments=segments,
        segment_length_m=config.segment_length_m,
        final_drift_pct=None if stationary else float(100.0 * final_error / distance[-1]),
        final_error_m=final_error,
        distance_m=float(distance[-1]),
        n_poses=len(P),
        n_unmatched=unmatched,
        notes=tuple(notes),
    )


def matched_poses(estimated: PoseSeries, ground_truth: PoseSeries) -> tuple[np.ndarray, np.ndarray, int]:
    """(P, G, n_unmatched): estimated and interpolated ground-truth matrices at shared stamps."""
    if len(ground_truth.stamp_ns) < 2:
        raise InputError(None, f"ground truth has {len(ground_truth.stamp_ns)} pose(s); metrics need at least 2")
    inside = covered_mask(ground_truth, estimated.stamp_ns)
    if inside.sum() < 2:
        raise InputError(
            None,
            f"{int(inside.sum())} estimated pose(s) fall inside the ground truth's time range; metrics need at least 2",
        )
    G = pose_matrices(interpolate_poses(ground_truth, estimated.stamp_ns[inside]))
    return pose_matrices(estimated)[inside], G, int((~inside).sum())


def rigid_alignment(source: np.ndarray, target: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(R, t) minimising sum |R source_i + t - target_i|^2 (Umeyama without scale)."""
    mu_s, mu_t = source.mean(axis=0), target.mean(axis=0)
    H = (source - mu_s).T @ (target - mu_t)
    U, _, Vt = np.linalg.svd(H)
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(Vt.T @ U.T)) or 1.0])  # a rotation, never a reflection
    R = Vt.T @ D @ U.T
    return R, mu_t - R @ mu_s


def ate_rmse_m(aligned: np.ndarray, target: np.ndarray) -> float:
    """Root mean square of the position errors (m)."""
    return float(np.sqrt(np.mean(np.sum((aligned - target) ** 2, axis=1))))


def relative_errors(
    P: np.ndarray, G: np.ndarray, distance_m: np.ndarray, segment_length_m: float
) -> tuple[float | None, float | None, int]:
    """(mean translation error %, mean rotation error deg/m, segments) over all start poses."""
    start = np.arange(len(P))
    end = np.searchsorted(distance_m, distance_m + segment_length_m, side="left")
    keep = end < len(P)
    start, end = start[keep], end[keep]
    if len(start) == 0:
        return None, None, 0
    inv = invert_transforms
    E = inv(inv(G[start]) @ G[end]) @ (inv(P[start]) @ P[end])
    length = distance_m[end] - distance_m[start]
    translation = np.linalg.norm(E[:, :3, 3], axis=1) / length
    angle_deg = np.degrees(Rotation.from_matrix(E[:, :3, :3]).magnitude()) / length
    return float(100.0 * translation.mean()), float(angle_deg.mean()), len(start)


def final_position_error_m(P: np.ndarray, G: np.ndarray) -> float:
    """|error| of the last position with the estimate anchored at the first ground-truth pose."""
    anchor = G[0] @ invert_transforms(P[0])
    return float(np.linalg.norm((anchor @ P[-1])[:3, 3] - G[-1][:3, 3]))


def anchored_to_first_pose(estimated: PoseSeries, ground_truth: PoseSeries) -> PoseSeries:
    """The estimate moved rigidly so its first pose coincides with ground truth there."""
    P, G, _ = matched_poses(estimated, ground_truth)
    anchor = G[0] @ invert_transforms(P[0])
    T = anchor @ pose_matrices(estimated)
    return pose_series(estimated.stamp_ns, T, ground_truth.frame_id, estimated.child_frame_id)
