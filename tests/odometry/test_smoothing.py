"""Pose smoothing for the labels: worked numbers."""

import numpy as np
import pytest

from marstrav.io.bags import PoseSeries
from marstrav.odometry.smoothing import positions_at, spline_penalty


def _poses(t_s, xyz):
    n = len(t_s)
    quat = np.tile([0.0, 0.0, 0.0, 1.0], (n, 1))
    return PoseSeries((np.asarray(t_s) * 1e9).astype(np.int64), np.asarray(xyz, dtype=float), quat, "odom", "base_link")


def _path_length(xyz):
    return float(np.linalg.norm(np.diff(xyz, axis=0), axis=1).sum())


def test_penalty_from_bandwidth():
    # lam = rate * h^4: 10 Hz, h = 0.5 s -> 10 * 0.0625
    assert spline_penalty(0.5, 10.0) == pytest.approx(0.625)


def test_zero_bandwidth_is_linear_interpolation():
    poses = _poses([0.0, 1.0, 2.0], [[0, 0, 0], [1, 0, 0], [1, 2, 0]])
    got = positions_at(poses, np.array([0.25e9, 1.5e9]).astype(np.int64), 0.0)
    np.testing.assert_allclose(got, [[0.25, 0, 0], [1.0, 1.0, 0]])


def test_straight_line_at_constant_speed_is_kept_exactly():
    # A linear function has no curvature penalty: the spline reproduces it.
    t = np.arange(0, 20.0001, 0.1)
    poses = _poses(t, np.column_stack([0.5 * t, -0.2 * t, np.zeros_like(t)]))
    at = np.arange(0, 20e9, 5e6).astype(np.int64)
    got = positions_at(poses, at, 0.5)
    np.testing.assert_allclose(got[:, 0], 0.5 * at / 1e9, atol=1e-6)
    np.testing.assert_allclose(got[:, 1], -0.2 * at / 1e9, atol=1e-6)


def test_smoothing_removes_zigzag_jitter_from_the_path_length():
    # 0.5 m/s for 20 s at 10 Hz, +-2 cm lateral jitter alternating per pose: each 5 cm
    # step gains a 4 cm sideways move, so linear interpolation gives
    # 200 * sqrt(0.05^2 + 0.04^2) = 12.81 m for a 10 m drive.
    t = np.arange(0, 20.0001, 0.1)
    y = 0.02 * np.where(np.arange(len(t)) % 2 == 0, 1.0, -1.0)
    poses = _poses(t, np.column_stack([0.5 * t, y, np.zeros_like(t)]))
    at = np.arange(0, int(20e9) + 1, int(5e6), dtype=np.int64)  # 200 Hz
    linear = _path_length(positions_at(poses, at, 0.0))
    smoothed = _path_length(positions_at(poses, at, 0.5))
    assert linear == pytest.approx(200 * np.hypot(0.05, 0.04), rel=1e-3)
    assert smoothed == pytest.approx(10.0, rel=0.01), f"smoothed path {smoothed:.3f} m, true 10 m"


def test_outside_the_pose_span_is_nan():
    t = np.arange(0, 2.0001, 0.1)
    poses = _poses(t, np.column_stack([t, t, t]))
    got = positions_at(poses, np.array([-1, int(2.5e9)], dtype=np.int64), 0.5)
    assert np.isnan(got).all()


def test_negative_bandwidth_is_refused():
    poses = _poses([0.0, 1.0], [[0, 0, 0], [1, 0, 0]])
    with pytest.raises(ValueError, match="bandwidth_s"):
        positions_at(poses, np.array([0], dtype=np.int64), -1.0)
