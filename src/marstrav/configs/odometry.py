"""``conf/odometry`` as typed, checked dataclasses (marstrav.odometry reads them).

Every value is set in conf/odometry/default.yaml; these classes hold no defaults.
"""

from __future__ import annotations

from dataclasses import dataclass

from marstrav.config_types import check

SOURCES = ("kiss_icp", "ground_truth")
INITIAL_GUESSES = ("last_pose", "constant_velocity", "gyro")


@dataclass
class MetricsConfig:
    """How an estimate is scored against ground truth (metrics.trajectory_metrics)."""

    segment_length_m: float  # KITTI-style relative error segments
    min_distance_m: float  # below this a trajectory counts as stationary

    def __post_init__(self) -> None:
        check(
            self.segment_length_m > 0, "odometry.metrics.segment_length_m", f"must be > 0, got {self.segment_length_m}"
        )
        check(self.min_distance_m > 0, "odometry.metrics.min_distance_m", f"must be > 0, got {self.min_distance_m}")


@dataclass
class OdometryConfig:
    """Which poses the labels use, and how KISS-ICP runs over a bag."""

    source: str
    max_range_m: float
    min_range_m: float
    voxel_size_m: float | None  # None: KISS-ICP's own default, max_range_m / 100 (README)
    initial_guess: str  # gyro | last_pose | constant_velocity (KISS-ICP's own); see kiss.py
    deskew: bool
    max_threads: int  # per bag (the stage runs bags in parallel); 0: KISS-ICP uses every core
    gravity_init_s: float
    min_frames: int
    base_frame: str
    lidar_frame: str
    imu_frame: str
    world_frame: str
    metrics: MetricsConfig

    def __post_init__(self) -> None:
        check(self.source in SOURCES, "odometry.source", f"must be one of {SOURCES}, got {self.source!r}")
        check(
            0 <= self.min_range_m < self.max_range_m,
            "odometry.min_range_m",
            f"needs 0 <= min_range_m < max_range_m, got {self.min_range_m}, {self.max_range_m}",
        )
        check(
            self.voxel_size_m is None or self.voxel_size_m > 0,
            "odometry.voxel_size_m",
            f"must be > 0 or null, got {self.voxel_size_m}",
        )
        check(
            self.initial_guess in INITIAL_GUESSES,
            "odometry.initial_guess",
            f"must be one of {INITIAL_GUESSES}, got {self.initial_guess!r}",
        )
        check(self.gravity_init_s > 0, "odometry.gravity_init_s", f"must be > 0, got {self.gravity_init_s}")
        check(
            self.min_frames >= 2, "odometry.min_frames", f"must be >= 2 (one scan has no motion), got {self.min_frames}"
        )
