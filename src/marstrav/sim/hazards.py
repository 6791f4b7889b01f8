"""Hazard map and regions: where the rover's centre may go, cell by cell.

A cell is free when the rover standing there (footprint of half width
`rover_half_width_m`) stays under the slope limit, meets no step or rough patch it
cannot climb, touches no nodata, keeps `rock_clearance_m` from every large rock body
and stays `border_margin_m` inside the map. Crater walls need no rule of their own:
they show up as steep slopes. All grids are numpy/scipy filters and distance
transforms; only the rock bodies (hundreds, not cells) are looped over.

Regions: a strip along one map edge is the test region, a guard band beside it
belongs to no route, the rest is training ground; a route's ground is the free cells
lying wholly inside its region's box.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from marstrav.errors import InputError
from marstrav.terrain.product import TERRAIN_UNITS, TerrainProduct, nearest_cell

TEST_SIDES = ("east", "west", "north", "south")


@dataclass
class HazardConfig:
    """Limits of what the rover can drive (config `routes.hazards`)."""

    max_slope_deg: float = 15.0
    slope_window_m: float = 0.8  # plane-fit window, about the rover footprint
    max_roughness_m: float = 0.06  # RMS residual of that plane fit
    max_step_m: float = 0.2  # height range in a wheel-sized window (15 deg spans 0.11 m / 0.3 m)
    step_window_m: float = 0.3
    rock_clearance_m: float = 0.5  # gap between the rover's side and a rock body's edge
    rover_half_width_m: float = 0.4
    border_margin_m: float = 2.0


@dataclass
class RegionConfig:
    """The test strip along one map edge and the guard band beside it (`routes.regions`);
    optionally a validation strip along the opposite edge, behind its own guard band."""

    test_side: str = "east"
    test_fraction: float = 0.25  # of the map's extent across the strip
    guard_band_m: float = 4.0
    val_fraction: float = 0.0  # 0: val segments are drawn among the training ground's

    def __post_init__(self):
        if self.test_side not in TEST_SIDES:
            raise ValueError(f"regions.test_side={self.test_side!r}, expected one of {TEST_SIDES}")
        if not (0 < self.test_fraction < 1 and self.guard_band_m >= 0 and 0 <= self.val_fraction < 1):
            raise ValueError("regions: need 0 < test_fraction < 1, 0 <= val_fraction < 1 and guard_band_m >= 0")
        if self.test_fraction + self.val_fraction >= 1:
            raise ValueError(
                f"regions: test_fraction + val_fraction = {self.test_fraction + self.val_fraction} "
                "leaves no training ground"
            )


@dataclass
class HazardMap:
    """Per-cell hazard fields on the product's grid and the resulting free mask."""

    product: TerrainProduct
    slope_deg: np.ndarray
    roughness_m: np.ndarray
    step_m: np.ndarray
    rock_edge_distance_m: np.ndarray  # inf farther than the clearance needs
    nodata: np.ndarray
    free: np.ndarray  # bool: the rover's centre may be at this cell

    def lookup(self, mask: np.ndarray, x_m: np.ndarray, y_m: np.ndarray) -> np.ndarray:
        """`mask` at the cell of each local point; off the map: False."""
        row, col, inside = self.cell_of(x_m, y_m)
        return inside & mask[row, col]

    def cell_of(self, x_m: np.ndarray, y_m: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(row, col, inside) of the cell containing each local point."""
        row, col = nearest_cell(*self.product.xy_to_rowcol(x_m, y_m))
        rows, cols = self.free.shape
        inside = (row >= 0) & (row < rows) & (col >= 0) & (col < cols)
        return np.clip(row, 0, rows - 1), np.clip(col, 0, cols - 1), inside


def window_cells(window_m: float, resolution_m: float) -> int:
    """Odd number of cells spanning about `window_m` (at least 3, so a plane fits)."""
    half = max(1, int(np.floor(window_m / resolution_m / 2.0 + 0.5 + 1e-9)))  # halves round up
    return 2 * half + 1


def filled_elevation_m(elevation_m: np.ndarray) -> np.ndarray:
    """Elevation relative to its mean with nodata filled from the nearest valid cell,
    so that filters stay finite (nodata cells are blocked separately)."""
    nodata = ~np.isfinite(elevation_m)
    surface = elevation_m.astype(np.float64) - float(np.nanmean(elevation_m))
    if nodata.any():
        nearest = ndimage.distance_transform_edt(nodata, return_distances=False, return_indices=True)
        surface = surface[tuple(nearest)]
    return surface


def extended_linearly(surface_m: np.ndarray, pad_cells: int) -> np.ndarray:
    """The surface padded by odd reflection (linear extrapolation), so that windows at
    the map edge see a plane continue rather than flatten."""
    return np.pad(surface_m, pad_cells, mode="reflect", reflect_type="odd")


def plane_fit(surface_m: np.ndarray, resolution_m: float, cells: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Least-squares plane z = a + b x + c y over a square window at every cell.

    On a symmetric window the x and y offsets are orthogonal, so b = sum(x z)/sum(x^2)
    and the residual variance is var(z) - b^2 var(x) - c^2 var(y): separable filters.
    Returns (dz/dx, dz/drow, residual RMS), slopes per metre.
    """
    half = cells // 2
    padded = extended_linearly(surface_m, half)
    inner = (slice(half, -half), slice(half, -half))
    offsets_m = (np.arange(cells) - half) * resolution_m
    ones = np.ones(cells)
    sum_x2 = cells * float(offsets_m @ offsets_m)
    dz_dx = ndimage.correlate1d(ndimage.correlate1d(padded, offsets_m, axis=1), ones, axis=0)[inner] / sum_x2
    dz_drow = ndimage.correlate1d(ndimage.correlate1d(padded, offsets_m, axis=0), ones, axis=1)[inner] / sum_x2
    mean = ndimage.uniform_filter(padded, cells)[inner]
    mean_sq = ndimage.uniform_filter(padded**2, cells)[inner]
    var_offset = sum_x2 / cells**2
    residual = mean_sq - mean**2 - (dz_dx**2 + dz_drow**2) * var_offset
    return dz_dx, dz_drow, np.sqrt(np.clip(residual, 0.0, None))


def step_height_m(surface_m: np.ndarray, cells: int) -> np.ndarray:
    """Height range (max - min) in a wheel-sized window: a ledge or rock the wheel must
    climb. The limit must exceed what the steepest allowed plane spans over the window."""
    half = cells // 2
    padded = extended_linearly(surface_m, half)
    span = ndimage.maximum_filter(padded, cells) - ndimage.minimum_filter(padded, cells)
    return span[half:-half, half:-half]


def rock_edge_distance_m(product: TerrainProduct, reach_m: float) -> np.ndarray:
    """Distance from each cell centre to the nearest rock body's edge (negative inside a
    rock), computed within `reach_m` of each edge; inf beyond."""
    x_m, y_m = product.cell_centres_xy_m()
    distance = np.full(product.shape, np.inf)
    for cx, cy, diameter, _height in product.rocks:
        radius = diameter / 2.0 + reach_m
        c0, c1 = np.searchsorted(x_m, [cx - radius, cx + radius])
        r0, r1 = np.searchsorted(-y_m, [-(cy + radius), -(cy - radius)])
        edge = np.hypot(x_m[c0:c1][None, :] - cx, y_m[r0:r1][:, None] - cy) - diameter / 2.0
        np.minimum(distance[r0:r1, c0:c1], edge, out=distance[r0:r1, c0:c1])
    return distance


def within_m(mask: np.ndarray, radius_m: float, resolution_m: float) -> np.ndarray:
    """Cells whose centre is within `radius_m` of a cell of `mask` (a disc dilation)."""
    if not mask.any():
        return mask.copy()
    return ndimage.distance_transform_edt(~mask) * resolution_m <= radius_m


def border_mask(shape: tuple[int, int], margin_m: float, resolution_m: float) -> np.ndarray:
    """Cells whose centre is closer than `margin_m` to the map edge."""
    rows, cols = shape
    row_edge_m = (np.minimum(np.arange(rows), rows - 1 - np.arange(rows)) + 0.5) * resolution_m
    col_edge_m = (np.minimum(np.arange(cols), cols - 1 - np.arange(cols)) + 0.5) * resolution_m
    return np.minimum(row_edge_m[:, None], col_edge_m[None, :]) < margin_m


def hazard_map(product: TerrainProduct, cfg: HazardConfig) -> HazardMap:
    """Evaluate every hazard rule on the product's grid (see the module docstring)."""
    nodata = ~np.isfinite(product.elevation_m)
    if nodata.all():
        raise InputError(product.name, "the DTM is all nodata: no ground to plan routes on")
    res = product.resolution_m
    surface = filled_elevation_m(product.elevation_m)
    slope_cells = window_cells(cfg.slope_window_m, res)
    dz_dx, dz_drow, roughness = plane_fit(surface, res, slope_cells)
    slope_deg = np.degrees(np.arctan(np.hypot(dz_dx, dz_drow)))
    step = step_height_m(surface, window_cells(cfg.step_window_m, res))
    # A waypoint may lie anywhere in its cell: keep the clearance from every point of it.
    half_diagonal_m = res / np.sqrt(2.0)
    rock_need_m = cfg.rock_clearance_m + cfg.rover_half_width_m + half_diagonal_m
    rock_distance = rock_edge_distance_m(product, rock_need_m + res)
    # Wheels within the half width must not touch a step or nodata; the slope window
    # itself reads filled values within half a window of nodata.
    nodata_reach_m = max(cfg.rover_half_width_m, (slope_cells // 2) * res)
    blocked = (
        (slope_deg > cfg.max_slope_deg)
        | (roughness > cfg.max_roughness_m)
        | within_m(step > cfg.max_step_m, cfg.rover_half_width_m, res)
        | within_m(nodata, nodata_reach_m, res)
        | (rock_distance < rock_need_m)
        | border_mask(product.shape, cfg.border_margin_m, res)
    )
    return HazardMap(product, slope_deg, roughness, step, rock_distance, nodata, ~blocked)


def region_boxes_m(product: TerrainProduct, cfg: RegionConfig) -> dict:
    """Boxes [x_min, x_max, y_min, y_max] of the test strip, the guard band beside it
    and the training ground (the rest of the map), in the local frame; with
    ``val_fraction`` also the validation strip on the opposite edge ("val") and its
    guard band ("val_guard"), cut from the training ground."""
    width_m, height_m = product.extent_m
    full = [-width_m / 2, width_m / 2, -height_m / 2, height_m / 2]
    axis = 0 if cfg.test_side in ("east", "west") else 2  # index of the cut axis' min bound
    sign = 1.0 if cfg.test_side in ("east", "north") else -1.0
    span_m = full[axis + 1] - full[axis]
    edge = full[axis + 1] if sign > 0 else full[axis]
    test_from = edge - sign * cfg.test_fraction * span_m
    guard_from = test_from - sign * cfg.guard_band_m
    far_edge = edge - sign * span_m
    strips = [("test", test_from, edge), ("guard", guard_from, test_from)]
    if cfg.val_fraction > 0:
        val_to = far_edge + sign * cfg.val_fraction * span_m
        val_guard_to = val_to + sign * cfg.guard_band_m
        strips += [("val", far_edge, val_to), ("val_guard", val_to, val_guard_to)]
        far_edge = val_guard_to
    boxes = {}
    for name, near, far in strips + [("training", far_edge, guard_from)]:
        box = list(full)
        box[axis], box[axis + 1] = sorted((near, far))
        boxes[name] = [float(v) for v in box]
    return boxes


def in_box(box_m: list, x_m: np.ndarray, y_m: np.ndarray) -> np.ndarray:
    """Points strictly inside the box (neighbouring boxes share no point)."""
    x_min, x_max, y_min, y_max = box_m
    return (x_m > x_min) & (x_m < x_max) & (y_m > y_min) & (y_m < y_max)


def region_ground(hazards: HazardMap, box_m: list) -> np.ndarray:
    """Free cells lying wholly inside the box, so that any point of them is in it."""
    x_m, y_m = hazards.product.cell_centres_xy_m()
    inset_m = hazards.product.resolution_m / 2.0 + 1e-6
    x_min, x_max, y_min, y_max = box_m
    inner = [x_min + inset_m, x_max - inset_m, y_min + inset_m, y_max - inset_m]
    return hazards.free & in_box(inner, x_m[None, :], y_m[:, None])


class GroundLookup:
    """Fast point queries of a ground mask (the planner's inner loop): the nearest
    cell as in HazardMap.cell_of, on a copy padded with blocked cells by `reach_m`,
    so that points within that reach of the map need no bounds checks."""

    def __init__(self, ground: np.ndarray, resolution_m: float, reach_m: float):
        pad = int(np.ceil(reach_m / resolution_m)) + 2
        self._padded = np.pad(ground, pad, constant_values=False)
        rows, cols = ground.shape
        # Nearest cell: row = floor(rows/2 - y/res), col = floor(x/res + cols/2).
        self._row0, self._col0, self._per_m = rows / 2 + pad, cols / 2 + pad, 1.0 / resolution_m

    def __call__(self, x_m: np.ndarray, y_m: np.ndarray) -> np.ndarray:
        row = np.floor(self._row0 - np.asarray(y_m) * self._per_m).astype(np.intp)
        col = np.floor(np.asarray(x_m) * self._per_m + self._col0).astype(np.intp)
        return self._padded[row, col]


def unit_cell_counts(classes: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """Number of cells of each terrain unit under the mask."""
    return np.bincount(classes[mask], minlength=len(TERRAIN_UNITS))[: len(TERRAIN_UNITS)]
