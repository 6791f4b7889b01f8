"""Bayesian kernel interpolation of cell TC onto a fine world grid, with a support mask.

Paper, Data Production (after Shan et al. 2018): from known cells (x_n, y_n, TC_n),
TC_hat(x, y) = sum_n K(d_n; r) TC_n / sum_n K(d_n; r) with the compactly supported
kernel of `sparse_kernel` (r = 1.0 m), upsampling the 0.2 m cells to a 0.01 m grid
(the paper; coarser by default, see conf/labels). Where sum_n K(d_n; r), the support, is
not above ``support_threshold`` the grid is unlabelled (mask false, value NaN), so
ground the rover never drove near is never labelled.

Grid contract (`GridGeometry`): ``values[i, j]`` is the node at world
``x = origin_x + i * resolution_m`` (east), ``y = origin_y + j * resolution_m`` (north);
i.e. axis 0 along x, axis 1 along y, both increasing, origin = centre of element
[0, 0]. Draw north-up with ``imshow(values.T, origin="lower")``. Nodes lie on one global
lattice through the cell centres (x = cell_size_m / 2 + m * resolution_m), so maps of
different routes or tiles align node for node.

Speed: the kernel vanishes beyond r, so each cell adds one precomputed
(2r/res + 1)^2 stamp to a window of the grid: cost ~ cells x stamp, independent of how
much empty ground the route's bounding box holds (a convolution over the whole box
would pay for all of it). Memory is the dense box, 3 x 8 bytes per node: at 0.01 m a
100 m x 100 m box is 2.4 GB, so restrict ``bounds_xy_m`` (tiles) for big paper-scale maps.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from marstrav.configs.labels import BGKConfig


@dataclass(frozen=True)
class GridGeometry:
    """A regular world grid: axis 0 along x (east), axis 1 along y (north)."""

    origin_xy_m: tuple[float, float]  # world (x, y) of the centre of element [0, 0]
    resolution_m: float
    shape: tuple[int, int]  # (nx, ny)

    def centres_x_m(self) -> np.ndarray:
        return self.origin_xy_m[0] + np.arange(self.shape[0]) * self.resolution_m

    def centres_y_m(self) -> np.ndarray:
        return self.origin_xy_m[1] + np.arange(self.shape[1]) * self.resolution_m

    def fractional_index(self, x_m, y_m) -> tuple[np.ndarray, np.ndarray]:
        """(i, j) as floats: integer values fall on element centres."""
        return (
            (np.asarray(x_m, dtype=np.float64) - self.origin_xy_m[0]) / self.resolution_m,
            (np.asarray(y_m, dtype=np.float64) - self.origin_xy_m[1]) / self.resolution_m,
        )


@dataclass
class TCMap:
    """An interpolated TC map in the world frame."""

    values: np.ndarray  # float64 (nx, ny); NaN where not mask
    mask: np.ndarray  # bool (nx, ny); support > threshold
    support: np.ndarray  # float64 (nx, ny); sum_n K(d_n; r)
    geometry: GridGeometry

    def save_npz(self, path: str | Path) -> None:
        g = self.geometry
        np.savez_compressed(
            path,
            values=self.values,
            mask=self.mask,
            support=self.support,
            origin_xy_m=np.asarray(g.origin_xy_m),
            resolution_m=g.resolution_m,
        )

    @classmethod
    def load_npz(cls, path: str | Path) -> TCMap:
        with np.load(path) as z:
            values = z["values"]
            geometry = GridGeometry(tuple(float(v) for v in z["origin_xy_m"]), float(z["resolution_m"]), values.shape)
            return cls(values=values, mask=z["mask"], support=z["support"], geometry=geometry)


def sparse_kernel(d_m, radius_m: float = 1.0) -> np.ndarray:
    """K(d; r) = ((2 + cos(2 pi d / r)) / 3) (1 - d / r) + sin(2 pi d / r) / (2 pi), d <= r; 0 beyond.

    Paper, Data Production, the sparse kernel of the Bayesian kernel interpolation.
    K(0) = 1, K(r) = 0, non-increasing in between. Rounding leaves values of order 1e-17
    of either sign near d = r; they are clipped to 0 so the support is never negative.
    """
    d = np.asarray(d_m, dtype=np.float64)
    u = d / radius_m
    k = (2.0 + np.cos(2.0 * np.pi * u)) / 3.0 * (1.0 - u) + np.sin(2.0 * np.pi * u) / (2.0 * np.pi)
    return np.where(u <= 1.0, np.maximum(k, 0.0), 0.0)


def _lattice_ratio(cell_size_m: float, resolution_m: float) -> int:
    k = round(cell_size_m / resolution_m)
    if k < 1 or abs(k * resolution_m - cell_size_m) > 1e-9 * cell_size_m:
        raise ValueError(f"labels.bgk.resolution_m ({resolution_m}) must divide the cell size ({cell_size_m})")
    return k


def _axis_range(c_min: int, c_max: int, k: int, h: int, half_cell_m: float, res: float, bounds):
    """Global lattice indices [m_lo, m_hi) of the nodes on one axis."""
    m_lo, m_hi = c_min * k - h, c_max * k + h + 1
    if bounds is not None:
        # Small slack so a bound that falls on a node keeps it despite rounding.
        m_lo = max(m_lo, int(np.ceil((bounds[0] - half_cell_m) / res - 1e-9)))
        m_hi = min(m_hi, int(np.floor((bounds[1] - half_cell_m) / res + 1e-9)) + 1)
    return m_lo, max(m_hi, m_lo)


def interpolate_tc_grid(
    cell_ix,
    cell_iy,
    tc,
    cell_size_m: float,
    config: BGKConfig,
    bounds_xy_m: tuple[float, float, float, float] | None = None,
) -> TCMap:
    """TC_hat = sum K TC_n / sum K on the fine grid around the cells (paper, Data Production).

    cell_ix, cell_iy: (N,) integer cells of `tc.cell_indices` (centres at
    ((ix + 0.5) c, (iy + 0.5) c)); tc: (N,) their values (raw or normalised).
    resolution_m must divide cell_size_m. bounds_xy_m = (x_min, x_max, y_min, y_max)
    restricts the output to nodes inside it (all cells still contribute); by default
    the grid spans the cells' box grown by the radius, the widest possible support.
    """
    cell_ix = np.asarray(cell_ix, dtype=np.int64)
    cell_iy = np.asarray(cell_iy, dtype=np.int64)
    tc = np.asarray(tc, dtype=np.float64)
    if not (cell_ix.shape == cell_iy.shape == tc.shape and tc.ndim == 1):
        raise ValueError(
            f"cell_ix, cell_iy, tc must be equal (N,) arrays, got {cell_ix.shape}, {cell_iy.shape}, {tc.shape}"
        )
    if len(tc) == 0:
        raise ValueError("no TC cells to interpolate")
    if not np.isfinite(tc).all():
        raise ValueError(f"{int((~np.isfinite(tc)).sum())} non-finite TC cell values")
    res, r = config.resolution_m, config.radius_m
    k = _lattice_ratio(cell_size_m, res)
    h = int(np.floor(r / res + 1e-9))  # nodes farther than r get K = 0
    half = 0.5 * cell_size_m
    bx = None if bounds_xy_m is None else bounds_xy_m[0:2]
    by = None if bounds_xy_m is None else bounds_xy_m[2:4]
    mx0, mx1 = _axis_range(int(cell_ix.min()), int(cell_ix.max()), k, h, half, res, bx)
    my0, my1 = _axis_range(int(cell_iy.min()), int(cell_iy.max()), k, h, half, res, by)
    nx, ny = mx1 - mx0, my1 - my0
    geometry = GridGeometry((half + mx0 * res, half + my0 * res), res, (nx, ny))

    offsets = np.arange(-h, h + 1)
    stamp = sparse_kernel(res * np.hypot(offsets[:, None], offsets[None, :]), r)
    num = np.zeros((nx, ny))
    den = np.zeros((nx, ny))
    # Window of each cell's stamp in the output, clipped to it.
    ci, cj = cell_ix * k - mx0, cell_iy * k - my0
    i0, i1 = np.maximum(ci - h, 0), np.minimum(ci + h + 1, nx)
    j0, j1 = np.maximum(cj - h, 0), np.minimum(cj + h + 1, ny)
    hit = np.flatnonzero((i0 < i1) & (j0 < j1))
    si, sj = i0 - (ci - h), j0 - (cj - h)
    for n, a0, a1, b0, b1, s0, t0 in zip(
        hit.tolist(),
        i0[hit].tolist(),
        i1[hit].tolist(),
        j0[hit].tolist(),
        j1[hit].tolist(),
        si[hit].tolist(),
        sj[hit].tolist(),
    ):
        window = stamp[s0 : s0 + a1 - a0, t0 : t0 + b1 - b0]
        den[a0:a1, b0:b1] += window
        num[a0:a1, b0:b1] += tc[n] * window

    mask = den > config.support_threshold
    np.divide(num, den, out=num, where=mask)
    num[~mask] = np.nan
    return TCMap(values=num, mask=mask, support=den, geometry=geometry)


def interpolate_tc_points(query_xy_m, cell_xy_m, tc, config: BGKConfig):
    """TC_hat and support at arbitrary query points (paper, Data Production), exact.

    query_xy_m: (M, 2) world points; cell_xy_m: (N, 2) cell centres; tc: (N,).
    Uses a KD-tree over the compact support (pairs within r only). Returns
    (values (M,) NaN where unlabelled, mask (M,), support (M,)). Handy for evaluating
    the label exactly at BEV cell centres instead of sampling a fine grid.
    """
    from scipy.spatial import cKDTree

    query = np.asarray(query_xy_m, dtype=np.float64).reshape(-1, 2)
    cells = np.asarray(cell_xy_m, dtype=np.float64).reshape(-1, 2)
    tc = np.asarray(tc, dtype=np.float64)
    if len(cells) != len(tc):
        raise ValueError(f"cell_xy_m and tc differ in length: {len(cells)} vs {len(tc)}")
    m = len(query)
    if len(cells) == 0 or m == 0:
        return np.full(m, np.nan), np.zeros(m, dtype=bool), np.zeros(m)
    pairs = cKDTree(query).sparse_distance_matrix(cKDTree(cells), config.radius_m, output_type="ndarray")
    kern = sparse_kernel(pairs["v"], config.radius_m)
    den = np.bincount(pairs["i"], weights=kern, minlength=m)
    num = np.bincount(pairs["i"], weights=kern * tc[pairs["j"]], minlength=m)
    mask = den > config.support_threshold
    values = np.full(m, np.nan)
    np.divide(num, den, out=values, where=mask)
    return values, mask, den
