"""ROS 2 message layouts: numpy arrays in, ROS message objects out (and back).

The only place in the project that knows field names of sensor_msgs, nav_msgs and
tf2_msgs. ``bag_writer`` and ``bag_reader`` call these builders and decoders; every
other module sees numpy arrays and plain numbers.

Conventions: stamps are integer nanoseconds (``stamp_ns``); quaternions are
``(x, y, z, w)``; a transform ``T_parent_child`` (4x4) maps points in the child frame
into the parent frame, as a ``/tf_static`` entry with ``header.frame_id = parent``.
"""

from __future__ import annotations

import cv2
import numpy as np
from rosbags.interfaces import (
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)
from rosbags.typesys import Stores, get_typestore

from marstrav.errors import InputError

TYPESTORE = get_typestore(Stores.ROS2_HUMBLE)
TYPES = TYPESTORE.types

POINTCLOUD2 = "sensor_msgs/msg/PointCloud2"
IMAGE = "sensor_msgs/msg/Image"
COMPRESSED_IMAGE = "sensor_msgs/msg/CompressedImage"
CAMERA_INFO = "sensor_msgs/msg/CameraInfo"
IMU = "sensor_msgs/msg/Imu"
ODOMETRY = "nav_msgs/msg/Odometry"
TF_MESSAGE = "tf2_msgs/msg/TFMessage"

# Per-point time written by BagWriter: float32 seconds relative to header.stamp, the
# Velodyne driver's layout. KISS-ICP's reader takes the first field named "t",
# "timestamp" or "time" and min-max normalises it per scan, so any of them deskews;
# "time" is the one whose meaning (relative float seconds) matches time_offset_s.
POINT_TIME_FIELD = "time"

# sensor_msgs/PointField.datatype codes and their numpy types.
POINTFIELD_DTYPES = {1: "i1", 2: "u1", 3: "i2", 4: "u2", 5: "i4", 6: "u4", 7: "f4", 8: "f8"}
FLOAT32 = 7

# The profile tf2_ros' StaticTransformBroadcaster offers and rosbag2 records for
# /tf_static, so that `ros2 bag play` latches the extrinsics for late subscribers.
_INFINITE = QosTime(sec=9223372036, nsec=854775807)
TF_STATIC_QOS = Qos(
    history=QosHistory.KEEP_LAST,
    depth=1,
    reliability=QosReliability.RELIABLE,
    durability=QosDurability.TRANSIENT_LOCAL,
    deadline=_INFINITE,
    lifespan=_INFINITE,
    liveliness=QosLiveliness.AUTOMATIC,
    liveliness_lease_duration=_INFINITE,
    avoid_ros_namespace_conventions=False,
)
# rclcpp's default publisher profile (keep last 10, reliable, volatile) for the rest.
SENSOR_QOS = TF_STATIC_QOS._replace(depth=10, durability=QosDurability.VOLATILE)
# tf2_ros' TransformBroadcaster (DynamicBroadcasterQoS): as the default, keep last 100.
TF_QOS = SENSOR_QOS._replace(depth=100)


class BagError(InputError, ValueError):
    """A bag that cannot be read or written as asked: ``BagError(path, cause)``.

    An InputError, so a stage prints it as one line naming the file and the cause.
    """


class MessageLayoutError(ValueError):
    """A message whose layout this module cannot decode (the reader adds the file)."""


# ---- stamps and small pieces -------------------------------------------------------


def time_msg(stamp_ns: int):
    sec, nanosec = divmod(int(stamp_ns), 1_000_000_000)
    return TYPES["builtin_interfaces/msg/Time"](sec=sec, nanosec=nanosec)


def header_msg(stamp_ns: int, frame_id: str):
    return TYPES["std_msgs/msg/Header"](stamp=time_msg(stamp_ns), frame_id=frame_id)


def stamp_ns_of(header) -> int:
    return int(header.stamp.sec) * 1_000_000_000 + int(header.stamp.nanosec)


def _vector3(xyz):
    x, y, z = (float(v) for v in np.asarray(xyz, dtype=np.float64).reshape(3))
    return TYPES["geometry_msgs/msg/Vector3"](x=x, y=y, z=z)


def _quaternion(xyzw):
    x, y, z, w = (float(v) for v in np.asarray(xyzw, dtype=np.float64).reshape(4))
    return TYPES["geometry_msgs/msg/Quaternion"](x=x, y=y, z=z, w=w)


def _covariance(cov, size: int) -> np.ndarray:
    """Row-major covariance; None means unknown, which ROS writes as zeros."""
    if cov is None:
        return np.zeros(size * size, dtype=np.float64)
    return np.asarray(cov, dtype=np.float64).reshape(size * size).copy()


# ---- builders ----------------------------------------------------------------------


def pointcloud2_msg(stamp_ns, frame_id, xyz, intensity, time_offset_s):
    """x, y, z, intensity, time as packed float32 (20 bytes a point), one row."""
    xyz = np.asarray(xyz, dtype=np.float32).reshape(-1, 3)
    n = len(xyz)
    names = ("x", "y", "z", "intensity", POINT_TIME_FIELD)
    points = np.empty(n, dtype=np.dtype({"names": names, "formats": ["<f4"] * 5}))
    points["x"], points["y"], points["z"] = xyz.T
    points["intensity"] = _column(intensity, n, "intensity")
    points[POINT_TIME_FIELD] = _column(time_offset_s, n, "time_offset_s")
    fields = [
        TYPES["sensor_msgs/msg/PointField"](name=name, offset=4 * i, datatype=FLOAT32, count=1)
        for i, name in enumerate(names)
    ]
    return TYPES[POINTCLOUD2](
        header=header_msg(stamp_ns, frame_id),
        height=1,
        width=n,
        fields=fields,
        is_bigendian=False,
        point_step=points.itemsize,
        row_step=points.itemsize * n,
        data=points.view(np.uint8).reshape(-1),
        is_dense=bool(np.isfinite(xyz).all()),
    )


def _column(values, n: int, name: str) -> np.ndarray:
    values = np.asarray(values, dtype=np.float32).reshape(-1)
    if len(values) != n:
        raise ValueError(f"{name} has {len(values)} values for {n} points")
    return values


def image_msg(stamp_ns, frame_id, rgb):
    rgb = _rgb_array(rgb)
    height, width = rgb.shape[:2]
    return TYPES[IMAGE](
        header=header_msg(stamp_ns, frame_id),
        height=height,
        width=width,
        encoding="rgb8",
        is_bigendian=0,
        step=3 * width,
        data=rgb.reshape(-1).copy(),
    )


def compressed_image_msg(stamp_ns, frame_id, rgb, image_format: str = "png", jpeg_quality: int = 90):
    """PNG (lossless) or JPEG through OpenCV; format string as image_transport writes it."""
    bgr = cv2.cvtColor(_rgb_array(rgb), cv2.COLOR_RGB2BGR)
    if image_format == "png":
        ok, buf = cv2.imencode(".png", bgr, [cv2.IMWRITE_PNG_COMPRESSION, 3])
    elif image_format == "jpeg":
        ok, buf = cv2.imencode(".jpg", bgr, [cv2.IMWRITE_JPEG_QUALITY, int(jpeg_quality)])
    else:
        raise ValueError(f"image_format must be 'png' or 'jpeg', not {image_format!r}")
    if not ok:
        raise ValueError(f"OpenCV could not encode a {bgr.shape} image as {image_format}")
    return TYPES[COMPRESSED_IMAGE](
        header=header_msg(stamp_ns, frame_id),
        format=f"rgb8; {image_format} compressed bgr8",
        data=buf.reshape(-1),
    )


def _rgb_array(rgb) -> np.ndarray:
    rgb = np.ascontiguousarray(rgb)
    if rgb.dtype != np.uint8 or rgb.ndim != 3 or rgb.shape[2] != 3:
        raise ValueError(f"expected an (h, w, 3) uint8 image, got {rgb.dtype} {rgb.shape}")
    return rgb


def camera_info_msg(stamp_ns, frame_id, width, height, K, D, distortion_model="plumb_bob"):
    """Rectification identity and P = [K | 0], as for a monocular camera."""
    K = np.asarray(K, dtype=np.float64).reshape(3, 3)
    P = np.hstack([K, np.zeros((3, 1))])
    return TYPES[CAMERA_INFO](
        header=header_msg(stamp_ns, frame_id),
        height=int(height),
        width=int(width),
        distortion_model=distortion_model,
        d=np.asarray(D, dtype=np.float64).reshape(-1).copy(),
        k=K.reshape(-1).copy(),
        r=np.eye(3).reshape(-1),
        p=P.reshape(-1),
        binning_x=0,
        binning_y=0,
        roi=TYPES["sensor_msgs/msg/RegionOfInterest"](x_offset=0, y_offset=0, height=0, width=0, do_rectify=False),
    )


def imu_msg(
    stamp_ns,
    frame_id,
    linear_acceleration,
    angular_velocity,
    orientation_xyzw=None,
    orientation_covariance=None,
    angular_velocity_covariance=None,
    linear_acceleration_covariance=None,
):
    """Without an orientation, covariance[0] = -1 says so (sensor_msgs/Imu docs)."""
    orientation_cov = _covariance(orientation_covariance, 3)
    if orientation_xyzw is None:
        orientation_xyzw = (0.0, 0.0, 0.0, 1.0)
        orientation_cov[:] = 0.0
        orientation_cov[0] = -1.0
    return TYPES[IMU](
        header=header_msg(stamp_ns, frame_id),
        orientation=_quaternion(orientation_xyzw),
        orientation_covariance=orientation_cov,
        angular_velocity=_vector3(angular_velocity),
        angular_velocity_covariance=_covariance(angular_velocity_covariance, 3),
        linear_acceleration=_vector3(linear_acceleration),
        linear_acceleration_covariance=_covariance(linear_acceleration_covariance, 3),
    )


def odometry_msg(stamp_ns, frame_id, child_frame_id, position, quaternion_xyzw, linear_velocity, angular_velocity):
    """Pose in frame_id, twist in child_frame_id (nav_msgs/Odometry); covariances unknown."""
    g = "geometry_msgs/msg/"
    pose = TYPES[g + "Pose"](
        position=TYPES[g + "Point"](**_xyz_dict(position)), orientation=_quaternion(quaternion_xyzw)
    )
    twist = TYPES[g + "Twist"](linear=_vector3(linear_velocity), angular=_vector3(angular_velocity))
    return TYPES[ODOMETRY](
        header=header_msg(stamp_ns, frame_id),
        child_frame_id=child_frame_id,
        pose=TYPES[g + "PoseWithCovariance"](pose=pose, covariance=np.zeros(36)),
        twist=TYPES[g + "TwistWithCovariance"](twist=twist, covariance=np.zeros(36)),
    )


def _xyz_dict(xyz) -> dict:
    return dict(zip("xyz", (float(v) for v in np.asarray(xyz, dtype=np.float64).reshape(3))))


def tf_message(stamp_ns, transforms):
    """transforms: iterable of (parent, child, translation (3,), quaternion xyzw (4,))."""
    g = "geometry_msgs/msg/"
    stamped = [
        TYPES[g + "TransformStamped"](
            header=header_msg(stamp_ns, parent),
            child_frame_id=child,
            transform=TYPES[g + "Transform"](translation=_vector3(translation), rotation=_quaternion(quat)),
        )
        for parent, child, translation, quat in transforms
    ]
    return TYPES[TF_MESSAGE](transforms=stamped)


# ---- geometry ----------------------------------------------------------------------


def quaternion_to_matrix(quaternion_xyzw) -> np.ndarray:
    """Rotation matrix of a (normalised) quaternion; Hamilton convention, as ROS."""
    x, y, z, w = np.asarray(quaternion_xyzw, dtype=np.float64) / np.linalg.norm(quaternion_xyzw)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def transform_matrix(translation, quaternion_xyzw) -> np.ndarray:
    """4x4 homogeneous T_parent_child from a ROS translation and rotation."""
    matrix = np.eye(4)
    matrix[:3, :3] = quaternion_to_matrix(quaternion_xyzw)
    matrix[:3, 3] = np.asarray(translation, dtype=np.float64).reshape(3)
    return matrix


# ---- decoders (layouts real sensors write, not only ours) --------------------------

# Per-point time field names, as drivers call them: Velodyne "time" (float32 s after
# the stamp), Ouster "t" (uint32 ns after the stamp), Livox driver 2 "timestamp"
# (float64 absolute ns), Hesai/RoboSense "timestamp" (float64 absolute s), Livox
# converters "offset_time" (uint32 ns). The first one present in field order wins,
# as in KISS-ICP's reader.
TIME_FIELD_NAMES = ("time", "t", "timestamp", "timestamps", "offset_time")
_ABSOLUTE_TIME_FIELDS = {"timestamp", "timestamps"}
# A longer "scan" than this cannot be an offset from its stamp: try the next reading.
MAX_SCAN_SPAN_S = 10.0


def pointcloud2_arrays(msg):
    """(xyz float32 (n, 3), intensity float32 (n,) or None, time_offset_s float64 (n,) or None).

    Points with a non-finite coordinate (no return in an organised cloud) are dropped
    from all three arrays together.
    """
    points = _structured_points(msg)
    names = points.dtype.names
    if not {"x", "y", "z"} <= set(names):
        raise MessageLayoutError(f"PointCloud2 without x, y, z fields (fields: {', '.join(names)})")
    xyz = np.stack([_first(points, c) for c in "xyz"], axis=1).astype(np.float32)
    keep = np.isfinite(xyz).all(axis=1)
    if not keep.all():  # before reading times: drivers may write NaN times for no-returns
        points, xyz = points[keep], xyz[keep]
    intensity = _first(points, "intensity").astype(np.float32) if "intensity" in names else None
    time_field = next((name for name in names if name in TIME_FIELD_NAMES), None)
    offsets = None
    if time_field is not None:
        offsets = _time_offsets_s(_first(points, time_field), time_field, stamp_ns_of(msg.header))
    return xyz, intensity, offsets


def _first(points: np.ndarray, name: str) -> np.ndarray:
    """The field's values; the first element where a field has count > 1."""
    values = points[name]
    return values if values.ndim == 1 else values[:, 0]


def _point_dtype(fields, point_step: int, is_bigendian: bool) -> np.dtype:
    order = ">" if is_bigendian else "<"
    names, formats, offsets = [], [], []
    for field in fields:
        if not field.name or field.name in names:
            continue  # padding, or a duplicate name a numpy dtype cannot hold
        if field.datatype not in POINTFIELD_DTYPES:
            raise MessageLayoutError(f"PointField {field.name!r} has unknown datatype {field.datatype}")
        base = order + POINTFIELD_DTYPES[field.datatype]
        names.append(field.name)
        formats.append(base if field.count <= 1 else (base, (field.count,)))
        offsets.append(field.offset)
    try:
        return np.dtype({"names": names, "formats": formats, "offsets": offsets, "itemsize": point_step})
    except ValueError as err:
        raise MessageLayoutError(f"PointCloud2 fields do not fit point_step {point_step}: {err}") from None


def _structured_points(msg) -> np.ndarray:
    dtype = _point_dtype(msg.fields, msg.point_step, bool(msg.is_bigendian))
    data = np.asarray(msg.data, dtype=np.uint8).reshape(-1)
    height, width, row_step = int(msg.height), int(msg.width), int(msg.row_step)
    packed = width * msg.point_step
    if row_step < packed or len(data) < height * row_step:
        raise MessageLayoutError(f"PointCloud2 has {len(data)} bytes for {height} rows of {row_step} (width {width})")
    if row_step != packed:  # rows padded: drop the padding before viewing as points
        data = data[: height * row_step].reshape(height, row_step)[:, :packed]
    return np.frombuffer(np.ascontiguousarray(data), dtype=dtype, count=width * height)


def _time_offsets_s(values: np.ndarray, name: str, stamp_ns: int) -> np.ndarray:
    """Seconds after stamp_ns: integers read as ns, floats as s then ns; relative or absolute."""
    scales = (1e-9,) if values.dtype.kind in "iu" else (1.0, 1e-9)
    modes = (True, False) if name in _ABSOLUTE_TIME_FIELDS else (False, True)
    for scale in scales:
        for absolute in modes:
            offsets = _scaled_offsets(values, scale, absolute, stamp_ns)
            if np.all(np.abs(offsets) <= MAX_SCAN_SPAN_S):
                return offsets
    raise MessageLayoutError(
        f"per-point time {name!r} ({values.dtype}) is neither an offset from the header stamp "
        f"nor an absolute time within {MAX_SCAN_SPAN_S} s of it (in s or ns)"
    )


def _scaled_offsets(values, scale: float, absolute: bool, stamp_ns: int) -> np.ndarray:
    if not absolute:
        return values.astype(np.float64) * scale
    if values.dtype.kind in "iu":  # exact integer ns arithmetic
        return (values.astype(np.int64) - stamp_ns) * 1e-9
    if scale == 1.0:
        return values.astype(np.float64) - stamp_ns * 1e-9
    return (values.astype(np.float64) - float(stamp_ns)) * 1e-9


_IMAGE_CHANNELS = {"rgb8": 3, "bgr8": 3, "mono8": 1, "rgba8": 4, "bgra8": 4}


def image_rgb(msg) -> np.ndarray:
    """sensor_msgs/Image in rgb8, bgr8, mono8, rgba8 or bgra8 -> (h, w, 3) uint8 RGB."""
    encoding = msg.encoding.lower()
    if encoding not in _IMAGE_CHANNELS:
        raise MessageLayoutError(f"Image encoding {msg.encoding!r} unsupported (expected {', '.join(_IMAGE_CHANNELS)})")
    channels = _IMAGE_CHANNELS[encoding]
    height, width, step = int(msg.height), int(msg.width), int(msg.step)
    data = np.asarray(msg.data, dtype=np.uint8).reshape(-1)
    if step < width * channels or len(data) < height * step:
        raise MessageLayoutError(f"Image data has {len(data)} bytes for {height} rows of {step}")
    pixels = data[: height * step].reshape(height, step)[:, : width * channels].reshape(height, width, channels)
    if encoding == "mono8":
        return np.repeat(pixels, 3, axis=2)
    if encoding.startswith("bgr"):
        return np.ascontiguousarray(pixels[:, :, 2::-1])
    return np.ascontiguousarray(pixels[:, :, :3])


def compressed_image_rgb(msg) -> np.ndarray:
    """sensor_msgs/CompressedImage (png, jpeg, anything OpenCV decodes) -> (h, w, 3) uint8 RGB."""
    if "compresseddepth" in msg.format.lower():
        raise MessageLayoutError(f"CompressedImage format {msg.format!r} is a depth image")
    bgr = cv2.imdecode(np.asarray(msg.data, dtype=np.uint8), cv2.IMREAD_COLOR)
    if bgr is None:
        raise MessageLayoutError(f"CompressedImage ({msg.format!r}, {len(msg.data)} bytes) does not decode")
    return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
