"""Baselines the paper lacks, so a reader sees what learning adds.

- `ConstantPredictor`: every cell gets the training split's mean label (pooled over
  its labelled cells).
- `GeometricCostmap`: a costmap from the LiDAR points alone. Per BEV cell, from the
  points of the cell and its 8 neighbours (a 3 x 3 cell window): a least-squares plane
  z = a u + b v + c gives the slope |(a, b)| and the roughness (RMS residual, m); the
  step height is max z - min z in the window (m). The cost is
  w0 + w_slope slope + w_step step + w_rough roughness, fitted by least squares on the
  training split's labelled cells that hold points, then clipped to [0, 1]. Cells
  without points get the training mean.

Points are (N, C) numpy arrays with x, y, z [m] in base_link first; frames for `fit`
are anything with ``.points`` (all valid), ``.label`` and ``.mask``, such as
`marstrav.data.shards.Frame` or a `TrainingFrame`.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from scipy import ndimage

from marstrav.bev_grid import BevGrid

FEATURE_NAMES = ("slope", "step_height_m", "roughness_m")
WEIGHT_NAMES = ("intercept", *FEATURE_NAMES)  # the linear model's coefficients, in order


class TrainingFrame(NamedTuple):
    points: np.ndarray  # (N, C), x, y, z [m] first
    label: np.ndarray  # (H', W') TC in [0, 1]
    mask: np.ndarray  # (H', W') bool, labelled cells


class ConstantPredictor:
    """The training mean label, everywhere."""

    def __init__(self, grid: BevGrid, mean_tc: float | None = None) -> None:
        self.grid = grid
        self.mean_tc = mean_tc

    def fit(self, frames: Iterable) -> ConstantPredictor:
        total, count = 0.0, 0
        for frame in frames:
            mask = np.asarray(frame.mask, bool)
            total += float(np.asarray(frame.label, np.float64)[mask].sum())
            count += int(mask.sum())
        if count == 0:
            raise ValueError("ConstantPredictor.fit: the training frames have no labelled cells")
        self.mean_tc = total / count
        return self

    def predict(self, points: np.ndarray | None = None, point_valid: np.ndarray | None = None) -> np.ndarray:
        if self.mean_tc is None:
            raise RuntimeError("ConstantPredictor: call fit() first")
        return np.full(self.grid.shape, self.mean_tc, dtype=np.float32)

    def to_dict(self) -> dict:
        return {"mean_tc": self.mean_tc}

    @classmethod
    def from_dict(cls, grid: BevGrid, data: Mapping) -> ConstantPredictor:
        return cls(grid, data["mean_tc"])


@dataclass(frozen=True)
class GeometricFeatures:
    """Per-cell geometry (H', W'); NaN where the cell itself holds no point."""

    slope: np.ndarray  # rise over run of the fitted plane
    step_height_m: np.ndarray
    roughness_m: np.ndarray
    n_points: np.ndarray  # points in the cell itself

    def stacked(self) -> np.ndarray:
        """(H', W', 3) in FEATURE_NAMES order."""
        return np.stack([self.slope, self.step_height_m, self.roughness_m], axis=-1)


def _cell_sums(points_xyz: np.ndarray, grid: BevGrid) -> tuple[dict[str, np.ndarray], np.ndarray, np.ndarray]:
    """Per-cell moment sums in coordinates (u, v) relative to each cell's own centre."""
    x, y, z = points_xyz[:, 0], points_xyz[:, 1], points_xyz[:, 2]
    i, j = grid.cell_index(x, y)
    nx, ny = grid.shape
    inside = (i >= 0) & (i < nx) & (j >= 0) & (j < ny) & (z >= grid.z_min_m) & (z <= grid.z_max_m)
    i, j, z = i[inside], j[inside], z[inside]
    u = x[inside] - (grid.x_min_m + (i + 0.5) * grid.cell_size_m)
    v = y[inside] - (grid.y_min_m + (j + 0.5) * grid.cell_size_m)
    cell = i * ny + j
    terms = {
        "n": np.ones_like(z),
        "u": u,
        "v": v,
        "z": z,
        "uu": u * u,
        "uv": u * v,
        "vv": v * v,
        "uz": u * z,
        "vz": v * z,
        "zz": z * z,
    }
    sums = {name: np.bincount(cell, weights=t, minlength=nx * ny).reshape(nx, ny) for name, t in terms.items()}
    z_max = np.full(nx * ny, -np.inf)
    z_min = np.full(nx * ny, np.inf)
    np.maximum.at(z_max, cell, z)
    np.minimum.at(z_min, cell, z)
    return sums, z_min.reshape(nx, ny), z_max.reshape(nx, ny)


def _shifted(a: np.ndarray, di: int, dj: int) -> np.ndarray:
    """b[i, j] = a[i + di, j + dj], zero outside the grid."""
    b = np.zeros_like(a)
    nx, ny = a.shape
    b[max(-di, 0) : nx - max(di, 0), max(-dj, 0) : ny - max(dj, 0)] = a[
        max(di, 0) : nx - max(-di, 0), max(dj, 0) : ny - max(-dj, 0)
    ]
    return b


def _window_sums(sums: dict[str, np.ndarray], cell_size_m: float) -> dict[str, np.ndarray]:
    """Moment sums over each 3 x 3 window, in (u, v) relative to the window's centre cell."""
    window = {name: np.zeros_like(s) for name, s in sums.items()}
    for di in (-1, 0, 1):
        for dj in (-1, 0, 1):
            s = {name: _shifted(a, di, dj) for name, a in sums.items()}
            a, b = di * cell_size_m, dj * cell_size_m  # neighbour centre relative to the window centre
            window["n"] += s["n"]
            window["u"] += s["u"] + a * s["n"]
            window["v"] += s["v"] + b * s["n"]
            window["z"] += s["z"]
            window["uu"] += s["uu"] + 2 * a * s["u"] + a * a * s["n"]
            window["uv"] += s["uv"] + a * s["v"] + b * s["u"] + a * b * s["n"]
            window["vv"] += s["vv"] + 2 * b * s["v"] + b * b * s["n"]
            window["uz"] += s["uz"] + a * s["z"]
            window["vz"] += s["vz"] + b * s["z"]
            window["zz"] += s["zz"]
    return window


def geometric_features(points_xyz: np.ndarray, grid: BevGrid, plane_ridge_m2: float = 1e-3) -> GeometricFeatures:
    """Slope, step height and roughness per cell from the points of its 3 x 3 window.

    The plane fit minimises sum (z - a u - b v - c)^2 + plane_ridge_m2 (a^2 + b^2): the
    small ridge makes the slope 0 instead of undefined where the window's points are
    too few or collinear to fix a plane.
    """
    points_xyz = np.asarray(points_xyz, np.float64)[:, :3]
    sums, z_min, z_max = _cell_sums(points_xyz, grid)
    w = _window_sums(sums, grid.cell_size_m)
    normal = np.stack(
        [
            np.stack([w["uu"], w["uv"], w["u"]], -1),
            np.stack([w["uv"], w["vv"], w["v"]], -1),
            np.stack([w["u"], w["v"], w["n"]], -1),
        ],
        -2,
    )  # (H', W', 3, 3) = A^T A
    rhs = np.stack([w["uz"], w["vz"], w["z"]], -1)  # A^T z
    occupied = sums["n"] > 0
    ridged = normal[occupied] + plane_ridge_m2 * np.diag([1.0, 1.0, 0.0])
    theta = np.linalg.solve(ridged, rhs[occupied][..., None])[..., 0]
    # RSS = z^T z - 2 theta^T A^T z + theta^T A^T A theta (the unridged residual).
    quadratic = np.einsum("ki,kij,kj->k", theta, normal[occupied], theta)
    rss = w["zz"][occupied] - 2 * np.einsum("ki,ki->k", theta, rhs[occupied]) + quadratic
    slope = np.full(grid.shape, np.nan)
    roughness = np.full(grid.shape, np.nan)
    slope[occupied] = np.hypot(theta[:, 0], theta[:, 1])
    roughness[occupied] = np.sqrt(np.maximum(rss, 0.0) / w["n"][occupied])
    window_max = ndimage.maximum_filter(z_max, size=3, mode="constant", cval=-np.inf)
    window_min = ndimage.minimum_filter(z_min, size=3, mode="constant", cval=np.inf)
    step = np.where(occupied, window_max - window_min, np.nan)
    return GeometricFeatures(slope, step, roughness, np.rint(sums["n"]).astype(np.int64))


class GeometricCostmap:
    """Linear costmap of `geometric_features`, fitted on the training split."""

    def __init__(self, grid: BevGrid, plane_ridge_m2: float = 1e-3) -> None:
        self.grid = grid
        self.plane_ridge_m2 = plane_ridge_m2
        self.weights: np.ndarray | None = None  # (4,) in WEIGHT_NAMES order
        self.mean_tc: float | None = None

    def fit(self, frames: Iterable) -> GeometricCostmap:
        """Least squares over the labelled cells with points (normal equations, one pass)."""
        gram, moment = np.zeros((4, 4)), np.zeros(4)
        label_sum, label_count = 0.0, 0
        for frame in frames:
            features = geometric_features(frame.points, self.grid, self.plane_ridge_m2)
            mask, label = np.asarray(frame.mask, bool), np.asarray(frame.label, np.float64)
            used = mask & (features.n_points > 0)
            design = np.column_stack([np.ones(used.sum()), features.stacked()[used]])
            gram += design.T @ design
            moment += design.T @ label[used]
            label_sum, label_count = label_sum + float(label[mask].sum()), label_count + int(mask.sum())
        if gram[0, 0] < len(WEIGHT_NAMES):
            raise ValueError(f"GeometricCostmap.fit: only {int(gram[0, 0])} labelled cells hold points")
        self.weights = np.linalg.lstsq(gram, moment, rcond=None)[0]
        self.mean_tc = label_sum / label_count
        return self

    def predict(self, points: np.ndarray, point_valid: np.ndarray | None = None) -> np.ndarray:
        """(H', W') float32 costmap of one frame's points (N, C); `point_valid` (N,) bool."""
        if self.weights is None:
            raise RuntimeError("GeometricCostmap: call fit() first")
        points = np.asarray(points)
        if point_valid is not None:
            points = points[np.asarray(point_valid, bool)]
        features = geometric_features(points, self.grid, self.plane_ridge_m2)
        cost = np.clip(self.weights[0] + features.stacked() @ self.weights[1:], 0.0, 1.0)
        return np.where(features.n_points > 0, cost, self.mean_tc).astype(np.float32)

    def to_dict(self) -> dict:
        return {
            "plane_ridge_m2": self.plane_ridge_m2,
            "mean_tc": self.mean_tc,
            "weights": None if self.weights is None else dict(zip(WEIGHT_NAMES, self.weights.tolist())),
        }

    @classmethod
    def from_dict(cls, grid: BevGrid, data: Mapping) -> GeometricCostmap:
        model = cls(grid, float(data["plane_ridge_m2"]))
        model.mean_tc = data["mean_tc"]
        if data["weights"] is not None:
            model.weights = np.array([data["weights"][name] for name in WEIGHT_NAMES], np.float64)
        return model


def predict_batch(
    baseline: ConstantPredictor | GeometricCostmap, points: np.ndarray, point_valid: np.ndarray
) -> np.ndarray:
    """(B, H', W') costmaps of padded batches: points (B, N, C), point_valid (B, N)."""
    points, point_valid = np.asarray(points), np.asarray(point_valid, bool)
    return np.stack([baseline.predict(p, v) for p, v in zip(points, point_valid)])
