"""Terrain units and the texture the camera sees.

Units (TERRAIN_UNITS): bedrock on steep or high ground, sand pooled in lows and crater
floors, rock where rocks lie, regolith elsewhere. Each unit has its own colour and
grain, so appearance differs between units. Contact stays rigid with one friction
(as in the paper's simulator); what the wheels feel differs by unit through each unit's
micro-relief (`marstrav.terrain.roughness`), so appearance predicts cost as it does on
Mars.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy import ndimage

from marstrav.terrain.product import TERRAIN_UNITS

BEDROCK, REGOLITH, SAND, ROCK = range(len(TERRAIN_UNITS))


def _smooth_noise(shape: tuple[int, int], sigma_px: float, rng: np.random.Generator) -> np.ndarray:
    """Gaussian-filtered white noise with unit standard deviation."""
    field_ = ndimage.gaussian_filter(rng.standard_normal(shape), sigma_px, mode="wrap")
    return field_ / (field_.std() + 1e-12)


@dataclass
class TerrainTexture:
    """Config: unit fractions, the scale of unit patches, colours (RGB 0-255), grain."""

    sand_fraction: float = 0.15
    bedrock_fraction: float = 0.15
    patch_scale_m: float = 4.0
    grain: float = 12.0
    colours: dict = field(
        default_factory=lambda: {
            "bedrock": [196, 150, 112],
            "regolith": [178, 112, 74],
            "sand": [112, 72, 52],
            "rock": [88, 70, 60],
        }
    )

    def classify(
        self, elevation_m: np.ndarray, resolution_m: float, rock_mask: np.ndarray, rng: np.random.Generator
    ) -> np.ndarray:
        """Class map (uint8, TERRAIN_UNITS indices) from local relief and noise."""
        sigma_px = self.patch_scale_m / resolution_m
        surface = np.nan_to_num(elevation_m.astype(np.float64), nan=float(np.nanmean(elevation_m)))
        local = surface - ndimage.gaussian_filter(surface, 2.0 * sigma_px)
        local = local / (local.std() + 1e-12)
        score = local + _smooth_noise(surface.shape, sigma_px, rng)
        classes = np.full(surface.shape, REGOLITH, dtype=np.uint8)
        if self.sand_fraction > 0:
            classes[score <= np.quantile(score, self.sand_fraction)] = SAND
        if self.bedrock_fraction > 0:
            classes[score >= np.quantile(score, 1.0 - self.bedrock_fraction)] = BEDROCK
        classes[rock_mask] = ROCK
        return classes

    def colourise(self, classes: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """RGB texture (uint8): unit colour plus per-cell grain, the same for all bands
        so that brightness, not hue, varies within a unit."""
        palette = np.array([self.colours[name] for name in TERRAIN_UNITS], dtype=np.float64)
        grain = rng.normal(0.0, self.grain, size=classes.shape)[..., None]
        return np.clip(palette[classes] + grain, 0, 255).round().astype(np.uint8)
