"""Odometry settings (conf/odometry/default.yaml) as typed, checked dataclasses."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, fields

SOURCES = ("kiss_icp", "ground_truth")
INITIAL_GUESSES = ("last_pose", "constant_velocity", "gyro")


@dataclass(frozen=True)
class MetricsConfig:
    """How an estimate is scored against ground truth (metrics.trajectory_metrics)."""

    segment_length_m: float = 10.0  # KITTI-style relative error segments
    min_distance_m: float = 0.1  # below this a trajectory counts as stationary

    def __post_init__(self) -> None:
        if not self.segment_length_m > 0:
            raise ValueError(
                f"odometry.metrics.segment_length_m must be > 0, got {self.segment_length_m}"
            )
        if not self.min_distance_m > 0:
            raise ValueError(f"odometry.metrics.min_distance_m must be > 0, got {self.min_distance_m}")


@dataclass(frozen=True)
class OdometryConfig:
    """Which poses the labels use, and how KISS-ICP runs over a bag."""

    source: str = "kiss_icp"
    max_range_m: float = 40.0
    min_range_m: float = 0.5
    voxel_size_m: float | None = 0.6  # None: KISS-ICP's own default, max_range_m / 100 (README)
    deskew: bool = False
    initial_guess: str = "gyro"  # gyro | last_pose | constant_velocity (KISS-ICP's own); see kiss.py
    max_threads: int = 1  # per bag (the stage runs bags in parallel); 0: KISS-ICP uses every core
    gravity_init_s: float = 0.5
    min_frames: int = 2
    base_frame: str = "base_link"
    lidar_frame: str = "lidar_link"
    imu_frame: str = "imu_link"
    world_frame: str = "odom"
    metrics: MetricsConfig = field(default_factory=MetricsConfig)

    def __post_init__(self) -> None:
        if self.source not in SOURCES:
            raise ValueError(f"odometry.source must be one of {SOURCES}, got {self.source!r}")
        if not 0 <= self.min_range_m < self.max_range_m:
            raise ValueError(
                f"odometry needs 0 <= min_range_m < max_range_m, got {self.min_range_m}, {self.max_range_m}"
            )
        if self.voxel_size_m is not None and not self.voxel_size_m > 0:
            raise ValueError(f"odometry.voxel_size_m must be > 0 or null, got {self.voxel_size_m}")
        if self.initial_guess not in INITIAL_GUESSES:
            raise ValueError(
                f"odometry.initial_guess must be one of {INITIAL_GUESSES}, got {self.initial_guess!r}"
            )
        if not self.gravity_init_s > 0:
            raise ValueError(f"odometry.gravity_init_s must be > 0, got {self.gravity_init_s}")
        if self.min_frames < 2:
            raise ValueError(
                f"odometry.min_frames must be >= 2 (one scan has no motion), got {self.min_frames}"
            )

    @classmethod
    def from_mapping(cls, cfg: Mapping) -> OdometryConfig:
        """From the odometry config group; unknown keys are an error (typos)."""
        known = {f.name for f in fields(cls)}
        unknown = set(cfg) - known
        if unknown:
            raise ValueError(f"unknown odometry config keys: {sorted(unknown)}")
        kwargs = {k: cfg[k] for k in known if k in cfg}
        if "metrics" in kwargs:
            kwargs["metrics"] = _metrics_from_mapping(kwargs["metrics"])
        return cls(**kwargs)


def _metrics_from_mapping(cfg: Mapping) -> MetricsConfig:
    known = {f.name for f in fields(MetricsConfig)}
    unknown = set(cfg) - known
    if unknown:
        raise ValueError(f"unknown odometry.metrics config keys: {sorted(unknown)}")
    return MetricsConfig(**{k: float(cfg[k]) for k in known if k in cfg})
