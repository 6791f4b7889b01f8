"""``conf/eval`` as typed dataclasses: the schema composition checks (marstrav.schema).

Read by marstrav.evaluation (corruptions, bootstrap, baselines) and marstrav.reporting
(findings). Every value is set in conf/eval/default.yaml; these classes hold no defaults.
"""

from __future__ import annotations

from dataclasses import dataclass

from marstrav.config_types import check, fixed_tuples

OCCLUSION_FILLS = ("zero", "mean")  # black, or the image's own mean colour per channel


@dataclass
class Corruption:
    """Corruption levels of the test-time rows (``eval.corruptions``)."""

    occlusion_fraction: float  # share of each image's pixels masked (exact, see occlude_image)
    occlusion_fill: str
    occlusion_rect_area_range: tuple[float, float]  # one rectangle's share of the image
    occlusion_aspect_range: tuple[float, float]  # height / width, drawn log-uniform
    sparse_keep_fraction: float
    image_noise_sigma: float  # on pixels in [0, 1], then clipped
    point_noise_sigma_m: float  # on x, y, z of valid points

    def __post_init__(self) -> None:
        key = "eval.corruptions"
        fixed_tuples(self, key)
        check(
            0.0 <= self.occlusion_fraction <= 1.0,
            f"{key}.occlusion_fraction",
            f"must be in [0, 1], got {self.occlusion_fraction}",
        )
        check(
            self.occlusion_fill in OCCLUSION_FILLS,
            f"{key}.occlusion_fill",
            f"must be one of {OCCLUSION_FILLS}, got {self.occlusion_fill!r}",
        )
        low, high = self.occlusion_rect_area_range
        check(
            0.0 < low <= high <= 1.0,
            f"{key}.occlusion_rect_area_range",
            f"must satisfy 0 < low <= high <= 1, got {(low, high)}",
        )
        low, high = self.occlusion_aspect_range
        check(0.0 < low <= high, f"{key}.occlusion_aspect_range", f"must satisfy 0 < low <= high, got {(low, high)}")
        check(
            0.0 <= self.sparse_keep_fraction <= 1.0,
            f"{key}.sparse_keep_fraction",
            f"must be in [0, 1], got {self.sparse_keep_fraction}",
        )
        check(
            self.image_noise_sigma >= 0 and self.point_noise_sigma_m >= 0,
            f"{key}.image_noise_sigma",
            "noise sigmas must be >= 0",
        )


@dataclass
class BootstrapConfig:
    """``eval.bootstrap``. `resample_by` names the frame field whose values are the
    resampling units (the evaluator keys `ErrorSums` by it); the same route driven at
    several speeds shares one `base_route_id`, so those runs are resampled together.
    """

    n_boot: int
    alpha: float
    seed: int
    resample_by: str

    def __post_init__(self) -> None:
        check(self.n_boot >= 1, "eval.bootstrap.n_boot", f"must be >= 1, got {self.n_boot}")
        check(0.0 < self.alpha < 1.0, "eval.bootstrap.alpha", f"must be in (0, 1), got {self.alpha}")


@dataclass
class FindingsConfig:
    """``eval.findings``: ΔMAE thresholds on the [0, 1] TC scale (reporting.findings)."""

    negligible_delta_mae: float  # |ΔMAE| below this "barely matters" / "adds little"
    moderate_max_delta_mae: float  # a significant ΔMAE up to this hurts "moderately"


@dataclass
class GeometricBaselineConfig:
    plane_ridge_m2: float  # ridge on the plane's slope (baselines.GeometricCostmap)


@dataclass
class BaselinesConfig:
    geometric: GeometricBaselineConfig


@dataclass
class EvalConfig:
    """All of conf/eval."""

    corruptions: Corruption
    seed: int  # corruption draws
    torch_threads: int | None  # intra-op threads; None: torch's default
    bootstrap: BootstrapConfig
    findings: FindingsConfig
    baselines: BaselinesConfig
