"""Rover odometry from bags: KISS-ICP poses in a gravity-aligned frame, and their error.

kiss       KISS-ICP over a bag's scans -> base_link poses (or the bag's ground truth)
gravity    the initial roll and pitch from the IMU
trajectory SE(3) interpolation, TUM files, nav_msgs/Odometry bags
metrics    ATE, KITTI-style relative error, drift
plot       top-view PNG of estimate vs ground truth
synthetic  an analytic LiDAR world with known ground truth (tests, benchmarks)
"""

from .config import MetricsConfig, OdometryConfig
from .kiss import ground_truth_trajectory, kiss_icp_trajectory, trajectory_for_labels
from .metrics import TrajectoryMetrics, trajectory_metrics
from .plot import plot_trajectory_panels, plot_trajectory_xy
from .trajectory import covered_mask, interpolate_poses, read_tum, write_odometry_bag, write_tum

__all__ = [
    "MetricsConfig",
    "OdometryConfig",
    "TrajectoryMetrics",
    "covered_mask",
    "ground_truth_trajectory",
    "interpolate_poses",
    "kiss_icp_trajectory",
    "plot_trajectory_panels",
    "plot_trajectory_xy",
    "read_tum",
    "trajectory_for_labels",
    "trajectory_metrics",
    "write_odometry_bag",
    "write_tum",
]
