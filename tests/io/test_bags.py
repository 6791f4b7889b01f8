"""marstrav.io.bags: round trips of every message kind, atomic and deterministic writes,
real-sensor point layouts built by hand, and one-line errors."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml
from rosbags.highlevel import AnyReader
from rosbags.rosbag2 import StoragePlugin, Writer

from marstrav.errors import InputError
from marstrav.io.bags import (
    POINT_TIME_FIELD,
    TOPICS,
    TYPESTORE,
    BagError,
    BagWriter,
    Topics,
    bag_topics,
    chain_transform,
    iter_images,
    iter_pointclouds,
    read_camera_info,
    read_extrinsic,
    read_imu,
    read_odometry,
    read_tf_static,
)

REPO = Path(__file__).resolve().parents[2]
T = TYPESTORE.types
S = 1_000_000_000  # ns per second


def _cloud(rng, n=500):
    xyz = rng.uniform(-30, 30, (n, 3)).astype(np.float32)
    intensity = rng.uniform(0, 255, n).astype(np.float32)
    time_offset_s = np.sort(rng.uniform(0, 0.1, n))  # float64 in, float32 on the wire
    return xyz, intensity, time_offset_s


def _raw_messages(bag):
    """[(topic, msgtype, log_ns, msg)] through rosbags, for checks below the numpy API."""
    with AnyReader([Path(bag)], default_typestore=TYPESTORE) as reader:
        return [(c.topic, c.msgtype, t, reader.deserialize(raw, c.msgtype)) for c, t, raw in reader.messages()]


def _write_hand_built(path, topic, msgtype, msgs):
    """A bag of messages built by hand, the way another recorder would write them."""
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conn = writer.add_connection(topic, msgtype, typestore=TYPESTORE)
        for msg in msgs:
            stamp_ns = msg.header.stamp.sec * S + msg.header.stamp.nanosec
            writer.write(conn, stamp_ns, TYPESTORE.serialize_cdr(msg, msgtype))


def _header(stamp_ns, frame_id):
    return T["std_msgs/msg/Header"](
        stamp=T["builtin_interfaces/msg/Time"](sec=stamp_ns // S, nanosec=stamp_ns % S),
        frame_id=frame_id,
    )


def _pointcloud2(stamp_ns, frame_id, points, fields, height=1, row_pad=0):
    """PointCloud2 from a structured array (height rows), each row padded by row_pad bytes."""
    width = len(points) // height
    rows = points.view(np.uint8).reshape(height, width * points.itemsize)
    rows = np.hstack([rows, np.full((height, row_pad), 0xAB, np.uint8)])
    pf = [T["sensor_msgs/msg/PointField"](name=n, offset=o, datatype=d, count=1) for n, o, d in fields]
    return T["sensor_msgs/msg/PointCloud2"](
        header=_header(stamp_ns, frame_id),
        height=height,
        width=width,
        fields=pf,
        is_bigendian=False,
        point_step=points.itemsize,
        row_step=rows.shape[1],
        data=rows.reshape(-1),
        is_dense=False,
    )


# ---- config ------------------------------------------------------------------------


def test_topic_defaults_match_config():
    conf = yaml.safe_load((REPO / "conf/topics/default.yaml").read_text())
    assert conf.pop("_target_") == "marstrav.io.bags.Topics"
    assert conf == Topics().__dict__
    assert TOPICS.lidar == "/livox/lidar" and TOPICS.tf_static == "/tf_static"


# ---- round trips -------------------------------------------------------------------


def test_pointcloud_round_trip_exact(tmp_path):
    rng = np.random.default_rng(1)
    scans = [_cloud(rng, n) for n in (500, 3, 0)]
    bag = tmp_path / "bag"
    with BagWriter(bag) as w:
        for i, (xyz, intensity, dt) in enumerate(scans):
            w.write_pointcloud("/livox/lidar", 5 * S + i * 100_000_000, "lidar_link", xyz, intensity, dt)
    clouds = list(iter_pointclouds(bag))
    assert [c.stamp_ns for c in clouds] == [5 * S, 5 * S + 100_000_000, 5 * S + 200_000_000]
    for cloud, (xyz, intensity, dt) in zip(clouds, scans):
        assert cloud.frame_id == "lidar_link"
        assert cloud.xyz.dtype == np.float32 and np.array_equal(cloud.xyz, xyz)
        assert np.array_equal(cloud.intensity, intensity)
        assert cloud.time_offset_s.dtype == np.float64
        assert np.array_equal(cloud.time_offset_s, dt.astype(np.float32).astype(np.float64))


def test_pointcloud_fields_are_what_kiss_icp_reads(tmp_path):
    from kiss_icp.datasets.rosbag import RosbagDataset

    xyz, intensity, dt = _cloud(np.random.default_rng(2))
    bag = tmp_path / "bag"
    with BagWriter(bag) as w:
        w.write_pointcloud("/livox/lidar", 7 * S, "lidar_link", xyz, intensity, dt)
    ((_, msgtype, log_ns, msg),) = _raw_messages(bag)
    assert (msgtype, log_ns) == ("sensor_msgs/msg/PointCloud2", 7 * S)
    assert [(f.name, f.offset, f.datatype) for f in msg.fields] == [
        ("x", 0, 7),
        ("y", 4, 7),
        ("z", 8, 7),
        ("intensity", 12, 7),
        (POINT_TIME_FIELD, 16, 7),
    ]
    points, timestamps = RosbagDataset(bag, "/livox/lidar")[0]  # KISS-ICP's own dataloader
    assert np.array_equal(points, xyz.astype(np.float64))
    assert np.array_equal(timestamps, dt.astype(np.float32).astype(np.float64))


def test_image_round_trip_raw_and_png_exact_jpeg_close(tmp_path):
    rng = np.random.default_rng(3)
    smooth = np.linspace(0, 255, 48 * 64 * 3).reshape(48, 64, 3).astype(np.uint8)
    noisy = rng.integers(0, 256, (48, 64, 3), dtype=np.uint8)
    for compressed, fmt in ((False, "png"), (True, "png"), (True, "jpeg")):
        bag = tmp_path / f"bag_{compressed}_{fmt}"
        with BagWriter(bag, compressed_images=compressed, image_format=fmt) as w:
            w.write_image("/cam", 1 * S, "camera_optical", noisy)
            w.write_image("/cam", 2 * S, "camera_optical", smooth)
        frames = list(iter_images(bag, "/cam"))
        assert [f.stamp_ns for f in frames] == [S, 2 * S]
        assert all(f.frame_id == "camera_optical" and f.rgb.dtype == np.uint8 for f in frames)
        msgtype = bag_topics(bag)["/cam"][0]
        if fmt == "png":
            assert np.array_equal(frames[0].rgb, noisy) and np.array_equal(frames[1].rgb, smooth)
        else:  # lossy, but the colours must not be swapped or shifted
            assert np.abs(frames[1].rgb.astype(int) - smooth).mean() < 3
        assert msgtype == ("sensor_msgs/msg/CompressedImage" if compressed else "sensor_msgs/msg/Image")
    fmt_field = _raw_messages(tmp_path / "bag_True_jpeg")[0][3].format
    assert fmt_field == "rgb8; jpeg compressed bgr8"


@pytest.mark.parametrize("encoding", ["rgb8", "bgr8", "mono8"])
def test_hand_built_image_encodings_with_row_padding(tmp_path, encoding):
    rgb = np.random.default_rng(4).integers(0, 256, (5, 7, 3), dtype=np.uint8)
    if encoding == "mono8":
        rgb = np.repeat(rgb[:, :, :1], 3, axis=2)
    pixels = {"rgb8": rgb, "bgr8": rgb[:, :, ::-1], "mono8": rgb[:, :, :1]}[encoding]
    step = pixels.shape[1] * pixels.shape[2] + 3  # padded rows
    data = np.zeros((5, step), np.uint8)
    data[:, : step - 3] = pixels.reshape(5, -1)
    msg = T["sensor_msgs/msg/Image"](
        header=_header(3 * S, "cam"),
        height=5,
        width=7,
        encoding=encoding,
        is_bigendian=0,
        step=step,
        data=data.reshape(-1),
    )
    _write_hand_built(tmp_path / "bag", "/img", "sensor_msgs/msg/Image", [msg])
    (frame,) = iter_images(tmp_path / "bag", "/img")
    assert np.array_equal(frame.rgb, rgb)


def test_camera_info_round_trip(tmp_path):
    K = np.array([[320.5, 0, 319.5], [0, 321.25, 179.5], [0, 0, 1]])
    D = np.array([0.1, -0.05, 0.001, 0.002, 0.0])
    with BagWriter(tmp_path / "bag") as w:
        w.write_camera_info("/camera/color/camera_info", 4 * S, "camera_optical", 640, 360, K, D)
    info = read_camera_info(tmp_path / "bag")
    assert (info.stamp_ns, info.frame_id, info.width, info.height) == (
        4 * S,
        "camera_optical",
        640,
        360,
    )
    assert np.array_equal(info.K, K) and np.array_equal(info.D, D)
    assert info.distortion_model == "plumb_bob"
    assert np.array_equal(info.P, np.hstack([K, np.zeros((3, 1))]))


def test_imu_round_trip_and_batch_is_byte_identical_to_single_writes(tmp_path):
    rng = np.random.default_rng(5)
    n = 50
    stamps = 10 * S + np.arange(n) * 5_000_000  # 200 Hz
    accel, gyro = rng.normal(0, 1, (n, 3)) + [0, 0, 3.721], rng.normal(0, 0.1, (n, 3))
    quat = rng.normal(size=(n, 4))
    quat /= np.linalg.norm(quat, axis=1, keepdims=True)
    cov = {
        "linear_acceleration_covariance": np.diag([1e-3, 2e-3, 3e-3]),
        "angular_velocity_covariance": np.eye(3) * 1e-5,
    }
    for orientation in (None, quat):
        # same bag name in two folders: the name is inside the MCAP's embedded metadata
        single, batch = (
            tmp_path / f"single_{orientation is None}/bag",
            tmp_path / f"batch_{orientation is None}/bag",
        )
        with BagWriter(single) as w:
            for i in range(n):
                q = None if orientation is None else orientation[i]
                w.write_imu("/imu/data", stamps[i], "imu_link", accel[i], gyro[i], q, **cov)
        with BagWriter(batch) as w:
            w.write_imu_batch("/imu/data", stamps, "imu_link", accel, gyro, orientation, **cov)
        assert (single / "bag.mcap").read_bytes() == (batch / "bag.mcap").read_bytes()
        imu = read_imu(batch)
        assert imu.frame_id == "imu_link" and imu.stamp_ns.dtype == np.int64
        assert np.array_equal(imu.stamp_ns, stamps)
        assert np.array_equal(imu.accel, accel) and np.array_equal(imu.gyro, gyro)
    msg = _raw_messages(batch)[7][3]
    assert np.array_equal([msg.orientation.x, msg.orientation.y, msg.orientation.z, msg.orientation.w], quat[7])
    assert np.array_equal(msg.linear_acceleration_covariance, np.diag([1e-3, 2e-3, 3e-3]).ravel())
    no_orientation = _raw_messages(tmp_path / "batch_True/bag")[0][3]
    assert no_orientation.orientation_covariance[0] == -1.0  # "no orientation" per sensor_msgs/Imu


def test_odometry_round_trip(tmp_path):
    rng = np.random.default_rng(6)
    position = rng.normal(0, 10, (4, 3))
    quat = rng.normal(size=(4, 4))
    quat /= np.linalg.norm(quat, axis=1, keepdims=True)
    with BagWriter(tmp_path / "bag") as w:
        for i in range(4):
            w.write_odometry(
                "/ground_truth/odom",
                i * S // 50,
                "odom",
                "base_link",
                position[i],
                quat[i],
                (0.6, 0, 0),
                (0, 0, 0.1),
            )
    poses = read_odometry(tmp_path / "bag")
    assert np.array_equal(poses.stamp_ns, np.arange(4) * S // 50)
    assert np.array_equal(poses.position, position) and np.array_equal(poses.quaternion_xyzw, quat)
    assert (poses.frame_id, poses.child_frame_id) == ("odom", "base_link")
    twist = _raw_messages(tmp_path / "bag")[0][3].twist.twist
    assert (twist.linear.x, twist.angular.z) == (0.6, 0.1)


def test_tf_static_chain_composes_to_the_hand_worked_matrix(tmp_path):
    # base_link -> mast: up 1 m, yawed +90 deg; mast -> lidar_link: 0.2 m forward, pitched
    # down 15 deg (about +y). Points x_lidar map to base_link by Rz(90) (Ry(15) x + t2) + t1.
    c, s = np.cos(np.radians(15)), np.sin(np.radians(15))
    h = np.sqrt(0.5)
    transforms = [
        ("base_link", "mast", (0.0, 0.0, 1.0), (0.0, 0.0, h, h)),
        (
            "mast",
            "lidar_link",
            (0.2, 0.0, 0.0),
            (0.0, np.sin(np.radians(7.5)), 0.0, np.cos(np.radians(7.5))),
        ),
        ("base_link", "imu_link", (0.1, 0.0, 0.3), (0.0, 0.0, 0.0, 1.0)),
    ]
    with BagWriter(tmp_path / "bag") as w:
        w.write_imu("/imu/data", 2 * S, "imu_link", (0, 0, 3.721), (0, 0, 0))
        w.write_tf_static(transforms)
    expected = np.array(
        [
            [0.0, -1.0, 0.0, 0.0],
            [c, 0.0, s, 0.2],
            [-s, 0.0, c, 1.0],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )
    tf = read_tf_static(tmp_path / "bag")
    assert set(tf) == {("base_link", "mast"), ("mast", "lidar_link"), ("base_link", "imu_link")}
    np.testing.assert_allclose(chain_transform(tf, "base_link", "lidar_link"), expected, atol=1e-12)
    np.testing.assert_allclose(
        read_extrinsic(tmp_path / "bag", "lidar_link", "base_link"),
        np.linalg.inv(expected),
        atol=1e-12,
    )
    # imu_link -> lidar_link goes up to base_link and down again
    np.testing.assert_allclose(
        chain_transform(tf, "imu_link", "lidar_link")[:3, 3],
        expected[:3, 3] - [0.1, 0, 0.3],
        atol=1e-12,
    )
    first = _raw_messages(tmp_path / "bag")[0]
    assert first[0] == "/tf_static" and first[2] == 2 * S  # stamped at the bag's start, first
    with pytest.raises(BagError, match=r"bag: no transform chain from base_link to camera_link"):
        read_extrinsic(tmp_path / "bag", "base_link", "camera_link")


def test_tf_is_one_stamped_transform_a_message_with_tf2_ros_qos(tmp_path):
    with BagWriter(tmp_path / "bag") as w:
        for i in range(3):
            w.write_tf(i * S // 50, "map", "base_link", (i, 2.0, 0.5), (0.0, 0.0, 0.0, 1.0))
        w.write_tf(S, "odom", "base_link", (9.0, 0, 0), (0, 0, 0, 1), topic="/rover/tf")
    messages = _raw_messages(tmp_path / "bag")
    assert [(topic, log_ns) for topic, _, log_ns, _ in messages] == [
        ("/tf", 0),
        ("/tf", S // 50),
        ("/tf", 2 * S // 50),
        ("/rover/tf", S),
    ]
    (tf,) = messages[1][3].transforms
    assert (tf.header.frame_id, tf.child_frame_id) == ("map", "base_link")
    assert tf.header.stamp.nanosec == S // 50
    assert (tf.transform.translation.x, tf.transform.translation.y) == (1.0, 2.0)
    assert messages[0][1] == "tf2_msgs/msg/TFMessage"
    with AnyReader([tmp_path / "bag"], default_typestore=TYPESTORE) as reader:
        qos = {c.topic: c.ext.offered_qos_profiles[0] for c in reader.connections}
    # tf2_ros' TransformBroadcaster: keep last 100, reliable, volatile
    assert qos["/tf"].depth == 100 and qos["/tf"].durability.name == "VOLATILE"


def test_out_of_order_calls_are_written_in_log_time_order(tmp_path):
    with BagWriter(tmp_path / "bag") as w:
        w.write_imu_batch("/imu/data", [3 * S, 4 * S], "imu", np.zeros((2, 3)), np.zeros((2, 3)))
        w.write_pointcloud("/livox/lidar", 2 * S, "lidar", np.zeros((1, 3)), [1.0], [0.0])
        w.write_imu("/imu/data", 1 * S, "imu", (0, 0, 1), (0, 0, 0))
        w.write_odometry("/ground_truth/odom", 3 * S, "odom", "base_link", (0, 0, 0), (0, 0, 0, 1))
    rows = _raw_messages(tmp_path / "bag")
    assert [(topic, t) for topic, _, t, _ in rows] == [
        ("/imu/data", S),
        ("/livox/lidar", 2 * S),
        ("/imu/data", 3 * S),
        ("/ground_truth/odom", 3 * S),
        ("/imu/data", 4 * S),
    ]


# ---- atomic, deterministic ---------------------------------------------------------


def test_exception_inside_the_context_leaves_nothing(tmp_path):
    bag = tmp_path / "segment_0001"
    with pytest.raises(RuntimeError, match="rover flipped"):
        with BagWriter(bag) as w:
            w.write_imu("/imu/data", S, "imu", (0, 0, 1), (0, 0, 0))
            raise RuntimeError("rover flipped")
    assert list(tmp_path.iterdir()) == []
    with BagWriter(bag) as w:
        w.write_imu("/imu/data", S, "imu", (0, 0, 1), (0, 0, 0))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["segment_0001"]
    assert sorted(p.name for p in bag.iterdir()) == ["metadata.yaml", "segment_0001.mcap"]
    assert "partial" not in (bag / "metadata.yaml").read_text()
    with pytest.raises(BagError, match="segment_0001: exists already"):
        with BagWriter(bag):
            pass


def _write_everything(bag, compressed):
    rng = np.random.default_rng(7)
    with BagWriter(bag, compressed_images=compressed) as w:
        w.write_tf_static([("base_link", "lidar_link", (0.3, 0, 0.8), (0, 0.13, 0, 0.99))])
        w.write_camera_info("/camera/color/camera_info", 0, "cam", 64, 48, np.eye(3), np.zeros(5))
        for i in range(3):
            w.write_pointcloud("/livox/lidar", i * S // 10, "lidar_link", *_cloud(rng, 2000))
            w.write_image(
                "/camera/color/image_raw",
                i * S // 10,
                "cam",
                rng.integers(0, 256, (48, 64, 3), dtype=np.uint8),
            )
        w.write_imu_batch(
            "/imu/data",
            np.arange(60) * 5_000_000,
            "imu",
            rng.normal(size=(60, 3)),
            rng.normal(size=(60, 3)),
        )
        w.write_odometry("/ground_truth/odom", 0, "odom", "base_link", (1, 2, 3), (0, 0, 0, 1))


@pytest.mark.parametrize("compressed", [False, True])
def test_same_input_same_bytes(tmp_path, compressed):
    _write_everything(tmp_path / "a" / "bag", compressed)
    _write_everything(tmp_path / "b" / "bag", compressed)
    for name in ("bag.mcap", "metadata.yaml"):
        assert (tmp_path / "a/bag" / name).read_bytes() == (tmp_path / "b/bag" / name).read_bytes()
    assert bag_topics(tmp_path / "a/bag") == {
        "/camera/color/camera_info": ("sensor_msgs/msg/CameraInfo", 1),
        "/camera/color/image_raw": (
            "sensor_msgs/msg/" + ("CompressedImage" if compressed else "Image"),
            3,
        ),
        "/ground_truth/odom": ("nav_msgs/msg/Odometry", 1),
        "/imu/data": ("sensor_msgs/msg/Imu", 60),
        "/livox/lidar": ("sensor_msgs/msg/PointCloud2", 3),
        "/tf_static": ("tf2_msgs/msg/TFMessage", 1),
    }


# ---- point layouts of real sensors, built by hand ----------------------------------

OUSTER = np.dtype(
    {
        "names": ["x", "y", "z", "intensity", "t", "reflectivity", "ring", "ambient", "range"],
        "formats": ["<f4", "<f4", "<f4", "<f4", "<u4", "<u2", "<u2", "<u2", "<u4"],
        "offsets": [0, 4, 8, 16, 20, 24, 26, 28, 32],
        "itemsize": 48,
    }
)
OUSTER_FIELDS = [
    ("x", 0, 7),
    ("y", 4, 7),
    ("z", 8, 7),
    ("intensity", 16, 7),
    ("t", 20, 6),
    ("reflectivity", 24, 4),
    ("ring", 26, 4),
    ("ambient", 28, 4),
    ("range", 32, 6),
]


def test_ouster_layout_t_uint32_ns_organised_padded_with_nan(tmp_path):
    rng = np.random.default_rng(8)
    points = np.zeros(2 * 6, OUSTER)  # 2 rings x 6 columns
    points["x"], points["y"], points["z"] = rng.normal(0, 5, (3, 12)).astype(np.float32)
    points["intensity"] = np.arange(12, dtype=np.float32)
    points["t"] = np.tile(np.arange(6, dtype=np.uint32) * 16_667_000, 2)  # ns after the stamp
    points["x"][3] = np.nan  # no return
    msg = _pointcloud2(1_700_000_000 * S + 123, "os_sensor", points, OUSTER_FIELDS, height=2, row_pad=8)
    _write_hand_built(tmp_path / "bag", "/ouster/points", "sensor_msgs/msg/PointCloud2", [msg])
    (cloud,) = iter_pointclouds(tmp_path / "bag", "/ouster/points")
    keep = np.arange(12) != 3
    assert cloud.stamp_ns == 1_700_000_000 * S + 123 and cloud.frame_id == "os_sensor"
    assert np.array_equal(cloud.xyz, np.stack([points[c] for c in "xyz"], axis=1)[keep])
    assert np.array_equal(cloud.intensity, np.arange(12, dtype=np.float32)[keep])
    expected_s = np.tile(np.arange(6) * 0.016667, 2)[keep]
    np.testing.assert_allclose(cloud.time_offset_s, expected_s, rtol=0, atol=1e-12)


@pytest.mark.parametrize("unit_ns", [1, S], ids=["seconds", "nanoseconds"])
def test_livox_hesai_absolute_float64_timestamp_and_float64_xyz(tmp_path, unit_ns):
    """Livox driver 2 writes absolute float64 ns in `timestamp`, Hesai absolute float64 s."""
    stamp_ns = 1_700_000_000 * S
    offsets_s = np.array([0.0, 0.025, 0.05, 0.099])
    dtype = np.dtype([("x", "<f8"), ("y", "<f8"), ("z", "<f8"), ("timestamp", "<f8")])
    points = np.zeros(5, dtype)
    points["x"], points["y"], points["z"] = (
        [1.5, -2.25, 40.0, 0.0, np.nan],
        [0.5, 1, 2, 3, 4],
        [0.0, -1, 1, 2, 3],
    )
    points["timestamp"][:4] = (stamp_ns + offsets_s * S) / (S / unit_ns)
    points["timestamp"][4] = np.nan  # a no-return with no time either: dropped, not an error
    fields = [("x", 0, 8), ("y", 8, 8), ("z", 16, 8), ("timestamp", 24, 8)]
    _write_hand_built(
        tmp_path / "bag",
        "/lidar",
        "sensor_msgs/msg/PointCloud2",
        [_pointcloud2(stamp_ns, "livox", points, fields)],
    )
    (cloud,) = iter_pointclouds(tmp_path / "bag", "/lidar")
    assert cloud.intensity is None
    assert np.array_equal(cloud.xyz[:, 0], np.float32([1.5, -2.25, 40.0, 0.0]))
    # float64 absolute times carry ~1 us (s) or ~256 ns (ns) of rounding at epoch scale
    np.testing.assert_allclose(cloud.time_offset_s, offsets_s, rtol=0, atol=1e-6)


def test_cloud_without_time_field_gives_none(tmp_path):
    points = np.zeros(3, np.dtype([("x", "<f4"), ("y", "<f4"), ("z", "<f4")]))
    points["z"] = [1, 2, 3]
    msg = _pointcloud2(S, "velodyne", points, [("x", 0, 7), ("y", 4, 7), ("z", 8, 7)])
    _write_hand_built(tmp_path / "bag", "/points", "sensor_msgs/msg/PointCloud2", [msg])
    (cloud,) = iter_pointclouds(tmp_path / "bag", "/points")
    assert cloud.time_offset_s is None and np.array_equal(cloud.xyz[:, 2], [1, 2, 3])


# ---- errors: one line, naming the file and the cause ------------------------------


@pytest.fixture
def small_bag(tmp_path):
    bag = tmp_path / "run_07"
    with BagWriter(bag) as w:
        w.write_imu("/imu/data", S, "imu", (0, 0, 1), (0, 0, 0))
        w.write_pointcloud("/livox/lidar", S, "lidar", np.ones((4, 3)), np.ones(4), np.zeros(4))
    return bag


def _one_line(err) -> str:
    text = str(err.value)
    assert "\n" not in text
    return text


def test_missing_and_not_a_bag(tmp_path):
    with pytest.raises(BagError) as err:
        read_imu(tmp_path / "nope")
    assert _one_line(err) == f"{tmp_path / 'nope'}: no such bag"
    (tmp_path / "empty").mkdir()
    with pytest.raises(BagError, match="empty: not a rosbag2 directory"):
        bag_topics(tmp_path / "empty")


def test_truncated_bag_names_the_file(small_bag):
    mcap = small_bag / "run_07.mcap"
    mcap.write_bytes(mcap.read_bytes()[:-100])
    with pytest.raises(BagError) as err:
        read_imu(small_bag)
    assert isinstance(err.value, ValueError) and isinstance(err.value, InputError)
    assert err.value.source == str(small_bag)  # what a stage prints as the file
    text = _one_line(err)
    assert text.startswith(f"{small_bag}: cannot open bag") and "magic" in text


def test_unknown_topic_lists_the_topics(small_bag):
    with pytest.raises(BagError) as err:
        read_imu(small_bag, "/imu/raw")
    assert _one_line(err) == f"{small_bag}: no topic /imu/raw (topics: /imu/data, /livox/lidar)"


def test_wrong_message_type(small_bag):
    with pytest.raises(BagError) as err:
        read_imu(small_bag, "/livox/lidar")
    expected = "topic /livox/lidar is sensor_msgs/msg/PointCloud2, expected sensor_msgs/msg/Imu"
    assert _one_line(err) == f"{small_bag}: {expected}"


def test_mcap_file_path_is_accepted(small_bag):
    assert len(read_imu(small_bag / "run_07.mcap").stamp_ns) == 1
