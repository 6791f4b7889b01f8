"""Read ROS 2 bags (any rosbag2 directory rosbags opens) into numpy arrays.

Every function takes the bag directory (or the .mcap file inside it) and a topic
name; defaults are ``TOPICS``, mirrored by ``conf/topics/default.yaml``. Anything
wrong with the bag ends in one ``BagError`` line naming the file and the cause.
Messages come in log-time order, as recorded; nothing is re-sorted or dropped except
non-finite points.
"""

from __future__ import annotations

import os
from collections import deque
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple

import numpy as np
from rosbags.highlevel import AnyReader

from . import messages as m
from .messages import TYPESTORE, BagError, MessageLayoutError


@dataclass(frozen=True)
class Topics:
    """Topic names the stages read; the same defaults as conf/topics/default.yaml."""

    lidar: str = "/livox/lidar"
    camera: str = "/camera/color/image_raw"
    camera_info: str = "/camera/color/camera_info"
    imu: str = "/imu/data"
    odometry: str = "/ground_truth/odom"
    tf_static: str = "/tf_static"
    # Moving frames: map -> base_link from the simulator's ground truth, odom -> base_link
    # in the odometry stage's KISS-ICP bags. Written for viewers (Foxglove, RViz); no stage reads it.
    tf: str = "/tf"


TOPICS = Topics()


class PointCloud(NamedTuple):
    stamp_ns: int
    frame_id: str
    xyz: np.ndarray  # float32 (n, 3), metres, in frame_id
    intensity: np.ndarray | None  # float32 (n,); None without an intensity field
    time_offset_s: np.ndarray | None  # float64 (n,), seconds after stamp_ns; None without a time field


class CameraFrame(NamedTuple):
    stamp_ns: int
    frame_id: str
    rgb: np.ndarray  # uint8 (h, w, 3)


class CameraInfo(NamedTuple):
    stamp_ns: int
    frame_id: str
    width: int
    height: int
    K: np.ndarray  # float64 (3, 3)
    D: np.ndarray  # float64 (n,)
    distortion_model: str
    P: np.ndarray  # float64 (3, 4)


class ImuSeries(NamedTuple):
    stamp_ns: np.ndarray  # int64 (n,)
    accel: np.ndarray  # float64 (n, 3), specific force in m/s^2, IMU frame
    gyro: np.ndarray  # float64 (n, 3), angular rate in rad/s, IMU frame
    frame_id: str


class PoseSeries(NamedTuple):
    stamp_ns: np.ndarray  # int64 (n,)
    position: np.ndarray  # float64 (n, 3), metres, child_frame_id origin in frame_id
    quaternion_xyzw: np.ndarray  # float64 (n, 4)
    frame_id: str
    child_frame_id: str


# ---- opening and iterating ---------------------------------------------------------


def _bag_dir(bag: str | os.PathLike) -> Path:
    path = Path(bag)
    if not path.exists():
        raise BagError(path, "no such bag")
    if path.is_file():
        if path.suffix == ".mcap" and (path.parent / "metadata.yaml").exists():
            return path.parent
        raise BagError(path, "not a rosbag2 directory (pass the folder holding metadata.yaml)")
    if not (path / "metadata.yaml").exists():
        raise BagError(path, "not a rosbag2 directory (no metadata.yaml)")
    return path


@contextmanager
def _open(bag) -> Iterator[tuple[Path, AnyReader]]:
    path = _bag_dir(bag)
    reader = AnyReader([path], default_typestore=TYPESTORE)
    try:
        reader.open()
    except Exception as err:  # rosbags raises many kinds for a damaged file
        raise BagError(path, f"cannot open bag: {_cause(err)}") from err
    try:
        yield path, reader
    finally:
        reader.close()


def _cause(err: Exception) -> str:
    return " ".join(str(err).split()) or type(err).__name__


def _decoded(bag, topic: str, msgtypes: tuple[str, ...], decode: Callable) -> Iterator:
    """decode(msgtype, msg) of every message on topic, in log-time order."""
    with _open(bag) as (path, reader):
        connections = [c for c in reader.connections if c.topic == topic]
        if not connections:
            have = ", ".join(sorted({c.topic for c in reader.connections})) or "none"
            raise BagError(path, f"no topic {topic} (topics: {have})")
        for connection in connections:
            if connection.msgtype not in msgtypes:
                raise BagError(path, f"topic {topic} is {connection.msgtype}, expected {' or '.join(msgtypes)}")
        messages = reader.messages(connections=connections)
        while True:
            try:
                connection, _, raw = next(messages)
                msgtype = connection.msgtype
                msg = reader.deserialize(raw, msgtype)
            except StopIteration:
                return
            except Exception as err:
                raise BagError(path, f"corrupt message on {topic}: {_cause(err)}") from err
            try:
                value = decode(msgtype, msg)
            except MessageLayoutError as err:
                stamp = m.stamp_ns_of(msg.header) if hasattr(msg, "header") else "?"
                raise BagError(path, f"{topic} at {stamp} ns: {err}") from err
            yield value


def bag_topics(bag) -> dict[str, tuple[str, int]]:
    """{topic: (msgtype, message count)}."""
    with _open(bag) as (_, reader):
        return {topic: (info.msgtype, info.msgcount) for topic, info in sorted(reader.topics.items())}


# ---- one reader per message kind ---------------------------------------------------


def iter_pointclouds(bag, topic: str = TOPICS.lidar) -> Iterator[PointCloud]:
    """sensor_msgs/PointCloud2 scans; see messages.TIME_FIELD_NAMES for per-point times."""

    def decode(_, msg):
        xyz, intensity, offsets = m.pointcloud2_arrays(msg)
        return PointCloud(m.stamp_ns_of(msg.header), msg.header.frame_id, xyz, intensity, offsets)

    return _decoded(bag, topic, (m.POINTCLOUD2,), decode)


def iter_images(bag, topic: str = TOPICS.camera) -> Iterator[CameraFrame]:
    """sensor_msgs/Image (rgb8, bgr8, mono8, rgba8, bgra8) or CompressedImage, as RGB."""

    def decode(msgtype, msg):
        rgb = m.image_rgb(msg) if msgtype == m.IMAGE else m.compressed_image_rgb(msg)
        return CameraFrame(m.stamp_ns_of(msg.header), msg.header.frame_id, rgb)

    return _decoded(bag, topic, (m.IMAGE, m.COMPRESSED_IMAGE), decode)


def read_camera_info(bag, topic: str = TOPICS.camera_info) -> CameraInfo:
    """The first sensor_msgs/CameraInfo on topic (intrinsics do not change in a bag)."""

    def decode(_, msg):
        K = np.asarray(msg.k, dtype=np.float64).reshape(3, 3)
        P = np.asarray(msg.p, dtype=np.float64).reshape(3, 4)
        D = np.asarray(msg.d, dtype=np.float64).copy()
        return CameraInfo(
            m.stamp_ns_of(msg.header),
            msg.header.frame_id,
            int(msg.width),
            int(msg.height),
            K,
            D,
            msg.distortion_model,
            P,
        )

    messages = _decoded(bag, topic, (m.CAMERA_INFO,), decode)
    info = next(messages, None)
    messages.close()
    if info is None:
        raise BagError(_bag_dir(bag), f"no messages on {topic}")
    return info


def read_imu(bag, topic: str = TOPICS.imu) -> ImuSeries:
    """All sensor_msgs/Imu samples on topic as arrays (frame_id of the first)."""

    def decode(_, msg):
        a, w = msg.linear_acceleration, msg.angular_velocity
        return m.stamp_ns_of(msg.header), (a.x, a.y, a.z), (w.x, w.y, w.z), msg.header.frame_id

    rows = list(_decoded(bag, topic, (m.IMU,), decode))
    return ImuSeries(
        np.array([r[0] for r in rows], dtype=np.int64),
        np.array([r[1] for r in rows], dtype=np.float64).reshape(-1, 3),
        np.array([r[2] for r in rows], dtype=np.float64).reshape(-1, 3),
        rows[0][3] if rows else "",
    )


def read_odometry(bag, topic: str = TOPICS.odometry) -> PoseSeries:
    """All nav_msgs/Odometry poses on topic as arrays (frame ids of the first)."""

    def decode(_, msg):
        p, q = msg.pose.pose.position, msg.pose.pose.orientation
        return (
            m.stamp_ns_of(msg.header),
            (p.x, p.y, p.z),
            (q.x, q.y, q.z, q.w),
            msg.header.frame_id,
            msg.child_frame_id,
        )

    rows = list(_decoded(bag, topic, (m.ODOMETRY,), decode))
    return PoseSeries(
        np.array([r[0] for r in rows], dtype=np.int64),
        np.array([r[1] for r in rows], dtype=np.float64).reshape(-1, 3),
        np.array([r[2] for r in rows], dtype=np.float64).reshape(-1, 4),
        rows[0][3] if rows else "",
        rows[0][4] if rows else "",
    )


# ---- static transforms -------------------------------------------------------------


def read_tf_static(bag, topic: str = TOPICS.tf_static) -> dict[tuple[str, str], np.ndarray]:
    """{(parent, child): T_parent_child 4x4} from every message on topic (later ones win)."""

    def decode(_, msg):
        return [
            (
                _frame(t.header.frame_id),
                _frame(t.child_frame_id),
                m.transform_matrix(
                    (
                        t.transform.translation.x,
                        t.transform.translation.y,
                        t.transform.translation.z,
                    ),
                    (
                        t.transform.rotation.x,
                        t.transform.rotation.y,
                        t.transform.rotation.z,
                        t.transform.rotation.w,
                    ),
                ),
            )
            for t in msg.transforms
        ]

    transforms = {}
    for entries in _decoded(bag, topic, (m.TF_MESSAGE,), decode):
        transforms.update({(parent, child): matrix for parent, child, matrix in entries})
    return transforms


def _frame(frame_id: str) -> str:
    return frame_id.lstrip("/")  # ROS 1 style "/base_link" names the same frame


def chain_transform(transforms: dict[tuple[str, str], np.ndarray], parent: str, child: str) -> np.ndarray:
    """T_parent_child (4x4) through the tf tree, walking edges either way.

    E.g. base_link -> mast -> lidar_link; the inverse where an edge points the other way.
    """
    parent, child = _frame(parent), _frame(child)
    edges: dict[str, list[tuple[str, np.ndarray]]] = {}
    for (a, b), matrix in transforms.items():
        edges.setdefault(a, []).append((b, matrix))
        edges.setdefault(b, []).append((a, np.linalg.inv(matrix)))
    reached = {parent: np.eye(4)}
    queue = deque([parent])
    while queue:  # breadth first: T_parent_frame for every frame connected to parent
        frame = queue.popleft()
        for neighbour, matrix in edges.get(frame, []):
            if neighbour not in reached:
                reached[neighbour] = reached[frame] @ matrix
                queue.append(neighbour)
    if child not in reached:
        frames = ", ".join(sorted(edges)) or "none"
        raise BagError(None, f"no transform chain from {parent} to {child} (frames: {frames})")
    return reached[child]


def read_extrinsic(bag, parent: str, child: str, topic: str = TOPICS.tf_static) -> np.ndarray:
    """T_parent_child from the bag's /tf_static: read_extrinsic(bag, "base_link", "lidar_link")."""
    transforms = read_tf_static(bag, topic)
    try:
        return chain_transform(transforms, parent, child)
    except BagError as err:
        raise BagError(_bag_dir(bag), err.cause) from None
