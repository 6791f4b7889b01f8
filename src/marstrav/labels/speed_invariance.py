"""Speed invariance of the TC labels: the paper's reason for the spatial domain.

Paper, Data Production: "all inertial computations are performed in the spatial domain
rather than in the time domain, which reduces sensitivity to variable rover speed".
Given one route driven at several speeds (bags with the labels' poses), this computes
the per-cell TC of each drive twice, with the paper's spatial formula and with the
time-domain variant (jerk da/dt, angular term the time mean of |w|; `tc.TCConfig`
domain "time"), and reports for every pair of speeds the Pearson correlation of TC over
the cells both drives labelled. The label_quality stage writes it to reports/label_quality.json.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from marstrav.io.bags import PoseSeries, Topics
from marstrav.labels.from_bag import BagLabels, ImuOnTrajectory, imu_on_trajectory, label_samples
from marstrav.labels.tc import DOMAINS, CellCosts, TCConfig

MIN_SHARED_CELLS = 3  # two points always correlate perfectly


@dataclass(frozen=True)
class Drive:
    """One drive of the route: its bag, its base poses (those the labels use), its speed."""

    speed_mps: float
    bag: str | Path
    poses: PoseSeries


def labels_by_domain(samples: ImuOnTrajectory, config: TCConfig, source=None) -> dict[str, BagLabels]:
    """Per-cell TC of the same placed samples in each domain ("spatial", "time")."""
    return {d: label_samples(samples, dataclasses.replace(config, domain=d), source) for d in DOMAINS}


def shared_cell_tc(a: CellCosts, b: CellCosts) -> tuple[np.ndarray, np.ndarray]:
    """tc_raw of the cells (same ix, iy) that both drives labelled, in matching order."""
    index_b = {cell: k for k, cell in enumerate(zip(b.ix.tolist(), b.iy.tolist()))}
    pairs = [(k, index_b[cell]) for k, cell in enumerate(zip(a.ix.tolist(), a.iy.tolist())) if cell in index_b]
    ka = np.array([p[0] for p in pairs], dtype=np.int64)
    kb = np.array([p[1] for p in pairs], dtype=np.int64)
    return a.tc_raw[ka], b.tc_raw[kb]


def pearson_r(x, y) -> float:
    """Pearson correlation; NaN for fewer than MIN_SHARED_CELLS values or a constant series."""
    x, y = np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64)
    if len(x) < MIN_SHARED_CELLS:
        return math.nan
    dx, dy = x - x.mean(), y - y.mean()
    denominator = math.sqrt(float(dx @ dx) * float(dy @ dy))
    return float(dx @ dy) / denominator if denominator > 0 else math.nan


def speed_pair_correlations(cells_by_speed: dict[float, CellCosts]) -> list[dict]:
    """For every pair of speeds: Pearson r of per-cell TC over the cells both labelled."""
    rows = []
    for (speed_a, a), (speed_b, b) in itertools.combinations(sorted(cells_by_speed.items()), 2):
        tc_a, tc_b = shared_cell_tc(a, b)
        rows.append(
            {
                "speeds_mps": [speed_a, speed_b],
                "pearson_r": _json_number(pearson_r(tc_a, tc_b)),
                "n_cells": int(len(tc_a)),
            }
        )
    return rows


def _json_number(value: float) -> float | None:
    return None if math.isnan(value) else value


def _domain_summary(pairs: list[dict]) -> dict:
    values = [p["pearson_r"] for p in pairs if p["pearson_r"] is not None]
    return {"pairs": pairs, "mean_pearson_r": float(np.mean(values)) if values else None}


def speed_invariance(drives: Sequence[Drive], topics: Topics, config: TCConfig, pose_bandwidth_s: float = 0.0) -> dict:
    """JSON-ready report: per domain, the per-cell TC correlation of every pair of speeds.

    drives: the same route at two or more distinct speeds, with their base poses;
    config: the labels' `TCConfig` (its ``domain`` is overridden);
    pose_bandwidth_s: the labels' pose smoothing (`marstrav.odometry.smoothing.positions_at`).
    """
    speeds = [float(d.speed_mps) for d in drives]
    if len(set(speeds)) < 2 or len(set(speeds)) != len(speeds):
        raise ValueError(f"speed invariance needs two or more drives at distinct speeds, got {speeds}")
    per_domain: dict[str, dict[float, CellCosts]] = {d: {} for d in DOMAINS}
    drive_rows = []
    for drive in drives:
        samples = imu_on_trajectory(drive.bag, topics, config, drive.poses, pose_bandwidth_s)
        labels = labels_by_domain(samples, config, drive.bag)
        for domain, domain_labels in labels.items():
            per_domain[domain][float(drive.speed_mps)] = domain_labels.cells
        drive_rows.append({"speed_mps": float(drive.speed_mps), "bag": str(drive.bag), **labels["spatial"].report})
    report = {domain: _domain_summary(speed_pair_correlations(cells)) for domain, cells in per_domain.items()}
    return {"cell_size_m": config.cell_size_m, "speeds_mps": sorted(speeds), "drives": drive_rows, **report}
