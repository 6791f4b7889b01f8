"""The realised cost of a drive, measured from its own bag as the labels are.

The drive's bag goes through the label pipeline unchanged: the odometry the labels use
(`marstrav.odometry.kiss.trajectory_for_labels`, ``odometry.source``), the IMU placed on
those poses smoothed at ``labels.pose_smoothing.bandwidth_s``, the paper's TC per
0.2 m cell (`marstrav.labels.from_bag.label_bag`), normalised by the stored normaliser
of the training routes (`tc_normalizer.json`). The realised TC is the mean over the
cells the drive labels: how rough the drive felt, per metre of ground crossed.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from marstrav.configs.labels import LabelsConfig
from marstrav.io.bags import Topics
from marstrav.labels.from_bag import label_bag
from marstrav.labels.normalize import TCNormalizer
from marstrav.odometry.config import OdometryConfig
from marstrav.odometry.kiss import trajectory_for_labels


@dataclass(frozen=True)
class RealisedCost:
    mean_tc: float | None  # None: the drive labels no cell
    n_cells: int


def mean_cell_tc(tc_normalised: np.ndarray) -> RealisedCost:
    """Mean of the finite per-cell costs; None on no cell."""
    tc = np.asarray(tc_normalised, dtype=np.float64)
    tc = tc[np.isfinite(tc)]
    return RealisedCost(float(tc.mean()) if len(tc) else None, int(len(tc)))


def realised_cost(
    bag: Path,
    topics: Topics,
    labels: LabelsConfig,
    odometry: OdometryConfig,
    normalizer: TCNormalizer,
    pose_bandwidth_s: float,
) -> RealisedCost:
    """The drive's mean normalised TC over the cells it labels (module doc)."""
    poses = trajectory_for_labels(bag, topics, odometry)
    cells = label_bag(bag, topics, labels, poses, pose_bandwidth_s).cells
    return mean_cell_tc(normalizer.apply(cells.tc_raw))
