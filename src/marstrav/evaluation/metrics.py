"""Ablation metrics (paper, "Ablation Study"): pooled cell errors, route TC, bootstrap.

- MAE and MSE on the [0, 1] TC scale, pooled over the labelled BEV cells of all test
  frames: sum |e| / n_cells over every labelled cell, not a mean of per-frame means.
- The same per group (route, speed, terrain): `ErrorSums` keeps the sufficient
  statistics (sum |e|, sum e^2, n_cells) per key, so pooling any set of keys, and the
  bootstrap over routes, needs no second pass over the predictions.
- Observed cells: the labelled cells that hold at least one input point of the clean
  frame (`observed_masks`); the same metrics restricted to them (mask & observed).
- The paper's route-level view: accumulated TC along a route, predicted vs. measured.
- Percentile bootstrap intervals over test routes, and a paired bootstrap of a row's
  difference to the full model (the same route resamples for both rows).
"""

from __future__ import annotations

from collections.abc import Hashable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from marstrav.bev_grid import BevGrid
from marstrav.configs.evaluation import BootstrapConfig  # noqa: F401 - eval.bootstrap, re-exported
from marstrav.labels.bev import observed_cells


@dataclass(frozen=True)
class PooledError:
    mae: float
    mse: float
    n_cells: int


def pooled_error(predicted: np.ndarray, label: np.ndarray, mask: np.ndarray) -> PooledError:
    """MAE and MSE over the labelled cells of (F, H', W') arrays, pooled over all frames."""
    return error_sums(predicted, label, mask, [0] * len(mask)).pooled()  # all frames in one group


@dataclass(frozen=True)
class ErrorSums:
    """Sufficient statistics of the cell errors per key (K,), keys in sorted order."""

    keys: tuple
    sum_abs: np.ndarray  # (K,) float64, sum of |prediction - label| over labelled cells
    sum_sq: np.ndarray  # (K,) float64, sum of squared errors
    n_cells: np.ndarray  # (K,) int64, labelled cells

    def pooled(self) -> PooledError:
        """The pooled metric over all keys."""
        n = int(self.n_cells.sum())
        if n == 0:
            return PooledError(float("nan"), float("nan"), 0)
        return PooledError(float(self.sum_abs.sum() / n), float(self.sum_sq.sum() / n), n)

    def per_key(self) -> dict[Hashable, PooledError]:
        """The pooled metric of each key (a group such as a speed or a terrain)."""
        return {
            key: ErrorSums((key,), self.sum_abs[k : k + 1], self.sum_sq[k : k + 1], self.n_cells[k : k + 1]).pooled()
            for k, key in enumerate(self.keys)
        }

    def to_dict(self) -> dict:
        return {
            "keys": list(self.keys),
            "sum_abs": self.sum_abs.tolist(),
            "sum_sq": self.sum_sq.tolist(),
            "n_cells": self.n_cells.tolist(),
        }

    @classmethod
    def from_dict(cls, data: Mapping) -> ErrorSums:
        return cls(
            tuple(data["keys"]),
            np.asarray(data["sum_abs"], np.float64),
            np.asarray(data["sum_sq"], np.float64),
            np.asarray(data["n_cells"], np.int64),
        )


def frame_error_sums(predicted: np.ndarray, label: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """(F, 3) float64 per frame: sum |e|, sum e^2 and the cell count over the masked cells."""
    error = np.asarray(predicted, np.float64) - np.asarray(label, np.float64)
    mask = np.asarray(mask, bool)
    if error.shape != mask.shape:
        raise ValueError(f"frame_error_sums: shapes {error.shape} and {mask.shape} disagree")
    labelled = np.where(mask, error, 0.0).reshape(len(mask), -1)
    return np.stack([np.abs(labelled).sum(1), np.square(labelled).sum(1), mask.reshape(len(mask), -1).sum(1)], axis=1)


class ErrorAccumulator:
    """Streams batches of predictions into per-key `ErrorSums` (one key per frame)."""

    def __init__(self) -> None:
        self._sums: dict[Hashable, np.ndarray] = {}  # key -> [sum_abs, sum_sq, n_cells]

    def add(self, predicted: np.ndarray, label: np.ndarray, mask: np.ndarray, keys: Sequence[Hashable]) -> None:
        """predicted, label, mask (F, H', W'); keys (F,): each frame's route, speed or terrain."""
        if len(keys) != len(mask):
            raise ValueError(f"ErrorAccumulator.add: {len(mask)} frames but {len(keys)} keys")
        self.add_frame_sums(frame_error_sums(predicted, label, mask), keys)

    def add_frame_sums(self, frame_sums: np.ndarray, keys: Sequence[Hashable]) -> None:
        """`frame_error_sums` computed once, added under another grouping of the frames."""
        if len(keys) != len(frame_sums):
            raise ValueError(f"ErrorAccumulator: {len(frame_sums)} frames but {len(keys)} keys")
        for key, sums in zip(keys, frame_sums):
            self._sums[key] = self._sums.get(key, 0.0) + sums

    def sums(self) -> ErrorSums:
        keys = tuple(sorted(self._sums))
        table = np.array([self._sums[k] for k in keys], dtype=np.float64).reshape(len(keys), 3)
        return ErrorSums(keys, table[:, 0], table[:, 1], np.rint(table[:, 2]).astype(np.int64))


def observed_masks(points: np.ndarray, point_valid: np.ndarray, grid: BevGrid) -> np.ndarray:
    """(B, H', W') bool: cells holding at least one valid point of each padded frame.

    points (B, N, C) x, y, z first, point_valid (B, N); padding never counts. The
    binning is the network's pillars' (`labels.bev.observed_cells`).
    """
    points, point_valid = np.asarray(points), np.asarray(point_valid, bool)
    return np.stack([observed_cells(p[v], grid) for p, v in zip(points, point_valid)]).reshape(len(points), *grid.shape)


def error_sums(predicted: np.ndarray, label: np.ndarray, mask: np.ndarray, keys: Sequence[Hashable]) -> ErrorSums:
    """`ErrorSums` of whole (F, H', W') arrays, keyed per frame."""
    accumulator = ErrorAccumulator()
    accumulator.add(predicted, label, mask, keys)
    return accumulator.sums()


@dataclass(frozen=True)
class RouteTC:
    """Accumulated TC along one route: sums over the driven cells that some frame saw."""

    predicted: float
    measured: float
    n_cells_seen: int
    n_cells: int
    cell_predicted: np.ndarray  # (K,) mean prediction per driven cell, NaN where no frame saw it


def accumulated_route_tc(
    predicted: np.ndarray,
    poses_xy_yaw: np.ndarray,
    driven_cells_xy_m: np.ndarray,
    measured_tc: np.ndarray,
    grid: BevGrid,
) -> RouteTC:
    """Predicted vs. measured accumulated TC of a route (paper, "Ablation Study").

    predicted (F, H', W'): the route's frames; poses_xy_yaw (F, 3): base_link x, y [m]
    and yaw [rad] in the world; driven_cells_xy_m (K, 2): world centres of the driven
    cells in order; measured_tc (K,): their measured TC. A frame sees a cell when the
    cell centre, in that frame's base_link, falls in the BEV grid ahead of the rover
    (x > 0); the cell's prediction is the mean over the frames that saw it. Both sums
    run over the seen cells only, so predicted and measured cover the same cells.
    """
    predicted = np.asarray(predicted, np.float64)
    pose = np.asarray(poses_xy_yaw, np.float64).reshape(-1, 3)
    cells = np.asarray(driven_cells_xy_m, np.float64).reshape(-1, 2)
    measured_tc = np.asarray(measured_tc, np.float64)
    if len(pose) != len(predicted) or len(cells) != len(measured_tc):
        raise ValueError("accumulated_route_tc: predictions/poses or cells/measured TC differ in length")
    dx = cells[None, :, 0] - pose[:, 0, None]  # (F, K)
    dy = cells[None, :, 1] - pose[:, 1, None]
    cos, sin = np.cos(pose[:, 2, None]), np.sin(pose[:, 2, None])
    x_base, y_base = cos * dx + sin * dy, -sin * dx + cos * dy  # R(-yaw) (cell - position)
    i, j = grid.cell_index(x_base, y_base)
    nx, ny = grid.shape
    seen = (x_base > 0) & (i >= 0) & (i < nx) & (j >= 0) & (j < ny)
    frame = np.broadcast_to(np.arange(len(pose))[:, None], seen.shape)
    values = np.where(seen, predicted[frame, np.clip(i, 0, nx - 1), np.clip(j, 0, ny - 1)], 0.0)
    n_seen = seen.sum(axis=0)
    cell_predicted = np.where(n_seen > 0, values.sum(axis=0) / np.maximum(n_seen, 1), np.nan)
    was_seen = n_seen > 0
    return RouteTC(
        float(cell_predicted[was_seen].sum()),
        float(measured_tc[was_seen].sum()),
        int(was_seen.sum()),
        len(cells),
        cell_predicted,
    )


@dataclass(frozen=True)
class Estimate:
    """A point estimate with its (1 - alpha) percentile bootstrap interval."""

    value: float
    low: float
    high: float


@dataclass(frozen=True)
class BootstrapResult:
    mae: Estimate
    mse: Estimate


def resample_counts(n_units: int, n_boot: int, seed: int) -> np.ndarray:
    """(n_boot, n_units) int: how often each unit is drawn in each resample with replacement."""
    draws = np.random.default_rng(seed).integers(0, n_units, size=(n_boot, n_units))
    flat = (draws + n_units * np.arange(n_boot)[:, None]).ravel()
    return np.bincount(flat, minlength=n_boot * n_units).reshape(n_boot, n_units)


def _labelled_units(sums: ErrorSums) -> ErrorSums:
    # Units without labelled cells add nothing to a pooled metric; dropping them keeps
    # every resample's cell count > 0.
    keep = sums.n_cells > 0
    if not keep.any():
        raise ValueError("bootstrap: no labelled cells in any unit")
    return ErrorSums(
        tuple(k for k, kept in zip(sums.keys, keep) if kept), sums.sum_abs[keep], sums.sum_sq[keep], sums.n_cells[keep]
    )


def _resampled(sums: ErrorSums, counts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    n_cells = counts @ sums.n_cells
    return counts @ sums.sum_abs / n_cells, counts @ sums.sum_sq / n_cells


def _estimate(value: float, resampled: np.ndarray, alpha: float) -> Estimate:
    low, high = np.quantile(resampled, [alpha / 2, 1 - alpha / 2])
    return Estimate(float(value), float(low), float(high))


def bootstrap_interval(sums: ErrorSums, config: BootstrapConfig) -> BootstrapResult:
    """Pooled MAE/MSE and their percentile intervals over resampled units (routes)."""
    sums = _labelled_units(sums)
    mae_b, mse_b = _resampled(sums, resample_counts(len(sums.keys), config.n_boot, config.seed))
    point = sums.pooled()
    return BootstrapResult(_estimate(point.mae, mae_b, config.alpha), _estimate(point.mse, mse_b, config.alpha))


def paired_bootstrap_delta(row: ErrorSums, reference: ErrorSums, config: BootstrapConfig) -> BootstrapResult:
    """row - reference for MAE and MSE, each resample drawing the same units for both.

    Both rows must cover the same units with the same labelled cells (the same test
    frames and masks); identical rows give exactly [0, 0].
    """
    row, reference = _labelled_units(row), _labelled_units(reference)
    if row.keys != reference.keys or not np.array_equal(row.n_cells, reference.n_cells):
        raise ValueError("paired bootstrap: the two rows cover different units or labelled cells")
    counts = resample_counts(len(row.keys), config.n_boot, config.seed)
    (row_mae, row_mse), (ref_mae, ref_mse) = _resampled(row, counts), _resampled(reference, counts)
    row_point, ref_point = row.pooled(), reference.pooled()
    return BootstrapResult(
        _estimate(row_point.mae - ref_point.mae, row_mae - ref_mae, config.alpha),
        _estimate(row_point.mse - ref_point.mse, row_mse - ref_mse, config.alpha),
    )
