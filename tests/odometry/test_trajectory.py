"""SE(3) interpolation, TUM files, odometry bags, the trajectory plot."""

import numpy as np
import pytest
from rosbags.highlevel import AnyReader
from scipy.spatial.transform import Rotation

from marstrav.errors import InputError
from marstrav.io.bags import TYPESTORE, bag_topics, read_odometry
from marstrav.odometry import interpolate_poses, plot_trajectory_xy, read_tum, write_odometry_bag, write_tum
from marstrav.odometry.trajectory import covered_mask, linear_positions_at, orientations_at, pose_series, seconds_since


def two_poses():
    """At 0 s: origin, yaw 0. At 2 s: (2, 4, -2), yaw 90 deg."""
    T = np.tile(np.eye(4), (2, 1, 1))
    T[1, :3, :3] = Rotation.from_euler("z", 90, degrees=True).as_matrix()
    T[1, :3, 3] = [2.0, 4.0, -2.0]
    return pose_series(np.array([0, 2_000_000_000]), T, "odom", "base_link")


def random_poses(n=50, seed=0):
    rng = np.random.default_rng(seed)
    T = np.tile(np.eye(4), (n, 1, 1))
    T[:, :3, :3] = Rotation.random(n, random_state=seed).as_matrix()
    T[:, :3, 3] = rng.normal(scale=100.0, size=(n, 3))
    stamps = 1_700_000_000_000_000_000 + np.cumsum(rng.integers(1, 10**8, n))
    return pose_series(stamps, T, "odom", "base_link")


def test_halfway_between_two_poses_is_45_deg_and_the_midpoint():
    mid = interpolate_poses(two_poses(), [1_000_000_000])
    np.testing.assert_allclose(mid.position[0], [1.0, 2.0, -1.0], atol=1e-12)
    yaw = Rotation.from_quat(mid.quaternion_xyzw[0]).as_euler("ZYX", degrees=True)
    np.testing.assert_allclose(yaw, [45.0, 0.0, 0.0], atol=1e-9)


def test_interpolation_at_the_knots_returns_the_knots():
    poses = random_poses()
    again = interpolate_poses(poses, poses.stamp_ns)
    np.testing.assert_allclose(again.position, poses.position, atol=1e-9)
    angle = (Rotation.from_quat(again.quaternion_xyzw).inv() * Rotation.from_quat(poses.quaternion_xyzw)).magnitude()
    assert angle.max() < 1e-9


def test_interpolation_outside_the_range_is_an_error_and_covered_mask_says_where():
    poses = two_poses()
    with pytest.raises(ValueError, match="outside the poses' range"):
        interpolate_poses(poses, [2_000_000_001])
    np.testing.assert_array_equal(
        covered_mask(poses, [-1, 0, 2_000_000_000, 2_000_000_001]), [False, True, True, False]
    )


def test_interpolation_needs_increasing_stamps():
    poses = two_poses()
    with pytest.raises(ValueError, match="strictly increase"):
        interpolate_poses(poses._replace(stamp_ns=np.array([5, 5])), [5])


def test_positions_are_linear_between_poses_and_nan_outside():
    S = 1_000_000_000
    t0 = 1_000 * S
    poses = pose_series(t0 + np.array([0, S, 3 * S]), np.tile(np.eye(4), (3, 1, 1)), "odom", "base")
    poses.position[:] = [[0, 0, 0], [1, 2, 0], [3, 2, 4]]
    at = t0 + np.array([-1, 0, S // 2, 2 * S, 3 * S, 3 * S + 1])
    # 0.5 s: halfway to (1, 2, 0); 2 s: halfway between (1, 2, 0) and (3, 2, 4).
    expected = [[np.nan] * 3, [0, 0, 0], [0.5, 1.0, 0], [2.0, 2.0, 2.0], [3, 2, 4], [np.nan] * 3]
    np.testing.assert_allclose(linear_positions_at(poses, at), expected, atol=1e-12)


def test_orientations_slerp_halfway_is_half_the_rotation_and_one_pose_repeats():
    got = Rotation.from_quat(orientations_at(two_poses(), [1_000_000_000, 2_000_000_000]))
    np.testing.assert_allclose(got.as_euler("ZYX", degrees=True), [[45.0, 0, 0], [90.0, 0, 0]], atol=1e-9)
    one = two_poses()._replace(
        stamp_ns=np.array([5]), position=np.zeros((1, 3)), quaternion_xyzw=np.array([[0.0, 0.0, 0.6, 0.8]])
    )
    np.testing.assert_array_equal(orientations_at(one, [5, 5, 5]), [[0.0, 0.0, 0.6, 0.8]] * 3)


def test_interpolated_poses_are_the_two_halves_exactly():
    poses = random_poses()
    at = np.sort(np.random.default_rng(1).integers(poses.stamp_ns[0], poses.stamp_ns[-1], 200))
    mid = interpolate_poses(poses, at)
    np.testing.assert_array_equal(mid.position, linear_positions_at(poses, at))
    # pose_series keeps w >= 0: the same rotation as orientations_at, up to the quaternion's sign
    quats = orientations_at(poses, at)
    np.testing.assert_allclose(np.abs(np.sum(mid.quaternion_xyzw * quats, axis=1)), 1.0, atol=1e-12)


def test_seconds_since_subtracts_in_integers():
    # 1.7e18 ns as float64 is only good to 256 ns; the difference must be exact
    assert seconds_since([1_700_000_000_000_000_001], 1_700_000_000_000_000_000)[0] == 1e-9


def test_tum_round_trip_is_exact_and_atomic(tmp_path):
    poses = random_poses()
    path = write_tum(tmp_path / "poses.tum", poses)
    back = read_tum(path)
    np.testing.assert_array_equal(back.stamp_ns, poses.stamp_ns)
    np.testing.assert_array_equal(back.position, poses.position)
    np.testing.assert_array_equal(back.quaternion_xyzw, poses.quaternion_xyzw)
    assert [p.name for p in tmp_path.iterdir()] == ["poses.tum"]
    first = path.read_text().splitlines()[1].split()
    assert len(first) == 8 and first[0] == f"{poses.stamp_ns[0] // 10**9}.{poses.stamp_ns[0] % 10**9:09d}"


def test_tum_reads_other_writers_stamps_and_refuses_bad_lines(tmp_path):
    good = tmp_path / "other.txt"
    good.write_text("1305031102.175304 1 2 3 0 0 0 1\n1305031102.2 1 2 3 0 0 0 1  # comment\n")
    np.testing.assert_array_equal(read_tum(good).stamp_ns, [1305031102175304000, 1305031102200000000])
    bad = tmp_path / "bad.txt"
    bad.write_text("# header\n1.0 1 2 3 0 0 0 1\n2.0 1 2 3 0 0 1\n")
    with pytest.raises(InputError, match="line 3: expected 8 values") as err:
        read_tum(bad)
    assert str(bad) in str(err.value)
    with pytest.raises(InputError, match="cannot read"):
        read_tum(tmp_path / "missing.txt")


def test_odometry_bag_round_trip_with_the_same_poses_on_tf(tmp_path):
    poses = random_poses(10)
    bag = write_odometry_bag(tmp_path / "odom_bag", poses, "/odometry/kiss_icp")
    back = read_odometry(bag, "/odometry/kiss_icp")
    np.testing.assert_array_equal(back.stamp_ns, poses.stamp_ns)
    np.testing.assert_array_equal(back.position, poses.position)
    assert (back.frame_id, back.child_frame_id) == ("odom", "base_link")
    with AnyReader([bag], default_typestore=TYPESTORE) as reader:
        (connection,) = [c for c in reader.connections if c.topic == "/tf"]
        tf = [
            reader.deserialize(raw, connection.msgtype).transforms[0]
            for _, _, raw in reader.messages(connections=[connection])
        ]
    assert [(t.header.frame_id, t.child_frame_id) for t in tf] == [("odom", "base_link")] * 10
    assert [t.header.stamp.sec * 10**9 + t.header.stamp.nanosec for t in tf] == poses.stamp_ns.tolist()
    np.testing.assert_array_equal(
        [[t.transform.translation.x, t.transform.translation.y, t.transform.translation.z] for t in tf], poses.position
    )
    without = write_odometry_bag(tmp_path / "no_tf", poses, tf_topic=None)
    assert set(bag_topics(without)) == {"/odometry/kiss_icp"}


def test_trajectory_plot_is_a_png_written_atomically(tmp_path):
    gt = random_poses(20)
    out = plot_trajectory_xy(tmp_path / "figures" / "odometry_test.png", gt, gt, title="test")
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert [p.name for p in out.parent.iterdir()] == ["odometry_test.png"]
