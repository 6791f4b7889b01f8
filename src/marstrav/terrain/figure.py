"""Figure of one terrain: hillshade, texture, and units with the rock bodies."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from marstrav.figures import pyplot, save_png
from marstrav.terrain.product import TERRAIN_UNITS, TerrainProduct


def hillshade(
    elevation_m: np.ndarray, resolution_m: float, azimuth_deg: float = 315.0, altitude_deg: float = 30.0
) -> np.ndarray:
    """Lambertian hillshade in [0, 1] with light from the given azimuth/altitude."""
    surface = np.nan_to_num(elevation_m.astype(np.float64), nan=float(np.nanmean(elevation_m)))
    dz_dy, dz_dx = np.gradient(surface, resolution_m)
    dz_dy = -dz_dy  # rows run north to south
    az, alt = np.radians(azimuth_deg), np.radians(altitude_deg)
    light = np.array([np.sin(az) * np.cos(alt), np.cos(az) * np.cos(alt), np.sin(alt)])
    normal = np.stack([-dz_dx, -dz_dy, np.ones_like(surface)])
    normal /= np.linalg.norm(normal, axis=0)
    return np.clip(np.tensordot(light, normal, axes=1), 0.0, 1.0)


def save_terrain_figure(product: TerrainProduct, path: Path, statistics: dict) -> Path:
    from matplotlib.patches import Circle

    plt = pyplot()

    width, height = product.extent_m
    extent = (-width / 2, width / 2, -height / 2, height / 2)
    fig, axes = plt.subplots(1, 3, figsize=(15, 5.2), constrained_layout=True)
    axes[0].imshow(hillshade(product.elevation_m, product.resolution_m), cmap="gray", extent=extent)
    axes[0].set_title(f"hillshade, RMS slope {statistics['rms_slope_deg']:.2f} deg @1 m")
    axes[1].imshow(product.texture_rgb, extent=extent)
    axes[1].set_title("texture (simulator ground)")
    cmap = plt.get_cmap("tab10", len(TERRAIN_UNITS))
    shown = axes[2].imshow(product.classes, cmap=cmap, vmin=-0.5, vmax=len(TERRAIN_UNITS) - 0.5, extent=extent)
    for x, y, diameter, _h in product.rocks:
        axes[2].add_patch(Circle((x, y), diameter / 2, fill=False, color="black", lw=0.6))
    bar = fig.colorbar(shown, ax=axes[2], ticks=range(len(TERRAIN_UNITS)), shrink=0.8)
    bar.ax.set_yticklabels(TERRAIN_UNITS)
    axes[2].set_title(f"terrain units, {len(product.rocks)} rock bodies (circles)")
    for ax in axes:
        ax.set_xlabel("x east [m]")
        ax.set_ylabel("y north [m]")
    fig.suptitle(
        f"terrain '{product.name}' ({product.meta.get('source')}), "
        f"{width:.0f} x {height:.0f} m at {product.resolution_m} m"
    )
    return save_png(fig, path, dpi=110)
