"""Sub-metre relief that differs between terrain units: what the wheels feel.

A HiRISE DTM resolves about 1 m, so the relief below that is ours to choose. Mars
terrain units differ most at that scale: fractured bedrock is rough at centimetres,
regolith less so, aeolian sand smooth. That ordering is our assumption, a plausible
one rather than a measured one; the magnitudes are chosen so that the IMU cost can
tell the units apart (conf/terrain/roughness/units.yaml). Each unit therefore gets its
own RMS height of a Gaussian-correlated micro-relief. Without it every unit felt the
same to the wheels: the IMU cost was the same everywhere up to contact noise, and no
input could predict it (README, "Unit roughness").
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy import ndimage

from marstrav.errors import InputError
from marstrav.terrain.product import TERRAIN_UNITS


@dataclass
class UnitRoughness:
    """Config: RMS height (m) of the micro-relief per unit, its correlation length and
    the distance over which it blends across unit boundaries."""

    rms_m: dict = field(default_factory=lambda: {"bedrock": 0.015, "regolith": 0.004, "sand": 0.0, "rock": 0.01})
    correlation_m: float = 0.025  # Gaussian kernel sigma of the height field
    blend_m: float = 0.2  # sigma of the amplitude map: no cliffs at unit edges

    def __post_init__(self) -> None:
        missing = [u for u in TERRAIN_UNITS if u not in self.rms_m]
        if missing or any(float(v) < 0 for v in self.rms_m.values()):
            raise InputError(
                None, f"terrain roughness.rms_m needs a value >= 0 for each of {TERRAIN_UNITS}, got {dict(self.rms_m)}"
            )
        if self.correlation_m <= 0 or self.blend_m < 0:
            raise InputError(None, "terrain roughness: correlation_m must be > 0 and blend_m >= 0")

    @property
    def differs_between_units(self) -> bool:
        """Whether some units feel different to the wheels (not all RMS heights equal)."""
        return len({float(v) for v in self.rms_m.values()}) > 1

    def amplitude_m(self, classes: np.ndarray, resolution_m: float) -> np.ndarray:
        """Per-cell RMS height: the unit's value, blended over `blend_m` at boundaries."""
        per_unit = np.array([float(self.rms_m[u]) for u in TERRAIN_UNITS])
        amplitude = per_unit[classes]
        if self.blend_m > 0:
            amplitude = ndimage.gaussian_filter(amplitude, self.blend_m / resolution_m, mode="nearest")
        return amplitude

    def relief_m(self, classes: np.ndarray, resolution_m: float, rng: np.random.Generator) -> np.ndarray:
        """(rows, cols) heights to add to the DTM: unit-variance correlated noise times
        the unit amplitude."""
        noise = ndimage.gaussian_filter(
            rng.standard_normal(classes.shape), self.correlation_m / resolution_m, mode="wrap"
        )
        noise /= noise.std() + 1e-12
        return self.amplitude_m(classes, resolution_m) * noise


def units_differ_in_appearance_only(terrains) -> bool:
    """True when no terrain spec (a mapping of Hydra terrain configs) gives its units
    micro-relief that differs between them, so that colour can predict cost only where
    appearance happens to coincide with geometry."""
    from hydra.utils import instantiate

    for spec in (terrains or {}).values():
        roughness = spec.get("roughness")
        if roughness is not None and instantiate(roughness).differs_between_units:
            return False
    return True
