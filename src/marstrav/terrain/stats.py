"""Statistics measured on a written terrain, not on the lists it was drawn from."""

from __future__ import annotations

import numpy as np
from scipy import ndimage

from marstrav.terrain.relief import rms_slope_deg
from marstrav.terrain.rocks import cumulative_fractional_area

# Rocks stand ~D/2 high; a bump is a rock at scale D if it rises > 0.1 D above the
# opening of the surface with a window 1.3 D wide (relief that is smooth at that
# scale rises far less).
_WINDOW_PER_DIAMETER = 1.3
_THRESHOLD_PER_DIAMETER = 0.1


def rock_mask_from_dtm(
    elevation_m: np.ndarray, resolution_m: float, diameter_min_m: float, diameter_max_m: float
) -> np.ndarray:
    """Cells covered by rocks between the two diameters, found by multi-scale top-hat."""
    surface = np.nan_to_num(elevation_m.astype(np.float64), nan=float(np.nanmin(elevation_m)))
    mask = np.zeros(surface.shape, dtype=bool)
    scale_m = diameter_min_m
    while True:
        window_px = max(3, int(np.ceil(_WINDOW_PER_DIAMETER * scale_m / resolution_m)) | 1)
        tophat = surface - ndimage.grey_opening(surface, size=(window_px, window_px))
        mask |= tophat > _THRESHOLD_PER_DIAMETER * scale_m
        if scale_m >= diameter_max_m:
            return mask
        scale_m = min(scale_m * 1.5, diameter_max_m)


def rock_area_curve(
    rock_mask: np.ndarray, resolution_m: float, bodies: np.ndarray, diameters_m: np.ndarray
) -> np.ndarray:
    """Measured cumulative fractional area F(D) for each D of `diameters_m`.

    DTM rocks count by the equivalent diameter of their connected region; separate
    rock bodies (rows x, y, diameter, height) by their own diameter.
    """
    labels, count = ndimage.label(rock_mask)
    areas_m2 = np.bincount(labels.ravel(), minlength=count + 1)[1:] * resolution_m**2
    equivalent_d = 2.0 * np.sqrt(areas_m2 / np.pi)
    body_d = bodies[:, 2] if len(bodies) else np.zeros(0)
    total_m2 = rock_mask.size * resolution_m**2
    out = []
    for d in np.atleast_1d(diameters_m):
        dtm_area = areas_m2[equivalent_d >= d].sum()
        body_area = np.sum(np.pi * body_d[body_d >= d] ** 2 / 4.0)
        out.append((dtm_area + body_area) / total_m2)
    return np.asarray(out)


def terrain_statistics(
    elevation_m: np.ndarray,
    resolution_m: float,
    bodies: np.ndarray,
    abundance_k: float | None,
    rock_diameter_min_m: float,
    rock_bake_max_m: float,
    baseline_m: float = 1.0,
) -> dict:
    """RMS slope, rock area against Golombek-Rapp (when k is known), elevation range."""
    diameters = np.array([0.1, 0.2, 0.5, 1.0, 2.0])
    diameters = diameters[diameters >= rock_diameter_min_m - 1e-9]
    mask = rock_mask_from_dtm(elevation_m, resolution_m, rock_diameter_min_m, rock_bake_max_m)
    measured = rock_area_curve(mask, resolution_m, bodies, diameters)
    stats = {
        "rms_slope_deg": rms_slope_deg(elevation_m, resolution_m, baseline_m),
        "slope_baseline_m": baseline_m,
        "elevation_min_m": float(np.nanmin(elevation_m)),
        "elevation_max_m": float(np.nanmax(elevation_m)),
        "nodata_fraction": float(np.mean(~np.isfinite(elevation_m))),
        "rock_bodies": int(len(bodies)),
        "rock_area_fraction": {f"{d:g}": float(f) for d, f in zip(diameters, measured)},
    }
    if abundance_k is not None:
        model = cumulative_fractional_area(diameters, abundance_k)
        stats["rock_area_fraction_model"] = {f"{d:g}": float(f) for d, f in zip(diameters, model)}
    return stats
