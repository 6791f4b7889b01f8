"""``conf/labels`` as typed dataclasses: the schema composition checks (marstrav.schema).

Every value is set in conf/labels/default.yaml; these classes hold no defaults. The
checks here are the ones a type cannot express (ranges, choices).
"""

from __future__ import annotations

from dataclasses import dataclass

from marstrav.config_types import check, fixed_tuples

DOMAINS = ("spatial", "time")
SAMPLINGS = ("nearest", "bilinear")


@dataclass
class TCWeights:
    """w1 (acceleration RMS), w2 (theta_cum), w3 (jerk RMS) of the paper's TC."""

    w1: float
    w2: float
    w3: float

    def __iter__(self):
        return iter((self.w1, self.w2, self.w3))


@dataclass
class TCConfig:
    """How IMU samples become per-cell costs (the top level of conf/labels; see labels.tc)."""

    cell_size_m: float
    eps_m: float
    weights: TCWeights
    include_gravity: bool
    # Used only with include_gravity false, by gravity_in_imu_frame.
    gravity_world_mps2: tuple[float, float, float]
    diff_across_cells: bool
    domain: str
    min_samples: int
    # Physically possible readings, per axis (None: no limit).
    max_abs_accel_mps2: float | None
    max_abs_gyro_radps: float | None
    # IMU samples between two poses further apart than this get no position (None: no limit).
    max_pose_gap_s: float | None

    def __post_init__(self) -> None:
        fixed_tuples(self, "labels")
        check(self.cell_size_m > 0, "labels.cell_size_m", f"must be > 0, got {self.cell_size_m}")
        check(self.eps_m > 0, "labels.eps_m", f"must be > 0, got {self.eps_m}")
        check(self.domain in DOMAINS, "labels.domain", f"must be one of {DOMAINS}, got {self.domain!r}")
        check(
            self.min_samples >= 2,
            "labels.min_samples",
            f"must be >= 2 (one sample has no difference), got {self.min_samples}",
        )
        for name in ("max_abs_accel_mps2", "max_abs_gyro_radps", "max_pose_gap_s"):
            value = getattr(self, name)
            check(value is None or value > 0, f"labels.{name}", f"must be > 0 or null, got {value!r}")


@dataclass
class NormalizeConfig:
    percentiles: tuple[float, float]  # min-max between these percentiles of training-route cells

    def __post_init__(self) -> None:
        fixed_tuples(self, "labels.normalize")
        low, high = self.percentiles
        check(
            0.0 <= low < high <= 100.0,
            "labels.normalize.percentiles",
            f"must satisfy 0 <= lo < hi <= 100, got {list(self.percentiles)}",
        )


@dataclass
class BGKConfig:
    """conf/labels/default.yaml, section bgk (labels.bgk)."""

    radius_m: float
    resolution_m: float
    support_threshold: float

    def __post_init__(self) -> None:
        check(self.radius_m > 0, "labels.bgk.radius_m", f"must be > 0, got {self.radius_m}")
        check(self.resolution_m > 0, "labels.bgk.resolution_m", f"must be > 0, got {self.resolution_m}")
        check(
            self.support_threshold >= 0, "labels.bgk.support_threshold", f"must be >= 0, got {self.support_threshold}"
        )


@dataclass
class CropConfig:
    """How the fine TC map is sampled at BEV cell centres (labels.bev)."""

    sampling: str
    fill_value: float

    def __post_init__(self) -> None:
        check(self.sampling in SAMPLINGS, "labels.crop.sampling", f"must be one of {SAMPLINGS}, got {self.sampling!r}")


@dataclass
class PoseSmoothingConfig:
    bandwidth_s: float  # cubic smoothing spline's equivalent-kernel bandwidth; 0: linear

    def __post_init__(self) -> None:
        check(self.bandwidth_s >= 0, "labels.pose_smoothing.bandwidth_s", f"must be >= 0, got {self.bandwidth_s}")


@dataclass
class LabelsConfig(TCConfig):
    """All of conf/labels: the TC settings and the sections of the other label modules."""

    normalize: NormalizeConfig
    bgk: BGKConfig
    crop: CropConfig
    pose_smoothing: PoseSmoothingConfig
