"""ROS 2 bags, the seam between the simulator and everything after it.

The only place in the project that knows ROS message layouts. Write with
``BagWriter`` (numpy in), read with the functions below (numpy out); topic names
come from config (``conf/topics/default.yaml``, defaults in ``TOPICS``), so a real
rover's bags go through the same code. The pieces live in ``messages`` (layouts),
``bag_writer`` and ``bag_reader``; import them from here.
"""

from .bag_reader import (
    TOPICS,
    CameraFrame,
    CameraInfo,
    ImuSeries,
    PointCloud,
    PoseSeries,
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
from .bag_writer import TF_STATIC_TOPIC, TF_TOPIC, BagWriter
from .messages import POINT_TIME_FIELD, TIME_FIELD_NAMES, TYPESTORE, BagError, transform_matrix

__all__ = [
    "POINT_TIME_FIELD",
    "TF_STATIC_TOPIC",
    "TF_TOPIC",
    "TIME_FIELD_NAMES",
    "TOPICS",
    "TYPESTORE",
    "BagError",
    "BagWriter",
    "CameraFrame",
    "CameraInfo",
    "ImuSeries",
    "PointCloud",
    "PoseSeries",
    "Topics",
    "bag_topics",
    "chain_transform",
    "iter_images",
    "iter_pointclouds",
    "read_camera_info",
    "read_extrinsic",
    "read_imu",
    "read_odometry",
    "read_tf_static",
    "transform_matrix",
]
