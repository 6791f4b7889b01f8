"""TC cell labels of one bag: IMU samples placed on a trajectory, then the paper's formula.

Paper, "Data Production": each IMU sample gets the rover position at its timestamp and
the samples are binned into 0.2 m cells (`marstrav.labels.tc.cell_costs`). This module
does the bag side of that: read the IMU, interpolate the base positions (poses from
KISS-ICP or an odometry topic, base frame in a gravity-aligned world frame) to every
IMU stamp, and count what cannot be used.

What is dropped, and where it is counted (``BagLabels.report``):

- IMU samples outside the pose time span (no extrapolation): ``n_outside_pose_span``,
  here; poses with non-finite values or a stamp not later than every earlier one:
  ``n_poses_dropped``, here.
- IMU samples inside a gap between consecutive poses longer than ``max_pose_gap_s``
  (an odometry dropout; no position is invented across it): ``n_in_pose_gaps``, with
  ``n_pose_gaps`` and ``longest_pose_gap_s``, here, and a warning.
- Non-finite, physically impossible and out-of-order IMU samples, cells with too few
  samples: counted by ``cell_costs`` (``n_nonfinite``, ``n_implausible``,
  ``n_out_of_order``, ``n_cells_dropped``, ...).

A trajectory whose poses never get one cell size (0.2 m) away from the first one, in
x-y, is an error ("rover never moved"): odometry jitter of a parked rover would
otherwise pile every sample into one cell.

With ``include_gravity: false`` the gravitational acceleration is expressed in the IMU
frame per sample from the interpolated base orientation and the base -> IMU extrinsic
from ``/tf_static`` (``poses.child_frame_id`` to the IMU's ``frame_id``); when the bag
has no ``/tf_static`` or no chain between those frames, the IMU is taken as aligned
with the base (identity) and the report says so.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from marstrav.errors import InputError
from marstrav.io.bags import BagError, PoseSeries, Topics, read_extrinsic, read_imu
from marstrav.labels.tc import CellCosts, TCConfig, cell_costs, gravity_in_imu_frame
from marstrav.odometry.smoothing import positions_at
from marstrav.odometry.trajectory import orientations_at, seconds_since

_NS_PER_S = 1_000_000_000
log = logging.getLogger(__name__)


@dataclass(frozen=True)
class ImuOnTrajectory:
    """IMU samples inside the pose time span, each with the base position at its stamp."""

    stamps_s: np.ndarray  # (n,) seconds after the first pose
    positions_m: np.ndarray  # (n, 3) base position in the odometry frame
    accel_mps2: np.ndarray  # (n, 3) specific force, IMU frame, as recorded
    gyro_radps: np.ndarray  # (n, 3)
    gravity_imu_mps2: np.ndarray | None  # (n, 3), only when gravity is to be removed
    report: dict  # counts so far (see the module docstring) and the gravity source


@dataclass(frozen=True)
class BagLabels:
    """Per-cell TC of one bag and the counts of everything that was not used."""

    cells: CellCosts
    report: dict


# ---- poses -----------------------------------------------------------------------


def valid_poses(poses: PoseSeries) -> tuple[PoseSeries, int]:
    """Poses with finite values in strictly increasing time, and how many were dropped."""
    t = np.asarray(poses.stamp_ns, dtype=np.int64)
    finite = np.isfinite(poses.position).all(axis=1) & np.isfinite(poses.quaternion_xyzw).all(axis=1)
    idx = np.flatnonzero(finite)
    # Same rule as the IMU in tc.cell_costs: later than every earlier kept stamp.
    earlier_max = np.maximum.accumulate(np.concatenate(([np.iinfo(np.int64).min], t[idx][:-1])))
    idx = idx[t[idx] > earlier_max]
    kept = PoseSeries(t[idx], poses.position[idx], poses.quaternion_xyzw[idx], poses.frame_id, poses.child_frame_id)
    return kept, len(t) - len(idx)


def distance_from_start_m(poses: PoseSeries) -> float:
    """Largest horizontal distance of any pose from the first one (robust to odometry jitter)."""
    xy = poses.position[:, :2] - poses.position[0, :2]
    return float(np.sqrt((xy**2).sum(axis=1)).max())


def in_pose_gaps(poses: PoseSeries, stamps_ns, max_gap_s: float | None) -> tuple[np.ndarray, np.ndarray]:
    """Mask of stamps strictly inside a pose gap longer than max_gap_s, and the gaps (s)."""
    stamps_ns = np.asarray(stamps_ns, dtype=np.int64)
    if max_gap_s is None or len(poses.stamp_ns) < 2:
        return np.zeros(len(stamps_ns), dtype=bool), np.zeros(0)
    t = np.asarray(poses.stamp_ns, dtype=np.int64)
    gap_s = np.diff(t) / _NS_PER_S
    long_gaps = np.flatnonzero(gap_s > max_gap_s)
    # Pose k at or before each stamp; the stamp is in gap k when k starts a long gap and
    # the stamp is not on pose k itself.
    k = np.searchsorted(t, stamps_ns, side="right") - 1
    inside = np.isin(k, long_gaps) & (stamps_ns > t[np.clip(k, 0, len(t) - 1)])
    return inside, gap_s[long_gaps]


def _check_trajectory(bag, poses: PoseSeries, cell_size_m: float) -> None:
    if len(poses.stamp_ns) < 2:
        raise InputError(bag, f"trajectory has {len(poses.stamp_ns)} valid poses, need at least 2")
    moved_m = distance_from_start_m(poses)
    if moved_m < cell_size_m:
        raise InputError(bag, f"rover never moved ({moved_m:.3f} m travelled; a label cell is {cell_size_m} m)")


# ---- gravity ----------------------------------------------------------------------


def base_to_imu_rotation(bag, topics: Topics, base_frame: str, imu_frame: str) -> tuple[np.ndarray, str]:
    """R_base_imu (3, 3) from /tf_static and where it came from; identity when unknown."""
    if not base_frame or not imu_frame:
        return np.eye(3), "identity (poses or IMU carry no frame id)"
    if base_frame.lstrip("/") == imu_frame.lstrip("/"):
        return np.eye(3), "identity (IMU frame is the base frame)"
    try:
        return read_extrinsic(bag, base_frame, imu_frame, topics.tf_static)[
            :3, :3
        ], f"{topics.tf_static} {base_frame}->{imu_frame}"
    except BagError as err:
        return np.eye(3), f"identity ({err.cause})"


def gravity_per_sample(poses: PoseSeries, stamps_ns, rotation_base_imu, gravity_world_mps2) -> np.ndarray:
    """Gravity (n, 3) in the IMU frame: R_world_imu = R_world_base(t) R_base_imu."""
    from scipy.spatial.transform import Rotation

    world_base = Rotation.from_quat(orientations_at(poses, stamps_ns))
    world_imu = world_base * Rotation.from_matrix(rotation_base_imu)
    return gravity_in_imu_frame(world_imu.as_quat(), gravity_world_mps2)


# ---- the bag ----------------------------------------------------------------------


def imu_on_trajectory(
    bag, topics: Topics, config: TCConfig, poses: PoseSeries, pose_bandwidth_s: float = 0.0
) -> ImuOnTrajectory:
    """Read the IMU of bag and give every sample inside the pose time span its position.

    config: the labels' `TCConfig`; pose_bandwidth_s smooths the
    positions (`marstrav.odometry.smoothing.positions_at`). Raises `BagError` for an
    unreadable bag or a missing topic and `InputError` for a trajectory that never moves.
    """
    poses, n_poses_dropped = valid_poses(poses)
    _check_trajectory(bag, poses, config.cell_size_m)
    imu = read_imu(bag, topics.imu)
    if len(imu.stamp_ns) == 0:
        raise InputError(bag, f"no IMU samples on {topics.imu}")
    in_span = (imu.stamp_ns >= poses.stamp_ns[0]) & (imu.stamp_ns <= poses.stamp_ns[-1])
    if not in_span.any():
        raise InputError(bag, f"no IMU sample on {topics.imu} lies within the {len(poses.stamp_ns)} poses' time span")
    in_gap, gaps_s = in_pose_gaps(poses, imu.stamp_ns, config.max_pose_gap_s)
    inside = in_span & ~in_gap
    if len(gaps_s):
        log.warning(
            "%s: %d odometry gaps longer than %.2f s (longest %.2f s); %d IMU samples in them get no label",
            bag,
            len(gaps_s),
            config.max_pose_gap_s,
            gaps_s.max(),
            int((in_span & in_gap).sum()),
        )
    stamps_ns = imu.stamp_ns[inside]
    if len(stamps_ns) == 0:
        raise InputError(
            bag, f"every IMU sample on {topics.imu} lies in an odometry gap longer than {config.max_pose_gap_s} s"
        )
    gravity, gravity_source = None, "included (specific force as recorded)"
    if not config.include_gravity:
        rotation, extrinsic_source = base_to_imu_rotation(bag, topics, poses.child_frame_id, imu.frame_id)
        try:
            gravity = gravity_per_sample(poses, stamps_ns, rotation, config.gravity_world_mps2)
        except ValueError as err:  # scipy: zero-norm quaternions
            raise InputError(bag, f"pose orientations unusable for gravity removal: {err}") from None
        gravity_source = f"removed, base->IMU rotation from {extrinsic_source}"
    report = {
        "n_imu_samples": int(len(imu.stamp_ns)),
        "n_outside_pose_span": int((~in_span).sum()),
        "n_in_pose_gaps": int((in_span & in_gap).sum()),
        "n_pose_gaps": int(len(gaps_s)),
        "longest_pose_gap_s": float(np.diff(poses.stamp_ns).max() / _NS_PER_S),
        "n_poses": int(len(poses.stamp_ns)),
        "n_poses_dropped": int(n_poses_dropped),
        "distance_from_start_m": distance_from_start_m(poses),
        "odometry_frame": poses.frame_id,
        "gravity": gravity_source,
    }
    return ImuOnTrajectory(
        stamps_s=seconds_since(stamps_ns, poses.stamp_ns[0]),
        positions_m=positions_at(poses, stamps_ns, pose_bandwidth_s),
        accel_mps2=imu.accel[inside],
        gyro_radps=imu.gyro[inside],
        gravity_imu_mps2=gravity,
        report=report,
    )


def label_samples(samples: ImuOnTrajectory, config: TCConfig, source: str | Path | None = None) -> BagLabels:
    """tc.cell_costs over placed samples; an InputError naming source when no cell is left."""
    cells = cell_costs(
        samples.stamps_s, samples.positions_m, samples.accel_mps2, samples.gyro_radps, config, samples.gravity_imu_mps2
    )
    c = cells.counts
    report = {
        **samples.report,
        "n_nonfinite": c.n_nonfinite,
        "n_implausible": c.n_implausible,
        "n_out_of_order": c.n_out_of_order,
        "n_cells": len(cells),
        "n_cells_dropped": c.n_cells_dropped,
        "n_samples_in_dropped_cells": c.n_samples_in_dropped_cells,
        "n_samples_used": c.n_used,
        "domain": config.domain,
    }
    if len(cells) == 0:
        raise InputError(source, f"no cell labelled ({_counts_line(report)})")
    return BagLabels(cells, report)


def label_bag(bag, topics: Topics, config: TCConfig, poses: PoseSeries, pose_bandwidth_s: float = 0.0) -> BagLabels:
    """Per-cell TC of bag along poses (base frame, odometry frame), with its report dict."""
    return label_samples(imu_on_trajectory(bag, topics, config, poses, pose_bandwidth_s), config, bag)


def label_cells_from_bag(bag, topics: Topics, config: TCConfig, poses: PoseSeries) -> CellCosts:
    """`label_bag` without the report: the cells only (their own counts are in .counts)."""
    return label_bag(bag, topics, config, poses).cells


_DROPPED = (
    "n_outside_pose_span",
    "n_in_pose_gaps",
    "n_nonfinite",
    "n_implausible",
    "n_out_of_order",
    "n_samples_in_dropped_cells",
)


def _counts_line(report: dict) -> str:
    dropped = ", ".join(f"{k[2:].replace('_', ' ')} {report[k]}" for k in _DROPPED if k in report)
    return f"{report['n_imu_samples']} IMU samples; dropped: {dropped}"


def report_line(report: dict) -> str:
    """One line for a person: what was used and what was dropped."""
    return f"{report['n_cells']} cells from {report['n_samples_used']} of {_counts_line(report)}"


# ---- output -----------------------------------------------------------------------

TC_CELLS_COLUMNS = ("x", "y", "tc_raw", "tc", "n_samples")


def tc_cells_csv(cells: CellCosts, tc) -> str:
    """CSV text, columns TC_CELLS_COLUMNS: cell centre (m, odometry frame), raw and normalised TC, T."""
    rows = [",".join(TC_CELLS_COLUMNS)]
    rows += [
        f"{x:.6f},{y:.6f},{raw:.10g},{norm:.10g},{n:d}"
        for x, y, raw, norm, n in zip(
            cells.x_m.tolist(),
            cells.y_m.tolist(),
            cells.tc_raw.tolist(),
            np.asarray(tc).tolist(),
            cells.n_samples.tolist(),
        )
    ]
    return "\n".join(rows) + "\n"
