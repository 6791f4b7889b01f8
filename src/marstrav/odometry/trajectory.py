"""Pose series as SE(3) matrices: interpolation, TUM files, nav_msgs/Odometry bags.

A ``PoseSeries`` (``marstrav.io.bags``) holds the pose of ``child_frame_id`` in
``frame_id`` at integer-nanosecond stamps: ``T_frame_child`` maps points in the child
frame into ``frame_id``. Here it becomes (n, 4, 4) matrices and back.

Interpolation policy: stamps outside [first, last] of the series are an error (no
extrapolation, no clamping); use ``covered_mask`` to select the stamps a series
covers. Positions are interpolated linearly, rotations by spherical linear
interpolation (scipy ``Slerp``), both on the same time fraction. `linear_positions_at`
and `orientations_at` are the two halves, for callers that need one (the labels: a
position per IMU sample, NaN outside the span; gravity from the orientation);
`marstrav.odometry.smoothing.positions_at` is the smoothed alternative to the first.

TUM format: one pose per line, ``timestamp tx ty tz qx qy qz qw`` (seconds, metres,
unit quaternion), ``#`` comments allowed. Stamps are written as ``sec.nanosec`` and
values with 17 significant digits, so a written series reads back bit for bit.
"""

from __future__ import annotations

from decimal import Decimal, InvalidOperation
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from marstrav.errors import InputError
from marstrav.io.bags import TF_TOPIC, BagWriter, PoseSeries
from marstrav.io.files import atomic_path

NS_PER_S = 1_000_000_000


# ---- matrices <-> PoseSeries ---------------------------------------------------------


def pose_matrices(poses: PoseSeries) -> np.ndarray:
    """(n, 4, 4) float64 T_frame_child of every pose."""
    n = len(poses.stamp_ns)
    T = np.tile(np.eye(4), (n, 1, 1))
    if n:
        T[:, :3, :3] = Rotation.from_quat(poses.quaternion_xyzw).as_matrix()
        T[:, :3, 3] = poses.position
    return T


def pose_series(stamp_ns: np.ndarray, T: np.ndarray, frame_id: str, child_frame_id: str) -> PoseSeries:
    """PoseSeries from (n, 4, 4) matrices; quaternions with w >= 0 (one of the two signs)."""
    T = np.asarray(T, dtype=np.float64).reshape(-1, 4, 4)
    quat = Rotation.from_matrix(T[:, :3, :3]).as_quat() if len(T) else np.zeros((0, 4))
    quat = np.where(quat[:, 3:4] < 0, -quat, quat)
    return PoseSeries(
        np.asarray(stamp_ns, dtype=np.int64).reshape(-1),
        T[:, :3, 3].copy(),
        quat,
        frame_id,
        child_frame_id,
    )


def invert_transforms(T: np.ndarray) -> np.ndarray:
    """Inverse of each rigid (…, 4, 4) transform, without a general matrix inverse."""
    R = T[..., :3, :3]
    inv = np.zeros_like(T)
    inv[..., :3, :3] = np.swapaxes(R, -1, -2)
    inv[..., :3, 3] = -np.einsum("...ji,...j->...i", R, T[..., :3, 3])
    inv[..., 3, 3] = 1.0
    return inv


def path_length_m(positions: np.ndarray) -> np.ndarray:
    """(n,) cumulative distance travelled along the positions, starting at 0."""
    steps = np.linalg.norm(np.diff(positions, axis=0), axis=1)
    return np.concatenate([[0.0], np.cumsum(steps)])


# ---- interpolation -------------------------------------------------------------------


def seconds_since(stamps_ns, origin_ns: int) -> np.ndarray:
    """Seconds from origin_ns: subtracted in integers first (absolute ns lose precision as float64)."""
    return (np.asarray(stamps_ns, dtype=np.int64) - np.int64(origin_ns)).astype(np.float64) / NS_PER_S


def linear_positions_at(poses: PoseSeries, stamps_ns) -> np.ndarray:
    """Positions (n, 3) at stamps_ns, linear between poses; NaN outside the series' span.
    Poses must be in strictly increasing time."""
    t = seconds_since(stamps_ns, poses.stamp_ns[0])
    knots = seconds_since(poses.stamp_ns, poses.stamp_ns[0])
    out = np.column_stack([np.interp(t, knots, poses.position[:, k]) for k in range(3)])
    out[(t < knots[0]) | (t > knots[-1])] = np.nan
    return out


def _rotations_at(poses: PoseSeries, stamps_ns) -> Rotation:
    knots = seconds_since(poses.stamp_ns, poses.stamp_ns[0])
    rotations = Rotation.from_quat(poses.quaternion_xyzw)
    if len(knots) == 1:
        return rotations[np.zeros(len(np.atleast_1d(stamps_ns)), dtype=int)]
    return Slerp(knots, rotations)(seconds_since(stamps_ns, poses.stamp_ns[0]))


def orientations_at(poses: PoseSeries, stamps_ns) -> np.ndarray:
    """Quaternions xyzw (n, 4) at stamps_ns by Slerp; the stamps must lie in the series' span."""
    return _rotations_at(poses, stamps_ns).as_quat()


def covered_mask(poses: PoseSeries, stamp_ns: np.ndarray) -> np.ndarray:
    """True where a stamp lies inside [first, last] of the series (interpolable)."""
    stamp_ns = np.asarray(stamp_ns, dtype=np.int64)
    if len(poses.stamp_ns) == 0:
        return np.zeros(stamp_ns.shape, dtype=bool)
    return (stamp_ns >= poses.stamp_ns[0]) & (stamp_ns <= poses.stamp_ns[-1])


def interpolate_poses(poses: PoseSeries, stamp_ns: np.ndarray) -> PoseSeries:
    """The series' poses at stamp_ns: positions linear, rotations Slerp.

    Raises ValueError for stamps outside the series' range (see ``covered_mask``) or a
    series whose stamps do not strictly increase.
    """
    stamp_ns = np.asarray(stamp_ns, dtype=np.int64).reshape(-1)
    _check_increasing(poses)
    outside = ~covered_mask(poses, stamp_ns)
    if outside.any():
        first = stamp_ns[outside][0]
        raise ValueError(
            f"cannot interpolate at {first} ns: outside the poses' range "
            f"[{poses.stamp_ns[0]}, {poses.stamp_ns[-1]}] ns ({int(outside.sum())} stamps outside)"
        )
    if len(poses.stamp_ns) == 1:
        repeat = np.zeros(len(stamp_ns), dtype=int)
        return poses._replace(
            stamp_ns=stamp_ns,
            position=poses.position[repeat],
            quaternion_xyzw=poses.quaternion_xyzw[repeat],
        )
    rotations = _rotations_at(poses, stamp_ns)
    return pose_series(
        stamp_ns,
        _compose(rotations.as_matrix(), linear_positions_at(poses, stamp_ns)),
        poses.frame_id,
        poses.child_frame_id,
    )


def _compose(R: np.ndarray, t: np.ndarray) -> np.ndarray:
    T = np.tile(np.eye(4), (len(R), 1, 1))
    T[:, :3, :3] = R
    T[:, :3, 3] = t
    return T


def _check_increasing(poses: PoseSeries) -> None:
    if len(poses.stamp_ns) == 0:
        raise ValueError("cannot interpolate an empty pose series")
    steps = np.diff(poses.stamp_ns)
    if (steps <= 0).any():
        at = int(np.argmax(steps <= 0)) + 1
        raise ValueError(f"pose stamps must strictly increase; pose {at} at {poses.stamp_ns[at]} ns is not")


# ---- TUM files -----------------------------------------------------------------------


def write_tum(path: str | Path, poses: PoseSeries) -> Path:
    """Write ``timestamp tx ty tz qx qy qz qw`` lines atomically (temp name, then rename)."""
    lines = [
        f"{_stamp_text(stamp)} " + " ".join(f"{v:.17g}" for v in (*p, *q))
        for stamp, p, q in zip(poses.stamp_ns.tolist(), poses.position, poses.quaternion_xyzw)
    ]
    header = f"# timestamp tx ty tz qx qy qz qw ({poses.child_frame_id} in {poses.frame_id})\n"
    with atomic_path(path) as tmp:
        tmp.write_text(header + "".join(line + "\n" for line in lines))
    return Path(path)


def _stamp_text(stamp_ns: int) -> str:
    sec, nanosec = divmod(int(stamp_ns), NS_PER_S)
    return f"{sec}.{nanosec:09d}"


def read_tum(path: str | Path, frame_id: str = "odom", child_frame_id: str = "base_link") -> PoseSeries:
    """A TUM trajectory file as a PoseSeries; InputError names the file and the line."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as err:
        raise InputError(path, f"cannot read TUM file: {err.strerror or err}") from err
    stamps, values = [], []
    for number, line in enumerate(text.splitlines(), start=1):
        fields = line.split("#", 1)[0].split()
        if not fields:
            continue
        stamp, row = _parse_tum_line(path, number, fields)
        stamps.append(stamp)
        values.append(row)
    rows = np.array(values, dtype=np.float64).reshape(-1, 7)
    stamp_ns = np.array(stamps, dtype=np.int64)
    return PoseSeries(stamp_ns, rows[:, :3], rows[:, 3:], frame_id, child_frame_id)


def _parse_tum_line(path: Path, number: int, fields: list[str]) -> tuple[int, list[float]]:
    if len(fields) != 8:
        raise InputError(path, f"line {number}: expected 8 values (t tx ty tz qx qy qz qw), got {len(fields)}")
    try:
        stamp_ns = int(Decimal(fields[0]) * NS_PER_S)  # Decimal: exact to the nanosecond
        row = [float(v) for v in fields[1:]]
    except (InvalidOperation, ValueError) as err:
        raise InputError(path, f"line {number}: not a number ({err})") from err
    if not np.isfinite(row).all():
        raise InputError(path, f"line {number}: non-finite value")
    if abs(np.linalg.norm(row[3:]) - 1.0) > 1e-3:
        raise InputError(path, f"line {number}: quaternion is not unit length")
    return stamp_ns, row


# ---- nav_msgs/Odometry bags ----------------------------------------------------------


def write_odometry_bag(
    path: str | Path,
    poses: PoseSeries,
    topic: str = "/odometry/kiss_icp",
    tf_topic: str | None = TF_TOPIC,
) -> Path:
    """The poses as nav_msgs/Odometry messages in a new bag (BagWriter: atomic), and the
    same frame_id -> child_frame_id transform on tf_topic at each stamp (None: no /tf).

    Twist and covariances are written as zeros (unknown): the poses carry neither.
    """
    with BagWriter(path) as bag:
        for stamp, p, q in zip(poses.stamp_ns.tolist(), poses.position, poses.quaternion_xyzw):
            bag.write_odometry(topic, stamp, poses.frame_id, poses.child_frame_id, p, q)
            if tf_topic is not None:
                bag.write_tf(stamp, poses.frame_id, poses.child_frame_id, p, q, topic=tf_topic)
    return Path(path)
