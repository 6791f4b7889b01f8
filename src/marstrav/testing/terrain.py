"""A terrain product from a bare height grid, for simulator tests and benchmarks."""

from __future__ import annotations

import numpy as np

from marstrav.terrain.product import TerrainProduct


def terrain_from_elevation(
    name: str,
    elevation_m: np.ndarray,
    resolution_m: float,
    rocks: np.ndarray | None = None,
    texture_rgb: np.ndarray | None = None,
) -> TerrainProduct:
    """A terrain product from a bare height grid (row 0 north), e.g. for tests and demos.

    Without a texture the ground gets a regolith colour with a faint checker (0.5 m),
    so images of flat ground are not uniform.
    """
    elevation = np.asarray(elevation_m, dtype=np.float32)
    if texture_rgb is None:
        rows, cols = np.indices(elevation.shape[:2]) if elevation.ndim == 2 else (np.zeros(1), np.zeros(1))
        cell = max(1, int(round(0.5 / resolution_m)))
        checker = ((rows // cell + cols // cell) % 2)[..., None]
        texture_rgb = np.where(checker, [176, 120, 84], [150, 100, 70]).astype(np.uint8)
    classes = np.full(elevation.shape, 1, np.uint8)  # regolith
    return TerrainProduct(
        name,
        elevation,
        float(resolution_m),
        np.asarray(texture_rgb),
        classes,
        np.zeros((0, 4)) if rocks is None else np.asarray(rocks, dtype=float),
    )
