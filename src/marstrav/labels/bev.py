"""Ego-frame BEV label crops: the world TC map sampled at the rover's BEV grid.

BEV array contract (labels, dataset and network all use it):

- The grid lives in ``base_link`` (REP 103: x forward, y left), projected on the
  gravity-aligned ground plane: only the pose's x, y and yaw are used.
- ``label[i, j]`` is the cell centred at ``x = x_min_m + (i + 0.5) * cell_size_m``,
  ``y = y_min_m + (j + 0.5) * cell_size_m``: axis 0 runs along x from x_min (behind)
  to x_max (ahead), axis 1 along y from y_min (right) to y_max (left). Shape
  ``(nx, ny) = ((x_max - x_min) / cell, (y_max - y_min) / cell)``. The world map of
  `bgk.TCMap` uses the same order (axis 0 east, axis 1 north).
- To draw forward-up with the rover's left on the left: ``imshow(label[::-1, ::-1])``.
- ``mask[i, j]`` is true only where the map's support covers the sample: the nearest
  node for ``nearest``; all four surrounding nodes for ``bilinear``. Unlabelled cells
  hold ``fill_value`` (0.0), so a NaN never reaches a loss.
"""

from __future__ import annotations

import numpy as np

from marstrav.bev_grid import BevGrid
from marstrav.labels.bgk import TCMap

SAMPLINGS = ("nearest", "bilinear")


def bev_centres_in_world(grid: BevGrid, pose_xy_yaw) -> tuple[np.ndarray, np.ndarray]:
    """World (x, y) of every BEV cell centre for base_link poses (x_m, y_m, yaw_rad).

    pose_xy_yaw: (3,) or (P, 3). Returns two arrays of shape (nx, ny) or (P, nx, ny):
    world = position + R(yaw) [x_base, y_base].
    """
    pose = np.asarray(pose_xy_yaw, dtype=np.float64)
    single = pose.ndim == 1
    pose = pose.reshape(-1, 3)
    xb = grid.centres_x_m()[None, :, None]
    yb = grid.centres_y_m()[None, None, :]
    c = np.cos(pose[:, 2])[:, None, None]
    s = np.sin(pose[:, 2])[:, None, None]
    xw = pose[:, 0, None, None] + c * xb - s * yb
    yw = pose[:, 1, None, None] + s * xb + c * yb
    return (xw[0], yw[0]) if single else (xw, yw)


def bev_label(
    tc_map: TCMap,
    pose_xy_yaw,
    grid: BevGrid,
    sampling: str = "nearest",
    fill_value: float = 0.0,
) -> tuple[np.ndarray, np.ndarray]:
    """Crop the world TC map into the ego BEV grid: (label float32, mask bool).

    pose_xy_yaw: base_link pose (x_m, y_m, yaw_rad) in the map's world frame, (3,) or
    (P, 3); outputs (nx, ny) or (P, nx, ny) in the module's array order.
    """
    if sampling not in SAMPLINGS:
        raise ValueError(f"BEV sampling must be one of {SAMPLINGS}, got {sampling!r}")
    xw, yw = bev_centres_in_world(grid, pose_xy_yaw)
    fi, fj = tc_map.geometry.fractional_index(xw, yw)
    nx, ny = tc_map.geometry.shape
    if sampling == "nearest":
        i, j = np.rint(fi), np.rint(fj)
        inside = (i >= 0) & (i < nx) & (j >= 0) & (j < ny)
        i = np.where(inside, i, 0).astype(np.intp)
        j = np.where(inside, j, 0).astype(np.intp)
        mask = inside & tc_map.mask[i, j]
        label = np.where(mask, tc_map.values[i, j], fill_value)
        return label.astype(np.float32), mask

    # Bilinear: the four nodes around the point; the last node pairs with itself.
    inside = (fi >= 0) & (fi <= nx - 1) & (fj >= 0) & (fj <= ny - 1)
    fi = np.where(inside, fi, 0.0)
    fj = np.where(inside, fj, 0.0)
    i0 = np.minimum(np.floor(fi).astype(np.intp), max(nx - 2, 0))
    j0 = np.minimum(np.floor(fj).astype(np.intp), max(ny - 2, 0))
    i1, j1 = np.minimum(i0 + 1, nx - 1), np.minimum(j0 + 1, ny - 1)
    ti, tj = fi - i0, fj - j0
    m = tc_map.mask
    mask = inside & m[i0, j0] & m[i1, j0] & m[i0, j1] & m[i1, j1]
    # Unmasked nodes hold NaN; they only reach cells that the mask discards below.
    v = tc_map.values
    label = (
        v[i0, j0] * (1 - ti) * (1 - tj) + v[i1, j0] * ti * (1 - tj) + v[i0, j1] * (1 - ti) * tj + v[i1, j1] * ti * tj
    )
    return np.where(mask, label, fill_value).astype(np.float32), mask


def observed_cells(points, grid: BevGrid) -> np.ndarray:
    """(nx, ny) bool: True for the BEV cells that hold at least one point.

    points: (n, 2) x, y or (n, >= 3) x, y, z, ... in base_link. The binning is the
    network's pillars' (`models.pillars.PillarFeatureNet`): the half-open box on x, y
    and, when given, z; cell = floor((x - x_min_m) / cell_size_m), in the points' own
    float precision, so a cell counts as observed exactly when it gets a pillar.
    """
    points = np.asarray(points)
    if not np.issubdtype(points.dtype, np.floating):
        points = points.astype(np.float64)
    x, y = points[:, 0], points[:, 1]
    inside = (x >= grid.x_min_m) & (x < grid.x_max_m) & (y >= grid.y_min_m) & (y < grid.y_max_m)
    if points.shape[1] >= 3:
        inside &= (points[:, 2] >= grid.z_min_m) & (points[:, 2] < grid.z_max_m)
    i, j = grid.cell_index(x[inside], y[inside])
    i, j = i.clip(0, grid.num_cells_x - 1), j.clip(0, grid.num_cells_y - 1)
    observed = np.zeros(grid.shape, dtype=bool)
    observed[i, j] = True
    return observed
