"""BagWriter: numpy arrays -> one ROS 2 bag directory (MCAP storage), atomically.

Ordering: calls may come in any order (a whole IMU batch before the LiDAR scans of
the same seconds, say). Each message is serialised at once into a spool file and the
bag is written at the end sorted by log time (stable, so equal stamps keep call
order), which gives the non-decreasing log-time order rosbag2 records. Memory holds
only the index. Log time is the header stamp: a simulator has no receive time.

Atomicity: everything is written under ``.<name>.partial-*/`` next to ``path``;
the finished bag directory is renamed to ``path`` only when the context exits
cleanly, so an interrupted run leaves nothing a pipeline could take for output.
The bag directory is created as ``<tmp>/<name>`` so the MCAP file inside is already
called ``<name>.mcap`` and metadata.yaml never mentions the temporary name.

Determinism: rosbags 0.11.9 writes no wall-clock time (MCAP header says only
``rosbags-0.11.9``; metadata.yaml holds message times), so the same calls give the
same bytes; ``tests/io/test_bags.py`` checks it.
"""

from __future__ import annotations

import mmap
import os
import shutil
import tempfile
from pathlib import Path

import numpy as np
from rosbags.rosbag2 import StoragePlugin, Writer

from . import messages as m
from .messages import TYPESTORE, BagError

TF_STATIC_TOPIC = "/tf_static"
TF_TOPIC = "/tf"


class BagWriter:
    """Context manager writing one bag; methods take numpy arrays and plain numbers.

    ``compressed_images`` writes camera frames as sensor_msgs/CompressedImage
    (``image_format`` "png", lossless, or "jpeg" at ``jpeg_quality``) on the topic
    given, as is: name it ``.../compressed`` in config if you follow image_transport.
    """

    def __init__(
        self,
        path: str | os.PathLike,
        compressed_images: bool = False,
        image_format: str = "png",
        jpeg_quality: int = 90,
    ) -> None:
        self.path = Path(path)
        self.compressed_images = compressed_images
        self.image_format = image_format
        self.jpeg_quality = jpeg_quality
        self._tmp_root: Path | None = None
        self._topics: dict[str, tuple[str, object]] = {}  # topic -> (msgtype, qos), first-use order
        self._index: list[tuple[int, int, str, int, int]] = []  # (log_ns, seq, topic, offset, size)
        self._pending_tf_static: list[tuple] = []

    # ---- context ---------------------------------------------------------------------

    def __enter__(self) -> BagWriter:
        if self.path.exists():
            raise BagError(self.path, "exists already, not overwriting")
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._tmp_root = Path(tempfile.mkdtemp(prefix=f".{self.path.name}.partial-", dir=self.path.parent))
        self._spool = open(self._tmp_root / "spool.bin", "w+b")
        return self

    def __exit__(self, exc_type, exc, tb) -> bool:
        try:
            if exc_type is None:
                self._finish()
        finally:
            self._spool.close()
            shutil.rmtree(self._tmp_root, ignore_errors=True)
        return False

    # ---- one method per message kind -----------------------------------------------

    def write_pointcloud(self, topic, stamp_ns, frame_id, xyz, intensity, time_offset_s) -> None:
        """xyz (n, 3), intensity (n,), time_offset_s (n,): seconds after stamp_ns."""
        msg = m.pointcloud2_msg(stamp_ns, frame_id, xyz, intensity, time_offset_s)
        self._put(topic, m.POINTCLOUD2, stamp_ns, msg)

    def write_image(self, topic, stamp_ns, frame_id, rgb) -> None:
        """rgb (h, w, 3) uint8 -> Image rgb8, or CompressedImage if compressed_images."""
        if self.compressed_images:
            msg = m.compressed_image_msg(stamp_ns, frame_id, rgb, self.image_format, self.jpeg_quality)
            self._put(topic, m.COMPRESSED_IMAGE, stamp_ns, msg)
        else:
            self._put(topic, m.IMAGE, stamp_ns, m.image_msg(stamp_ns, frame_id, rgb))

    def write_camera_info(self, topic, stamp_ns, frame_id, width, height, K, D, distortion_model="plumb_bob") -> None:
        msg = m.camera_info_msg(stamp_ns, frame_id, width, height, K, D, distortion_model)
        self._put(topic, m.CAMERA_INFO, stamp_ns, msg)

    def write_imu(
        self,
        topic,
        stamp_ns,
        frame_id,
        linear_acceleration,
        angular_velocity,
        orientation_xyzw=None,
        orientation_covariance=None,
        angular_velocity_covariance=None,
        linear_acceleration_covariance=None,
    ) -> None:
        """Specific force (m/s^2), angular rate (rad/s) in the IMU frame; covariances (3, 3)."""
        msg = m.imu_msg(
            stamp_ns,
            frame_id,
            linear_acceleration,
            angular_velocity,
            orientation_xyzw,
            orientation_covariance,
            angular_velocity_covariance,
            linear_acceleration_covariance,
        )
        self._put(topic, m.IMU, stamp_ns, msg)

    def write_imu_batch(
        self,
        topic,
        stamp_ns,
        frame_id,
        linear_acceleration,
        angular_velocity,
        orientation_xyzw=None,
        orientation_covariance=None,
        angular_velocity_covariance=None,
        linear_acceleration_covariance=None,
    ) -> None:
        """n samples at once: stamp_ns (n,), accel (n, 3), gyro (n, 3), orientation (n, 4) or None.

        Byte-identical to n write_imu calls: one message is serialised as a template and
        the stamps and vectors are written into copies of it (CDR puts the header first
        and the 37 float64 of orientation, vectors and covariances last).
        """
        stamps = np.asarray(stamp_ns, dtype=np.int64).reshape(-1)
        accel = np.asarray(linear_acceleration, dtype=np.float64).reshape(-1, 3)
        gyro = np.asarray(angular_velocity, dtype=np.float64).reshape(-1, 3)
        n = len(stamps)
        if len(accel) != n or len(gyro) != n:
            raise ValueError(f"write_imu_batch: {n} stamps, {len(accel)} accel, {len(gyro)} gyro rows")
        if n == 0:
            return
        has_orientation = orientation_xyzw is not None
        quat = np.asarray(orientation_xyzw, dtype=np.float64).reshape(-1, 4) if has_orientation else None
        if has_orientation and len(quat) != n:
            raise ValueError(f"write_imu_batch: {n} stamps, {len(quat)} orientation rows")
        template = m.imu_msg(
            0,
            frame_id,
            accel[0],
            gyro[0],
            quat[0] if has_orientation else None,
            orientation_covariance,
            angular_velocity_covariance,
            linear_acceleration_covariance,
        )
        blob = np.frombuffer(TYPESTORE.serialize_cdr(template, m.IMU, little_endian=True), np.uint8)
        tail = 37 * 8  # orientation 4 + cov 9 + gyro 3 + cov 9 + accel 3 + cov 9, float64
        rows = np.tile(blob, (n, 1))
        sec, nanosec = np.divmod(stamps, 1_000_000_000)
        if sec.min() < 0 or sec.max() >= 2**31:  # builtin_interfaces/Time.sec is int32
            raise ValueError(f"{self.path}: IMU stamps outside the int32 seconds range on {topic}")
        rows[:, 4:8] = sec.astype("<i4").view(np.uint8).reshape(n, 4)
        rows[:, 8:12] = nanosec.astype("<u4").view(np.uint8).reshape(n, 4)
        floats = np.frombuffer(blob[-tail:].tobytes(), dtype="<f8").reshape(1, 37).repeat(n, axis=0)
        if has_orientation:
            floats[:, 0:4] = quat
        floats[:, 13:16] = gyro
        floats[:, 25:28] = accel
        rows[:, -tail:] = floats.view(np.uint8).reshape(n, tail)
        self._put_serialised(topic, m.IMU, stamps, rows)

    def write_odometry(
        self,
        topic,
        stamp_ns,
        frame_id,
        child_frame_id,
        position,
        quaternion_xyzw,
        linear_velocity=(0.0, 0.0, 0.0),
        angular_velocity=(0.0, 0.0, 0.0),
    ) -> None:
        """Pose of child_frame_id in frame_id; twist (m/s, rad/s) in child_frame_id."""
        msg = m.odometry_msg(
            stamp_ns,
            frame_id,
            child_frame_id,
            position,
            quaternion_xyzw,
            linear_velocity,
            angular_velocity,
        )
        self._put(topic, m.ODOMETRY, stamp_ns, msg)

    def write_tf_static(self, transforms, stamp_ns: int | None = None) -> None:
        """(parent, child, translation (3,), quaternion xyzw) entries on /tf_static.

        stamp_ns None stamps them at the bag's first message, so a player latches them
        before any data (decided when the bag is closed).
        """
        transforms = [(p, c, np.asarray(t, float), np.asarray(q, float)) for p, c, t, q in transforms]
        if stamp_ns is None:
            self._register(TF_STATIC_TOPIC, m.TF_MESSAGE)  # keeps connections in first-use order
            self._pending_tf_static.append(transforms)
        else:
            self._put(TF_STATIC_TOPIC, m.TF_MESSAGE, stamp_ns, m.tf_message(stamp_ns, transforms))

    def write_tf(
        self,
        stamp_ns: int,
        parent: str,
        child: str,
        translation,
        quaternion_xyzw,
        topic: str = TF_TOPIC,
    ) -> None:
        """One T_parent_child (translation (3,) m, quaternion xyzw) on /tf, stamped and logged
        at stamp_ns: a moving frame such as map -> base_link (tf2_msgs/TFMessage)."""
        msg = m.tf_message(stamp_ns, [(parent, child, translation, quaternion_xyzw)])
        self._put(topic, m.TF_MESSAGE, stamp_ns, msg)

    # ---- spool ---------------------------------------------------------------------

    def _put(self, topic: str, msgtype: str, stamp_ns: int, msg, seq: int | None = None) -> None:
        # little-endian CDR on every host: same bytes anywhere, and what write_imu_batch patches
        data = np.frombuffer(TYPESTORE.serialize_cdr(msg, msgtype, little_endian=True), np.uint8)
        self._put_serialised(topic, msgtype, np.array([stamp_ns], dtype=np.int64), data[None, :], seq)

    def _put_serialised(self, topic, msgtype, stamps_ns: np.ndarray, rows: np.ndarray, seq=None) -> None:
        """rows: (n, size) uint8, one serialised message per row, appended to the spool."""
        if self._tmp_root is None:
            raise BagError(self.path, "BagWriter used outside its `with` block")
        if (stamps_ns < 0).any():
            raise ValueError(f"{self.path}: negative stamp on {topic}")
        self._register(topic, msgtype)
        offset = self._spool.tell()
        self._spool.write(np.ascontiguousarray(rows).tobytes())
        size = rows.shape[1]
        first = len(self._index) if seq is None else seq
        self._index.extend(
            (int(t), first + i, topic, offset + i * size, size) for i, t in enumerate(stamps_ns.tolist())
        )

    def _register(self, topic: str, msgtype: str) -> None:
        known = self._topics.get(topic)
        if known is None:
            if topic == TF_STATIC_TOPIC:
                qos = m.TF_STATIC_QOS
            else:
                qos = m.TF_QOS if msgtype == m.TF_MESSAGE else m.SENSOR_QOS
            self._topics[topic] = (msgtype, qos)
        elif known[0] != msgtype:
            raise BagError(self.path, f"topic {topic} has type {known[0]}, cannot also write {msgtype}")

    def _finish(self) -> None:
        first_ns = min((entry[0] for entry in self._index), default=0)
        for transforms in self._pending_tf_static:
            # seq -1: before the first message of the same stamp
            self._put(TF_STATIC_TOPIC, m.TF_MESSAGE, first_ns, m.tf_message(first_ns, transforms), seq=-1)
        self._spool.flush()
        bag_dir = self._tmp_root / self.path.name
        self._write_sorted(bag_dir)
        if self.path.exists():
            raise BagError(self.path, "appeared while writing, not overwriting")
        os.rename(bag_dir, self.path)

    def _write_sorted(self, bag_dir: Path) -> None:
        order = sorted(self._index, key=lambda entry: (entry[0], entry[1]))
        spool = mmap.mmap(self._spool.fileno(), 0, access=mmap.ACCESS_READ) if order else None
        try:
            with Writer(bag_dir, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
                connections = {
                    topic: writer.add_connection(topic, msgtype, typestore=TYPESTORE, offered_qos_profiles=[qos])
                    for topic, (msgtype, qos) in self._topics.items()
                }
                for log_ns, _, topic, offset, size in order:
                    writer.write(connections[topic], log_ns, spool[offset : offset + size])
        finally:
            if spool is not None:
                spool.close()
