"""IMU-rate positions from a LiDAR-rate trajectory: a cubic smoothing spline per axis.

The paper's labels take Delta s from FAST-LIO2, which is LiDAR-inertial and smooth at
IMU rate. KISS-ICP gives 10 Hz poses with a few centimetres of jitter per frame,
against true steps of 3-9 cm: linear interpolation to 200 Hz turns that jitter into
Delta s. A smoothing spline keeps the path and drops the jitter.

scipy's `make_smoothing_spline` minimises sum (y_i - f(t_i))^2 + lam int f''(t)^2 dt.
Its equivalent kernel (Silverman 1984) has the bandwidth h = (lam / rate)^(1/4) for
samples at `rate` per second, so config gives the bandwidth in seconds and
lam = rate * h^4. A bandwidth of 0 keeps linear interpolation.
"""

from __future__ import annotations

import numpy as np

from marstrav.io.bags import PoseSeries
from marstrav.odometry.trajectory import linear_positions_at, seconds_since


def spline_penalty(bandwidth_s: float, rate_hz: float) -> float:
    """lam of `make_smoothing_spline` for an equivalent-kernel bandwidth (s) at rate_hz."""
    return float(rate_hz * bandwidth_s**4)


def positions_at(poses: PoseSeries, stamps_ns, bandwidth_s: float = 0.0) -> np.ndarray:
    """Base positions (n, 3) at stamps_ns; NaN outside the pose time span.

    bandwidth_s 0: linear between poses (`trajectory.linear_positions_at`). Otherwise the
    smoothing spline of each axis over the pose stamps. Poses must be in strictly
    increasing time.
    """
    if not (np.isfinite(bandwidth_s) and bandwidth_s >= 0):
        raise ValueError(f"labels.pose_smoothing.bandwidth_s={bandwidth_s!r} must be >= 0")
    t = seconds_since(stamps_ns, poses.stamp_ns[0])
    tp = seconds_since(poses.stamp_ns, poses.stamp_ns[0])
    if not (bandwidth_s > 0 and len(tp) >= 5):  # make_smoothing_spline needs >= 5 points
        return linear_positions_at(poses, stamps_ns)
    from scipy.interpolate import make_smoothing_spline

    rate_hz = (len(tp) - 1) / max(tp[-1] - tp[0], 1e-9)
    lam = spline_penalty(bandwidth_s, rate_hz)
    out = np.column_stack([make_smoothing_spline(tp, poses.position[:, k], lam=lam)(t) for k in range(3)])
    out[(t < tp[0]) | (t > tp[-1])] = np.nan
    return out
