"""``conf/dataset`` and ``train.augment`` as typed dataclasses: the schema composition checks.

Every value is set in conf/; these classes hold no defaults.
"""

from __future__ import annotations

from dataclasses import dataclass

from marstrav.config_types import check, fixed_tuples


@dataclass
class AccumulateConfig:
    """``dataset.accumulate``: past scans merged into each frame (data.accumulate)."""

    window_m: float  # 0: every frame is its own scan alone (no history, no voxels)
    scan_spacing_m: float
    voxel_m: float | None
    odometer_bandwidth_s: float  # smoothing of the path the window is measured on

    def __post_init__(self) -> None:
        key = "dataset.accumulate"
        check(
            self.odometer_bandwidth_s >= 0,
            f"{key}.odometer_bandwidth_s",
            f"must be >= 0, got {self.odometer_bandwidth_s}",
        )
        check(self.window_m >= 0, f"{key}.window_m", f"must be >= 0, got {self.window_m}")
        check(self.scan_spacing_m > 0, f"{key}.scan_spacing_m", f"must be > 0, got {self.scan_spacing_m}")
        check(self.voxel_m is None or self.voxel_m > 0, f"{key}.voxel_m", f"must be null or > 0, got {self.voxel_m}")

    @property
    def enabled(self) -> bool:
        return self.window_m > 0


@dataclass
class DatasetConfig:
    """``conf/dataset``: how bags and labels become frames (data.build)."""

    out_dir: str
    metrics_path: str
    lidar_stride: int
    image_hw: tuple[int, int] | None
    crop_to_grid: bool
    max_points_per_frame: int | None
    deskew: bool
    max_camera_dt_s: float
    min_camera_depth_m: float
    frames_per_shard: int
    accumulate: AccumulateConfig

    def __post_init__(self) -> None:
        fixed_tuples(self, "dataset")
        check(self.lidar_stride >= 1, "dataset.lidar_stride", f"must be >= 1, got {self.lidar_stride}")
        check(self.frames_per_shard >= 1, "dataset.frames_per_shard", f"must be >= 1, got {self.frames_per_shard}")
        check(self.max_camera_dt_s >= 0, "dataset.max_camera_dt_s", f"must be >= 0, got {self.max_camera_dt_s}")
        check(
            self.max_points_per_frame is None or self.max_points_per_frame >= 1,
            "dataset.max_points_per_frame",
            f"must be null or >= 1, got {self.max_points_per_frame}",
        )
        check(
            self.image_hw is None or min(self.image_hw) >= 1,
            "dataset.image_hw",
            f"must be null or [H, W] >= 1, got {self.image_hw}",
        )


@dataclass
class AugmentConfig:
    """``train.augment``: train-split augmentation (data.augment)."""

    rotation_max_deg: float  # yaw drawn uniformly in [-max, max]
    translation_max_m: float  # x and y shifts drawn uniformly in [-max, max]
    point_noise_std_m: float  # Gaussian noise on every point's x, y, z
    image_noise_std: float  # Gaussian noise on pixels in [0, 1], then clipped
    image_noise_prob: float  # share of frames whose image gets noise

    def __post_init__(self) -> None:
        check(
            0.0 <= self.image_noise_prob <= 1.0,
            "train.augment.image_noise_prob",
            f"must be in [0, 1], got {self.image_noise_prob}",
        )
