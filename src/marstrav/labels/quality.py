"""How much the TC labels say about terrain: the figures of reports/label_quality.json.

Each function answers one question a user should ask of self-supervised labels
before trusting a model trained on them:

- Do labels repeat? Two drives of the same test route at different speeds label the
  same ground: `cross_drive_errors` compares their BGK maps on the cells both label,
  against a constant (the training mean) on the same cells. A label that repeats no
  better than a constant is noise to the network.
- Do labels measure steering? `path_curvature_per_m` along the driven path and its
  Spearman correlation with TC over all labelled cells (`spearman_r`).
- Do labels measure terrain? `dtm_feature_rasters` describes the true DTM under every
  cell (slope, roughness and step height at the rover's footprint scales),
  `wheel_features` the ground under the four wheels of a rover on that cell at the
  driven heading, and `oracle_errors` fits a regression from them on training routes
  and scores it on test routes against the constant: the best a model that sees the
  terrain perfectly could hope for, by this regression.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np

from marstrav.labels.bgk import TCMap
from marstrav.labels.speed_invariance import pearson_r
from marstrav.terrain.product import nearest_cell

# Footprint scales (m) of the DTM features: a wheel, half the track, the whole rover.
FEATURE_SCALES_M = (0.2, 0.4, 0.8)
# Windows (m) of the micro-roughness features: the rover's footprint and the BGK
# kernel's diameter, over which a label gathers what the four wheels felt.
MICRO_WINDOWS_M = (0.8, 2.0)
MICRO_SIGMA_M = 0.2  # relief below this scale counts as micro-relief


@dataclass(frozen=True)
class PairedValues:
    """Label values of two drives on the cells both label, pooled over pairs."""

    a: np.ndarray
    b: np.ndarray

    def __len__(self) -> int:
        return len(self.a)


def sample_map(tc_map: TCMap, x_m: np.ndarray, y_m: np.ndarray) -> np.ndarray:
    """Nearest-element values of a BGK map at points; NaN where unlabelled or outside."""
    fi, fj = tc_map.geometry.fractional_index(x_m, y_m)
    i, j = np.rint(fi).astype(np.int64), np.rint(fj).astype(np.int64)
    nx, ny = tc_map.geometry.shape
    inside = (i >= 0) & (i < nx) & (j >= 0) & (j < ny)
    out = np.full(np.shape(x_m), np.nan)
    ii, jj = i[inside], j[inside]
    out[inside] = np.where(tc_map.mask[ii, jj], tc_map.values[ii, jj], np.nan)
    return out


def cell_lattice(maps: list[TCMap], cell_size_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Centres ((k + 0.5) c) of the label cells inside the intersection of the maps' extents."""
    lo = np.max([[m.geometry.centres_x_m()[0], m.geometry.centres_y_m()[0]] for m in maps], axis=0)
    hi = np.min([[m.geometry.centres_x_m()[-1], m.geometry.centres_y_m()[-1]] for m in maps], axis=0)
    if np.any(hi < lo):
        return np.empty(0), np.empty(0)
    kx = np.arange(math.floor(lo[0] / cell_size_m), math.ceil(hi[0] / cell_size_m))
    ky = np.arange(math.floor(lo[1] / cell_size_m), math.ceil(hi[1] / cell_size_m))
    x, y = np.meshgrid((kx + 0.5) * cell_size_m, (ky + 0.5) * cell_size_m, indexing="ij")
    return x.ravel(), y.ravel()


def shared_cells(a: TCMap, b: TCMap, cell_size_m: float) -> PairedValues:
    """Both maps' values at the label-cell centres where both are labelled."""
    x, y = cell_lattice([a, b], cell_size_m)
    va, vb = sample_map(a, x, y), sample_map(b, x, y)
    both = np.isfinite(va) & np.isfinite(vb)
    return PairedValues(va[both], vb[both])


def pooled_pairs(drive_maps: list[list[TCMap]], cell_size_m: float) -> PairedValues:
    """Every pair of drives of every route (a route: its drives' maps), pooled."""
    parts = [shared_cells(a, b, cell_size_m) for maps in drive_maps for a, b in itertools.combinations(maps, 2)]
    if not parts:
        return PairedValues(np.empty(0), np.empty(0))
    return PairedValues(np.concatenate([p.a for p in parts]), np.concatenate([p.b for p in parts]))


def cross_drive_errors(pairs: PairedValues, constant: float) -> dict:
    """MAE between drives, the constant's MAE on the same values, and Pearson r."""
    if len(pairs) == 0:
        return {"cross_drive_mae": None, "constant_mae": None, "cross_drive_r": None, "n_cells": 0}
    both = np.concatenate([pairs.a, pairs.b])
    return {
        "cross_drive_mae": float(np.mean(np.abs(pairs.a - pairs.b))),
        "constant_mae": float(np.mean(np.abs(both - constant))),
        "cross_drive_r": _finite_or_none(pearson_r(pairs.a, pairs.b)),
        "n_cells": int(len(pairs)),
    }


def spearman_r(x, y) -> float:
    """Spearman rank correlation (average ranks for ties)."""
    from scipy.stats import rankdata

    return pearson_r(rankdata(x), rankdata(y))


def _finite_or_none(value: float) -> float | None:
    return None if not math.isfinite(value) else float(value)


# ---- steering ---------------------------------------------------------------------


def path_curvature_per_m(xy_m: np.ndarray, step_m: float = 0.1, window_m: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """Points every step_m along a path and |curvature| (1/m) there, averaged over window_m.

    Curvature is the change of heading per metre driven; a circle of radius R gives 1/R.
    Returns ((m, 2) points, (m,) curvature); fewer than 3 points give zero curvature.
    """
    xy = np.asarray(xy_m, dtype=np.float64)
    seg = np.linalg.norm(np.diff(xy, axis=0), axis=1)
    keep = np.concatenate(([True], seg > 1e-9))
    xy, s = xy[keep], np.concatenate(([0.0], np.cumsum(seg[seg > 1e-9])))
    if len(xy) < 2 or s[-1] < 2 * step_m:
        return xy, np.zeros(len(xy))
    at = np.arange(0.0, s[-1], step_m)
    points = np.column_stack([np.interp(at, s, xy[:, 0]), np.interp(at, s, xy[:, 1])])
    d = np.diff(points, axis=0)
    heading = np.unwrap(np.arctan2(d[:, 1], d[:, 0]))
    turn = np.diff(heading) / step_m  # at interior points 1..m-2
    k = np.concatenate(([turn[0]], turn, [turn[-1]])) if len(turn) else np.zeros(len(points))
    n = max(1, int(round(window_m / step_m)))
    smooth = np.convolve(k, np.ones(n) / n, mode="same")
    return points, np.abs(smooth)


def curvature_at(cells_xy_m: np.ndarray, path_points: np.ndarray, path_curvature: np.ndarray) -> np.ndarray:
    """|curvature| of the nearest path point to each cell centre."""
    from scipy.spatial import cKDTree

    _, nearest = cKDTree(path_points).query(np.asarray(cells_xy_m, dtype=np.float64))
    return path_curvature[nearest]


# ---- terrain ----------------------------------------------------------------------


def dtm_feature_rasters(
    elevation_m: np.ndarray,
    resolution_m: float,
    scales_m: tuple[float, ...] = FEATURE_SCALES_M,
    micro_windows_m: tuple[float, ...] = MICRO_WINDOWS_M,
) -> tuple[np.ndarray, list[str]]:
    """(rows, cols, k) features of the true DTM and their names.

    Per scale s (a window of side s): slope (deg) of the surface smoothed at s,
    roughness (std of the residual to the surface smoothed at 2 s) and step height
    (max - min) in the window. Per window w: micro-roughness, the RMS over w of the
    relief below MICRO_SIGMA_M (residual to a Gaussian of that sigma): the wheels sit
    up to 0.43 m from the cell they label, so the cell's own window misses them.
    """
    from scipy import ndimage

    z = np.nan_to_num(np.asarray(elevation_m, dtype=np.float64), nan=float(np.nanmean(elevation_m)))
    layers, names = [], []
    for s in scales_m:
        n = max(3, int(round(s / resolution_m)) | 1)
        smooth = ndimage.uniform_filter(z, n)
        gy, gx = np.gradient(smooth, resolution_m)
        layers.append(np.degrees(np.arctan(np.hypot(gx, gy))))
        residual = z - ndimage.uniform_filter(z, 2 * n + 1)
        layers.append(
            np.sqrt(np.maximum(ndimage.uniform_filter(residual**2, n) - ndimage.uniform_filter(residual, n) ** 2, 0))
        )
        layers.append(ndimage.maximum_filter(z, n) - ndimage.minimum_filter(z, n))
        names += [f"slope_deg_{s}m", f"roughness_m_{s}m", f"step_m_{s}m"]
    micro = z - ndimage.gaussian_filter(z, MICRO_SIGMA_M / resolution_m)
    for w in micro_windows_m:
        layers.append(
            np.sqrt(np.maximum(ndimage.uniform_filter(micro**2, max(3, int(round(w / resolution_m)) | 1)), 0))
        )
        names.append(f"micro_roughness_m_{w}m")
    return np.stack(layers, axis=-1).astype(np.float32), names


def heading_along_path(cells_xy_m: np.ndarray, path_xy_m: np.ndarray) -> np.ndarray:
    """Heading (rad) of the driven path at the path point nearest each cell centre."""
    from scipy.spatial import cKDTree

    path = np.asarray(path_xy_m, dtype=np.float64)
    tangent = np.gradient(path, axis=0) if len(path) > 1 else np.array([[1.0, 0.0]])
    _, nearest = cKDTree(path).query(np.asarray(cells_xy_m, dtype=np.float64))
    return np.arctan2(tangent[nearest, 1], tangent[nearest, 0])


def wheel_contacts_m(xy_m: np.ndarray, yaw_rad: np.ndarray, wheelbase_m: float, track_m: float) -> np.ndarray:
    """(4, n, 2) wheel positions, front-left, front-right, rear-left, rear-right, of a rover
    whose base_link (the wheel centres' midpoint) is at xy_m with heading yaw_rad."""
    xy, yaw = np.asarray(xy_m, dtype=np.float64), np.asarray(yaw_rad, dtype=np.float64)
    c, s = np.cos(yaw), np.sin(yaw)
    out = []
    for fx, ly in ((0.5, 0.5), (0.5, -0.5), (-0.5, 0.5), (-0.5, -0.5)):
        dx, dy = fx * wheelbase_m, ly * track_m
        out.append(np.column_stack([xy[:, 0] + c * dx - s * dy, xy[:, 1] + s * dx + c * dy]))
    return np.stack(out)


def attitude_from_wheels(z_m: np.ndarray, wheelbase_m: float, track_m: float) -> np.ndarray:
    """(n, 3) from the terrain heights (4, n) under the wheels (wheel_contacts_m order):
    pitch and roll slopes (rise per metre forward and to the left) of the rover, and
    twist (m): how far the four contacts lie off one plane, which the chassis must flex
    or a wheel lift to follow."""
    fl, fr, rl, rr = np.asarray(z_m, dtype=np.float64)
    pitch = ((fl + fr) - (rl + rr)) / (2.0 * wheelbase_m)
    roll = ((fl + rl) - (fr + rr)) / (2.0 * track_m)
    return np.column_stack([pitch, roll, np.abs(fl - fr - rl + rr)])


def wheel_features(
    rasters: np.ndarray,
    elevation_m: np.ndarray,
    to_rowcol,
    cells_xy_m: np.ndarray,
    yaw_rad: np.ndarray,
    wheelbase_m: float,
    track_m: float,
) -> np.ndarray:
    """(n, 2k + 3) features under the four wheels of a rover at each cell heading yaw_rad:
    each raster's max and mean over the wheels, then attitude_from_wheels. The IMU
    feels what the wheels roll over, up to half a wheelbase and half a track away from
    the cell its sample labels, and which ground that is depends on the heading."""
    wheels = wheel_contacts_m(cells_xy_m, yaw_rad, wheelbase_m, track_m)
    at = [features_at(rasters, to_rowcol(w[:, 0], w[:, 1])) for w in wheels]
    # A view, not a float64 copy of the whole DTM per wheel: features_at returns float64.
    elevation = np.asarray(elevation_m)[..., None]
    z = [features_at(elevation, to_rowcol(w[:, 0], w[:, 1]))[:, 0] for w in wheels]
    under = np.stack(at)
    return np.column_stack(
        [under.max(axis=0), under.mean(axis=0), attitude_from_wheels(np.stack(z), wheelbase_m, track_m)]
    )


# Base positions (m) along the driven heading, behind (> 0) and ahead (< 0) of the cell,
# where wheel_features are also taken: a rigid rover rings on after a bump, so a cell's
# IMU samples carry what the wheels crossed up to ~0.6 m before. On the default run
# (commit 5d20be7's bags) they took the oracle from 0.862 to 0.849 x the constant on raw
# cells and 0.758 to 0.739 on BGK labels (ground-truth poses: 0.840 -> 0.812); 0.8 and
# 1.0 m further back added nothing.
PATH_OFFSETS_M = (-0.2, 0.2, 0.4, 0.6)


def along_heading_m(xy_m: np.ndarray, yaw_rad: np.ndarray, behind_m: float) -> np.ndarray:
    """Points `behind_m` behind each (x, y) along its heading (ahead when negative)."""
    yaw = np.asarray(yaw_rad, dtype=np.float64)
    return np.asarray(xy_m, dtype=np.float64) - behind_m * np.column_stack([np.cos(yaw), np.sin(yaw)])


def cell_features(
    rasters: np.ndarray,
    elevation_m: np.ndarray,
    to_rowcol,
    xy_m: np.ndarray,
    yaw_rad: np.ndarray,
    wheelbase_m: float,
    track_m: float,
) -> np.ndarray:
    """(n, k + 5 (2k + 3)) the oracle's features of cells crossed at heading yaw_rad: the
    DTM features at the cell, then `wheel_features` with the rover on the cell and at
    PATH_OFFSETS_M along the heading."""
    at_cell = features_at(rasters, to_rowcol(xy_m[:, 0], xy_m[:, 1]))
    under_wheels = [
        wheel_features(
            rasters, elevation_m, to_rowcol, along_heading_m(xy_m, yaw_rad, behind_m), yaw_rad, wheelbase_m, track_m
        )
        for behind_m in (0.0, *PATH_OFFSETS_M)
    ]
    return np.column_stack([at_cell, *under_wheels])


def features_at(rasters: np.ndarray, rowcol: tuple[np.ndarray, np.ndarray]) -> np.ndarray:
    """Raster features at fractional (row, col) (`TerrainProduct.xy_to_rowcol`) of the
    cell holding each point (`nearest_cell`); NaN off the raster."""
    r, c = nearest_cell(*rowcol)
    rows, cols = rasters.shape[:2]
    inside = (r >= 0) & (r < rows) & (c >= 0) & (c < cols)
    out = np.full((len(r), rasters.shape[2]), np.nan, dtype=np.float64)
    out[inside] = rasters[r[inside], c[inside]]
    return out


def oracle_model(seed: int = 0):
    """The oracle's regression, unfitted: gradient boosting on absolute error, small trees."""
    from sklearn.ensemble import HistGradientBoostingRegressor

    return HistGradientBoostingRegressor(
        loss="absolute_error",
        max_iter=200,
        learning_rate=0.05,
        max_leaf_nodes=15,
        min_samples_leaf=40,
        random_state=seed,
    )


def oracle_errors(
    train_x: np.ndarray, train_tc: np.ndarray, test_x: np.ndarray, test_tc: np.ndarray, seed: int = 0
) -> dict:
    """A gradient-boosted regression from DTM features, fitted on training cells and
    scored on test cells (MAE), beside the training mean's MAE on the same test cells."""
    ok_train, ok_test = np.isfinite(train_x).all(1), np.isfinite(test_x).all(1)
    if ok_train.sum() < 20 or ok_test.sum() == 0:
        return {
            "oracle_mae": None,
            "oracle_constant_mae": None,
            "n_train_cells": int(ok_train.sum()),
            "n_test_cells": int(ok_test.sum()),
        }
    model = oracle_model(seed).fit(train_x[ok_train], train_tc[ok_train])
    predicted = np.clip(model.predict(test_x[ok_test]), 0.0, 1.0)
    truth = test_tc[ok_test]
    constant = float(np.mean(train_tc[ok_train]))
    return {
        "oracle_mae": float(np.mean(np.abs(predicted - truth))),
        "oracle_constant_mae": float(np.mean(np.abs(truth - constant))),
        "n_train_cells": int(ok_train.sum()),
        "n_test_cells": int(ok_test.sum()),
    }
