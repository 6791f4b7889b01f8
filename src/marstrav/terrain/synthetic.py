"""Procedural Mars terrain with the statistics of HiRISE landing-site DTMs.

Steps: fractal base relief -> craters -> rocks (small baked, large as bodies) ->
units (from that surface) -> each unit's micro-relief -> base relief rescaled so the
finished surface has the configured RMS slope -> texture. The result goes through the same GeoTIFF path as real HiRISE data.
"""

from __future__ import annotations

import zlib
from dataclasses import dataclass

import numpy as np

from marstrav.errors import InputError
from marstrav.terrain.craters import CraterField
from marstrav.terrain.product import TerrainProduct
from marstrav.terrain.relief import FractalRelief, amplitude_for_rms_slope, fbm_surface, rms_slope_deg
from marstrav.terrain.rocks import RockField
from marstrav.terrain.roughness import UnitRoughness
from marstrav.terrain.texture import TerrainTexture


def terrain_rng(seed: int, name: str) -> np.random.Generator:
    """One random stream per (seed, terrain name): terrains differ, runs repeat."""
    return np.random.default_rng([int(seed), zlib.crc32(name.encode())])


@dataclass
class ProceduralTerrain:
    """A generated terrain (the offline default source)."""

    name: str
    seed: int
    extent_m: float
    resolution_m: float
    relief: FractalRelief
    craters: CraterField
    rocks: RockField
    texture: TerrainTexture
    roughness: UnitRoughness | None = None  # per-unit micro-relief; None: none
    centre_lon_deg: float = 77.5
    centre_lat_deg: float = 18.4

    def build(self) -> TerrainProduct:
        size_px = int(round(self.extent_m / self.resolution_m))
        if size_px < 16:
            raise InputError(
                None, f"terrain {self.name}: extent {self.extent_m} m at {self.resolution_m} m is under 16 cells"
            )
        rng = terrain_rng(self.seed, self.name)
        shape = (size_px, size_px)
        x_m = (np.arange(size_px) + 0.5 - size_px / 2) * self.resolution_m
        y_m = (size_px / 2 - np.arange(size_px) - 0.5) * self.resolution_m
        extent = (size_px * self.resolution_m, size_px * self.resolution_m)

        base = fbm_surface(shape, self.resolution_m, self.relief.hurst, rng, self.relief.min_wavelength_m)
        craters = self.craters.sample(extent, rng)
        crater_relief = self.craters.relief_m(craters, x_m, y_m)
        rocks = self.rocks.sample(extent, rng)
        is_body = rocks[:, 2] >= self.rocks.body_diameter_min_m
        baked_rocks, body_rocks = rocks[~is_body], rocks[is_body]

        # Rocks change the slope statistics: fit the base amplitude with them in place,
        # then bake again on the final surface so rocks rest on the ground they see.
        first_guess = amplitude_for_rms_slope(
            base, crater_relief, self.resolution_m, self.relief.baseline_m, self.relief.rms_slope_deg
        )
        if not np.isfinite(first_guess):
            first_guess = 0.0
        surface = first_guess * base + crater_relief
        with_rocks, rock_mask = self.rocks.bake(surface, baked_rocks, x_m, y_m)
        body_mask = self._body_footprints(body_rocks, x_m, y_m)
        # Units come from this surface (rocks sit where they will), so that each unit's
        # micro-relief can join the part of the relief the amplitude fit holds fixed.
        classes = self.texture.classify(with_rocks, self.resolution_m, rock_mask | body_mask, rng)
        micro = np.zeros(shape) if self.roughness is None else self.roughness.relief_m(classes, self.resolution_m, rng)
        fixed = with_rocks - first_guess * base + micro
        amplitude = amplitude_for_rms_slope(
            base, fixed, self.resolution_m, self.relief.baseline_m, self.relief.rms_slope_deg
        )
        if not np.isfinite(amplitude):
            alone = rms_slope_deg(fixed, self.resolution_m, self.relief.baseline_m)
            raise InputError(
                None,
                f"terrain {self.name}: craters, rocks and unit roughness alone have an RMS "
                f"slope of {alone:.2f} deg, above relief.rms_slope_deg="
                f"{self.relief.rms_slope_deg}: raise it or lower rock abundance / crater "
                "density / roughness",
            )
        elevation, _ = self.rocks.bake(amplitude * base + crater_relief + micro, baked_rocks, x_m, y_m)
        texture = self.texture.colourise(classes, rng)
        meta = {
            "source": "procedural",
            "centre_lon_deg": self.centre_lon_deg,
            "centre_lat_deg": self.centre_lat_deg,
            "seed": int(self.seed),
            "craters_placed": int(len(craters)),
            "rocks_baked": int(len(baked_rocks)),
            "rock_abundance_k": self.rocks.abundance_k,
            "rock_diameter_min_m": self.rocks.diameter_min_m,
            "rock_body_diameter_min_m": self.rocks.body_diameter_min_m,
            "relief_amplitude": amplitude,
            "unit_roughness_rms_m": None if self.roughness is None else dict(self.roughness.rms_m),
        }
        return TerrainProduct(
            self.name, elevation.astype(np.float32), self.resolution_m, texture, classes, body_rocks, meta
        )

    @staticmethod
    def _body_footprints(bodies: np.ndarray, x_m: np.ndarray, y_m: np.ndarray) -> np.ndarray:
        mask = np.zeros((y_m.size, x_m.size), dtype=bool)
        for cx, cy, diameter, _height in bodies:
            c0, c1 = np.searchsorted(x_m, [cx - diameter / 2, cx + diameter / 2])
            r0, r1 = np.searchsorted(-y_m, [-(cy + diameter / 2), -(cy - diameter / 2)])
            r = np.hypot(x_m[c0:c1][None, :] - cx, y_m[r0:r1][:, None] - cy)
            mask[r0:r1, c0:c1] |= r < diameter / 2
        return mask
