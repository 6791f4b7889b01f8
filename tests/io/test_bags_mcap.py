"""Our bags read by a reader that is not rosbags: the `mcap` package with its ROS 2 decoder."""

from __future__ import annotations

import numpy as np
import pytest
import yaml
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from marstrav.io.bags import BagWriter

S = 1_000_000_000
LIDAR, CAMERA, IMU, ODOM = (
    "/livox/lidar",
    "/camera/color/image_raw",
    "/imu/data",
    "/ground_truth/odom",
)


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    """A short drive: 10 Hz LiDAR, 5 Hz camera, 200 Hz IMU, 50 Hz odometry, extrinsics."""
    rng = np.random.default_rng(11)
    bag = tmp_path_factory.mktemp("mcap") / "drive"
    t0 = 1_000 * S
    scans = [
        (
            rng.uniform(-20, 20, (300, 3)).astype(np.float32),
            rng.uniform(0, 1, 300).astype(np.float32),
            np.linspace(0.0, 0.099, 300, dtype=np.float32),
        )
        for _ in range(5)
    ]
    images = [rng.integers(0, 256, (24, 32, 3), dtype=np.uint8) for _ in range(3)]
    imu_stamps = t0 + np.arange(100) * 5_000_000
    accel = rng.normal(0, 0.2, (100, 3)) + [0, 0, 3.721]
    with BagWriter(bag) as w:
        # written in an order a simulator might use: whole IMU batch first
        w.write_imu_batch(IMU, imu_stamps, "imu_link", accel, rng.normal(0, 0.01, (100, 3)))
        for i, scan in enumerate(scans):
            w.write_pointcloud(LIDAR, t0 + i * S // 10, "lidar_link", *scan)
        for i, rgb in enumerate(images):
            w.write_image(CAMERA, t0 + i * S // 5, "camera_optical", rgb)
        for i in range(25):
            w.write_odometry(
                ODOM,
                t0 + i * S // 50,
                "odom",
                "base_link",
                (0.012 * i, 0, 0),
                (0, 0, 0, 1),
                (0.6, 0, 0),
            )
        w.write_tf_static([("base_link", "lidar_link", (0.2, 0, 0.9), (0, 0.1305, 0, 0.9914))])
    return {
        "mcap": bag / "drive.mcap",
        "t0": t0,
        "scans": scans,
        "images": images,
        "imu_stamps": imu_stamps,
        "accel": accel,
    }


def _decoded(path, topics=None):
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        return [
            (ch.topic, schema.name, msg.log_time, dec)
            for schema, ch, msg, dec in reader.iter_decoded_messages(topics=topics)
        ]


def _stamp_ns(header):
    return header.stamp.sec * S + header.stamp.nanosec


def test_types_qos_and_counts(recording):
    with open(recording["mcap"], "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        assert reader.get_header().profile == "ros2"
        summary = reader.get_summary()
    channels = {ch.topic: ch for ch in summary.channels.values()}
    types = {topic: summary.schemas[ch.schema_id].name for topic, ch in channels.items()}
    assert types == {
        IMU: "sensor_msgs/msg/Imu",
        LIDAR: "sensor_msgs/msg/PointCloud2",
        CAMERA: "sensor_msgs/msg/Image",
        ODOM: "nav_msgs/msg/Odometry",
        "/tf_static": "tf2_msgs/msg/TFMessage",
    }
    assert all(ch.message_encoding == "cdr" for ch in channels.values())
    counts = {summary.channels[cid].topic: n for cid, n in summary.statistics.channel_message_counts.items()}
    assert counts == {IMU: 100, LIDAR: 5, CAMERA: 3, ODOM: 25, "/tf_static": 1}
    (tf_qos,) = yaml.safe_load(channels["/tf_static"].metadata["offered_qos_profiles"])
    assert (tf_qos["durability"], tf_qos["reliability"], tf_qos["history"], tf_qos["depth"]) == (
        "transient_local",
        "reliable",
        "keep_last",
        1,
    )


def test_file_order_is_log_time_order_and_stamps_match(recording):
    with open(recording["mcap"], "rb") as f:
        file_order = [m.log_time for _, _, m in make_reader(f).iter_messages(log_time_order=False)]
    assert file_order == sorted(file_order) and file_order[0] == recording["t0"]
    rows = _decoded(recording["mcap"])
    per_topic: dict[str, list[int]] = {}
    for topic, _, log_time, dec in rows:
        stamp = _stamp_ns(dec.transforms[0].header if topic == "/tf_static" else dec.header)
        assert stamp == log_time
        per_topic.setdefault(topic, []).append(stamp)
    assert all(np.all(np.diff(s) > 0) for s in per_topic.values())
    assert np.array_equal(per_topic[IMU], recording["imu_stamps"])
    assert rows[0][0] == "/tf_static"  # extrinsics before any data


def test_decoded_fields_match_what_was_written(recording):
    lidar = _decoded(recording["mcap"], [LIDAR])
    point_dtype = np.dtype([("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("intensity", "<f4"), ("time", "<f4")])
    for (_, _, _, dec), (xyz, intensity, dt) in zip(lidar, recording["scans"]):
        assert [(f.name, f.offset, f.datatype) for f in dec.fields] == [
            ("x", 0, 7),
            ("y", 4, 7),
            ("z", 8, 7),
            ("intensity", 12, 7),
            ("time", 16, 7),
        ]
        assert (dec.height, dec.width, dec.point_step, dec.row_step) == (1, 300, 20, 6000)
        points = np.frombuffer(bytes(dec.data), dtype=point_dtype)
        assert np.array_equal(points["y"], xyz[:, 1]) and np.array_equal(points["time"], dt)
        assert np.array_equal(points["intensity"], intensity)
    (_, _, _, image), *_ = _decoded(recording["mcap"], [CAMERA])
    assert (image.encoding, image.height, image.width, image.step) == ("rgb8", 24, 32, 96)
    assert np.array_equal(np.frombuffer(bytes(image.data), np.uint8).reshape(24, 32, 3), recording["images"][0])
    imu = _decoded(recording["mcap"], [IMU])
    got = np.array([[d.linear_acceleration.x, d.linear_acceleration.y, d.linear_acceleration.z] for *_, d in imu])
    assert np.array_equal(got, recording["accel"]) and imu[0][3].header.frame_id == "imu_link"
    ((*_, tf),) = _decoded(recording["mcap"], ["/tf_static"])
    t = tf.transforms[0]
    assert (
        t.header.frame_id,
        t.child_frame_id,
        t.transform.translation.z,
        t.transform.rotation.y,
    ) == ("base_link", "lidar_link", 0.9, 0.1305)
    odom = _decoded(recording["mcap"], [ODOM])
    assert odom[3][3].child_frame_id == "base_link" and odom[3][3].pose.pose.position.x == 0.012 * 3
