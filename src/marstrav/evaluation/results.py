"""The evaluate stage's results: one `RowResult` per row of the ablation table, gathered
in `AblationResults` (reports/metrics/ablation.json, `to_json`/`from_json`).
Deltas are row minus our full model: positive means the row's error is larger.

Two cell sets: the paper's metric over all labelled cells (`rows`), and the same over
the labelled cells that hold at least one LiDAR point of the clean frame
(`observed_rows`, "observed cells"; the same cells for every row, so still paired).
ablation.json holds no run-specific facts (durations, run ids), so the same config and
seed give the same bytes; the report stage adds the stage durations from each stage's files.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field
from pathlib import Path

from marstrav.evaluation.metrics import BootstrapConfig, ErrorSums, bootstrap_interval, paired_bootstrap_delta
from marstrav.io.files import write_json

FORMAT_VERSION = 2  # 2: observed-cell rows added, stage durations moved to evaluate.json
REFERENCE_ROW = "full"
# Row keys and the labels of the paper's table, in its order; then our baselines.
PAPER_ROWS = {
    "full": "Full model (baseline)",
    "no_color": "No-Color-PointCloud (train)",
    "no_image_encoder": "No-Image-Encoder (train)",
    "occluded_image": "Occlude Image (test)",
    "sparse_pointcloud": "Sparse Point Cloud (test)",
    "noisy_inputs": "Add Gaussian Noise (test)",
}
BASELINE_ROWS = {
    "constant": "Constant predictor (ours)",
    "geometric": "Geometric costmap (ours)",
}
ROW_LABELS = {**PAPER_ROWS, **BASELINE_ROWS}


@dataclass(frozen=True)
class RowResult:
    """One row: pooled MAE/MSE with bootstrap intervals, and paired deltas to the full model."""

    mae: float
    mae_ci: tuple[float, float]
    mse: float
    mse_ci: tuple[float, float]
    delta_mae: float
    delta_mae_ci: tuple[float, float]
    delta_mse: float
    delta_mse_ci: tuple[float, float]
    n_cells: int
    n_routes: int  # bootstrap units (BootstrapConfig.resample_by)

    @classmethod
    def from_error_sums(cls, row: ErrorSums, reference: ErrorSums, config: BootstrapConfig) -> RowResult:
        """From per-route sums of this row and of the full model (same routes and cells)."""
        own, delta = bootstrap_interval(row, config), paired_bootstrap_delta(row, reference, config)
        pooled = row.pooled()
        return cls(
            own.mae.value,
            (own.mae.low, own.mae.high),
            own.mse.value,
            (own.mse.low, own.mse.high),
            delta.mae.value,
            (delta.mae.low, delta.mae.high),
            delta.mse.value,
            (delta.mse.low, delta.mse.high),
            pooled.n_cells,
            int((row.n_cells > 0).sum()),
        )

    def to_dict(self) -> dict:
        return {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(self).items()}

    @classmethod
    def from_dict(cls, data: Mapping) -> RowResult:
        return cls(**{k: tuple(float(x) for x in v) if k.endswith("_ci") else v for k, v in data.items()})


@dataclass(frozen=True)
class AblationResults:
    """Everything the report needs; rows keyed as ROW_LABELS (missing rows: not run)."""

    rows: dict[str, RowResult]
    image_encoder_pretrained: bool
    bootstrap: BootstrapConfig
    corruption: dict = field(default_factory=dict)  # the eval.corruptions settings used
    terrain_units_appearance_only: bool = True  # the default terrain: one rigid contact for every unit
    stage_durations_s: dict[str, float] = field(default_factory=dict)  # not stored in ablation.json
    notes: tuple[str, ...] = ()
    observed_rows: dict[str, RowResult] = field(default_factory=dict)  # on observed cells only
    image_encoder: dict = field(default_factory=dict)  # FrozenImageEncoder.describe() of the full model

    def to_dict(self) -> dict:
        """ablation.json: everything but `stage_durations_s` (run-specific)."""
        return {
            "format_version": FORMAT_VERSION,
            "rows": {k: r.to_dict() for k, r in self.rows.items()},
            "rows_observed_cells": {k: r.to_dict() for k, r in self.observed_rows.items()},
            "image_encoder_pretrained": self.image_encoder_pretrained,
            "bootstrap": asdict(self.bootstrap),
            "corruption": dict(self.corruption),
            "terrain_units_appearance_only": self.terrain_units_appearance_only,
            "notes": list(self.notes),
            "image_encoder": dict(self.image_encoder),
        }

    @classmethod
    def from_dict(cls, data: Mapping, stage_durations_s: Mapping[str, float] | None = None) -> AblationResults:
        if data.get("format_version") != FORMAT_VERSION:
            raise ValueError(
                f"ablation results: format_version {data.get('format_version')}, "
                f"expected {FORMAT_VERSION} (rerun the evaluate stage)"
            )
        unknown = (set(data["rows"]) | set(data["rows_observed_cells"])) - set(ROW_LABELS)
        if unknown:
            raise ValueError(f"ablation results: unknown rows {sorted(unknown)}")
        return cls(
            {k: RowResult.from_dict(r) for k, r in data["rows"].items()},
            bool(data["image_encoder_pretrained"]),
            BootstrapConfig(**data["bootstrap"]),
            dict(data["corruption"]),
            bool(data["terrain_units_appearance_only"]),
            dict(stage_durations_s or {}),
            tuple(data["notes"]),
            {k: RowResult.from_dict(r) for k, r in data["rows_observed_cells"].items()},
            dict(data.get("image_encoder") or {}),
        )

    def to_json(self, path: str | Path) -> Path:
        return write_json(path, self.to_dict())

    @classmethod
    def from_json(cls, path: str | Path) -> AblationResults:
        """ablation.json; the stage durations are the report stage's (`reporting.report.stage_durations`)."""
        return cls.from_dict(json.loads(Path(path).read_text()))
