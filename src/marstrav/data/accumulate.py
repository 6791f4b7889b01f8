"""Past sweeps merged into each frame, as BEV detectors aggregate LiDAR sweeps.

The LiDAR is pitched 15 deg down with a -7..52 deg vertical field: a single scan never
sees the ground behind the rover nor the first ~1.6 m ahead, yet the labels cover
both. So a frame holds its own scan plus the scans of the last ``window_m`` metres
driven, each deskewed to its own stamp t_k (`frames.deskew_to_base`) and moved into
the frame's base_link at t0 with the same odometry poses:

    p_base(t0) = T_wb(t0)^-1 T_wb(t_k) p_base(t_k)   (= T_wb(t0)^-1 T_wb(t_i) T_bl p_l)

A window in metres driven (not seconds) reaches the same cells behind the rover at
0.3 and 0.9 m/s. A past scan joins the history only when the rover drove
``scan_spacing_m`` since the last one, so a window holds at most
``window_m / scan_spacing_m + 1`` scans whatever the speed, and none pile up while the
rover stands. Each point keeps the colour of the camera frame nearest its own scan
(what the camera saw of it then; the current image no longer sees the ground behind).
The frame's own scan is kept whole, as without accumulation; past points fill only the
``voxel_m`` voxels it leaves empty, one point each, the newest, so the merged cloud is
bounded by the observed volume and not by the window.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np

from marstrav.configs.data import AccumulateConfig  # noqa: F401 - dataset.accumulate, re-exported
from marstrav.io.bags import PoseSeries
from marstrav.odometry.smoothing import positions_at
from marstrav.odometry.trajectory import NS_PER_S, path_length_m


@dataclass(frozen=True)
class Sweep:
    """One usable scan: its points in base_link at its own stamp and their colours."""

    stamp_ns: int
    odometer_m: float  # path length driven since the first pose, at stamp_ns
    T_world_base: np.ndarray  # (4, 4) base_link pose at stamp_ns
    xyz: np.ndarray  # (n, 3) float64
    colours: np.ndarray  # (n, 4) float32 r, g, b, colour_valid


class Odometer:
    """Path length driven along a pose series (3D), on positions smoothed with bandwidth_s.

    KISS-ICP's scan-to-scan jitter made the training routes' paths 2.4x their true
    length; measured on the spline of `marstrav.odometry.smoothing` (as the labels'
    Delta s is) the window means metres actually driven.
    """

    def __init__(self, poses: PoseSeries, bandwidth_s: float = 0.0) -> None:
        xyz = positions_at(poses, poses.stamp_ns, bandwidth_s) if bandwidth_s > 0 else poses.position
        self._distance_m = path_length_m(np.asarray(xyz, dtype=np.float64))
        self._first_ns = int(poses.stamp_ns[0])
        self._knots_s = (np.asarray(poses.stamp_ns, dtype=np.int64) - self._first_ns) / NS_PER_S

    def at(self, stamp_ns: int) -> float:
        return float(np.interp((int(stamp_ns) - self._first_ns) / NS_PER_S, self._knots_s, self._distance_m))


class SweepHistory:
    """The past sweeps a frame may merge, newest last; older ones are dropped as the rover drives."""

    def __init__(self, config: AccumulateConfig) -> None:
        self.config = config
        self._sweeps: deque[Sweep] = deque()

    def __len__(self) -> int:
        return len(self._sweeps)

    def wants(self, odometer_m: float) -> bool:
        """True when a scan at this odometer reading would join (scan_spacing_m since the last)."""
        return not self._sweeps or odometer_m - self._sweeps[-1].odometer_m >= self.config.scan_spacing_m

    def push(self, sweep: Sweep) -> None:
        self._sweeps.append(sweep)
        # The odometer never decreases, so a sweep out of the window now stays out.
        while self._sweeps and sweep.odometer_m - self._sweeps[0].odometer_m > self.config.window_m:
            self._sweeps.popleft()

    def window(self, odometer_m: float) -> list[Sweep]:
        """The sweeps within window_m driven before odometer_m, newest first."""
        return [s for s in reversed(self._sweeps) if odometer_m - s.odometer_m <= self.config.window_m]


def move_points(xyz: np.ndarray, T: np.ndarray) -> np.ndarray:
    """(n, 3) float64 points through the rigid transform T (4, 4): R p + t."""
    return np.asarray(xyz, dtype=np.float64) @ T[:3, :3].T + T[:3, 3]


def voxel_merge(xyz: np.ndarray, n_current: int, voxel_m: float, origin) -> np.ndarray:
    """Sorted indices of the points a frame keeps: the first n_current (its own scan) all, then
    the first point of each voxel (voxel_m wide, counted from origin) that none of them occupies.

    Callers order the past points newest first, so each voxel keeps its newest point and the
    frame's own scan stays as recorded.
    """
    if len(xyz) == 0:
        return np.zeros(0, dtype=np.intp)
    cell = np.floor((np.asarray(xyz, dtype=np.float64) - np.asarray(origin, dtype=np.float64)) / voxel_m)
    cell = cell.astype(np.int64)
    cell -= cell.min(axis=0)
    span = cell.max(axis=0) + 1
    key = (cell[:, 0] * span[1] + cell[:, 1]) * span[2] + cell[:, 2]
    n = len(key)
    if int(span[0]) * int(span[1]) * int(span[2]) * n < 2**62:
        # key * n + index sorts by voxel, then by index, without a (10x slower) stable sort
        order = np.sort(key * n + np.arange(n))
        starts = np.concatenate([[True], np.diff(order // n) != 0])
        first = order[starts] % n
    else:
        _, first = np.unique(key, return_index=True)
    return np.concatenate([np.arange(n_current), np.sort(first[first >= n_current])])
