"""Trajectory metrics on hand-made trajectories with answers worked out by hand."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from marstrav.errors import InputError
from marstrav.odometry import trajectory_metrics
from marstrav.odometry.metrics import rigid_alignment
from marstrav.odometry.trajectory import pose_matrices, pose_series
from marstrav.testing.config import typed_config

STEP_NS = 100_000_000


def straight_line(length_m: float = 25.0, step_m: float = 1.0, frame: str = "map"):
    """Poses every step_m along x, one per 0.1 s, heading +x."""
    x = np.arange(0.0, length_m + 1e-9, step_m)
    T = np.tile(np.eye(4), (len(x), 1, 1))
    T[:, 0, 3] = x
    return pose_series(np.arange(len(x)) * STEP_NS, T, frame, "base_link")


def curvy(n: int = 200):
    """A wavy 3D path with turning heading (a generic trajectory)."""
    t = np.linspace(0, 20, n)
    p = np.stack([t, 3 * np.sin(0.3 * t), 0.2 * np.sin(t)], axis=1)
    yaw = np.arctan2(0.9 * np.cos(0.3 * t), 1.0)
    T = np.tile(np.eye(4), (n, 1, 1))
    T[:, :3, :3] = Rotation.from_euler("ZYX", np.stack([yaw, 0.05 * np.sin(t), 0.02 * np.cos(t)], 1)).as_matrix()
    T[:, :3, 3] = p
    return pose_series(np.arange(n) * STEP_NS, T, "map", "base_link")


def moved(poses, T_new_old):
    """The whole trajectory expressed in another fixed frame (a constant rigid transform)."""
    return pose_series(poses.stamp_ns, T_new_old @ pose_matrices(poses), "odom", poses.child_frame_id)


def some_transform():
    T = np.eye(4)
    T[:3, :3] = Rotation.from_euler("ZYX", [1.1, -0.3, 0.2]).as_matrix()
    T[:3, 3] = [5.0, -2.0, 0.7]
    return T


def test_constant_rigid_offset_has_no_error():
    gt = curvy()
    m = trajectory_metrics(moved(gt, some_transform()), gt, typed_config("odometry.metrics", segment_length_m=5.0))
    assert m.ate_rmse_m == pytest.approx(0.0, abs=1e-9)
    assert m.final_drift_pct == pytest.approx(0.0, abs=1e-9)
    assert m.rpe_translation_pct == pytest.approx(0.0, abs=1e-9)
    assert m.rpe_rotation_deg_per_m == pytest.approx(0.0, abs=1e-6)
    assert m.rpe_segments > 100 and m.notes == ()


def test_one_percent_scale_error_gives_one_percent_drift_and_relative_error():
    gt = straight_line(25.0)
    est = gt._replace(position=gt.position * 1.01)
    m = trajectory_metrics(est, gt, typed_config("odometry.metrics"))
    assert m.distance_m == pytest.approx(25.0)
    assert m.final_drift_pct == pytest.approx(1.0)
    assert m.final_error_m == pytest.approx(0.25)
    assert m.rpe_translation_pct == pytest.approx(1.0)
    # starts 0..15 m have a pose 10 m further along a 25 m line
    assert m.rpe_segments == 16
    # best rigid fit centres the stretch: errors 0.01 (x - mean x), RMS = 0.01 std(x)
    assert m.ate_rmse_m == pytest.approx(0.01 * np.std(gt.position[:, 0]))


def test_drift_is_measured_from_an_anchored_start_not_a_best_fit():
    """A 2 deg heading error: the end misses by 25 m * 2 sin(1 deg) = 0.8726 m."""
    gt = straight_line(25.0)
    turn = np.eye(4)
    turn[:3, :3] = Rotation.from_euler("z", 2, degrees=True).as_matrix()
    est = moved(gt, turn)
    est = est._replace(quaternion_xyzw=gt.quaternion_xyzw)  # positions rotated, heading kept
    m = trajectory_metrics(est, gt, typed_config("odometry.metrics"))
    assert m.final_error_m == pytest.approx(25.0 * 2 * np.sin(np.radians(1.0)))
    assert m.final_drift_pct == pytest.approx(100 * m.final_error_m / 25.0)
    assert m.ate_rmse_m == pytest.approx(0.0, abs=1e-9)  # a rigid rotation of the points


def test_rigid_alignment_recovers_known_rotation_and_translation():
    rng = np.random.default_rng(0)
    source = rng.normal(size=(50, 3))
    T = some_transform()
    R, t = rigid_alignment(source, source @ T[:3, :3].T + T[:3, 3])
    np.testing.assert_allclose(R, T[:3, :3], atol=1e-12)
    np.testing.assert_allclose(t, T[:3, 3], atol=1e-12)


def test_stationary_trajectory_is_reported_without_dividing_by_zero():
    gt = pose_series(np.arange(10) * STEP_NS, np.tile(np.eye(4), (10, 1, 1)), "map", "base_link")
    est = gt._replace(position=gt.position + [[0.0, 0.0, 0.01]] * 10)
    m = trajectory_metrics(est, gt, typed_config("odometry.metrics"))
    assert m.distance_m == 0.0
    assert m.final_drift_pct is None and m.rpe_translation_pct is None and m.rpe_segments == 0
    assert m.notes[0].startswith("stationary: travelled 0.000 m")
    assert m.ate_rmse_m == pytest.approx(0.0, abs=1e-12)  # a constant offset aligns away
    assert m.to_dict()["final_drift_pct"] is None


def test_path_shorter_than_a_segment_has_no_relative_error_but_a_note():
    gt = straight_line(5.0)
    m = trajectory_metrics(gt, gt, typed_config("odometry.metrics"))
    assert m.rpe_translation_pct is None and m.rpe_segments == 0
    assert "shorter than one 10.0 m segment" in m.notes[0]
    assert m.final_drift_pct == 0.0


def test_poses_outside_ground_truth_time_are_counted_not_used():
    gt = straight_line(25.0)
    est = gt._replace(stamp_ns=gt.stamp_ns + 5 * STEP_NS)  # 5 poses stick out at the end
    m = trajectory_metrics(est, gt, typed_config("odometry.metrics"))
    assert (m.n_poses, m.n_unmatched) == (len(gt.stamp_ns) - 5, 5)


def test_too_few_matched_poses_is_an_input_error():
    gt = straight_line(25.0)
    late = gt._replace(stamp_ns=gt.stamp_ns + 10_000 * STEP_NS)
    with pytest.raises(InputError, match="0 estimated pose"):
        trajectory_metrics(late, gt, typed_config("odometry.metrics"))
    one = gt._replace(stamp_ns=gt.stamp_ns[:1], position=gt.position[:1], quaternion_xyzw=gt.quaternion_xyzw[:1])
    with pytest.raises(InputError, match="ground truth has 1 pose"):
        trajectory_metrics(gt, one, typed_config("odometry.metrics"))


def test_to_dict_is_plain_json_data():
    import json

    m = trajectory_metrics(straight_line(25.0), straight_line(25.0), typed_config("odometry.metrics"))
    assert json.loads(json.dumps(m.to_dict()))["rpe_segments"] == 16
