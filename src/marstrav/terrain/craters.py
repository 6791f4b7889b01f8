"""Fresh impact craters: power-law size-frequency distribution and profiles.

Profile (simple, fresh craters): rim-crest-to-floor depth d = 0.196 D^1.01 and rim
height h = 0.036 D^1.01 (D in metres), a parabolic bowl inside the rim, and an ejecta
blanket whose thickness falls off as (r / R)^-3 outside it (McGetchin et al. 1973),
cut at `ejecta_extent_radii` crater radii.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def crater_depth_m(diameter_m: np.ndarray | float) -> np.ndarray | float:
    """Rim-crest-to-floor depth of a fresh crater: d = 0.196 D^1.01."""
    return 0.196 * np.power(diameter_m, 1.01)


def crater_rim_height_m(diameter_m: np.ndarray | float) -> np.ndarray | float:
    """Rim height above the surrounding plain of a fresh crater: h = 0.036 D^1.01."""
    return 0.036 * np.power(diameter_m, 1.01)


def crater_profile_m(r_m: np.ndarray, diameter_m: float, ejecta_extent_radii: float = 3.0) -> np.ndarray:
    """Height change at radial distance `r_m` from the centre of a fresh crater.

    Inside (r <= R): h - (d)(1 - (r/R)^2), i.e. the floor sits d below the rim crest
    and the rim crest h above the plain. Outside: h (r/R)^-3 up to the ejecta extent.
    """
    radius = diameter_m / 2.0
    depth, rim = crater_depth_m(diameter_m), crater_rim_height_m(diameter_m)
    rho = np.asarray(r_m, dtype=np.float64) / radius
    inside = rim - depth * (1.0 - rho**2)
    outside = np.where(rho <= ejecta_extent_radii, rim * np.power(np.maximum(rho, 1.0), -3.0), 0.0)
    return np.where(rho <= 1.0, inside, outside)


def sample_crater_diameters_m(
    area_m2: float,
    density_per_km2: float,
    diameter_min_m: float,
    diameter_max_m: float,
    cumulative_exponent: float,
    rng: np.random.Generator,
) -> np.ndarray:
    """Diameters from a truncated power-law SFD, N(>D) ∝ D^-b, D in [Dmin, Dmax].

    `density_per_km2` is the number of craters with D >= Dmin per km^2; the count in
    `area_m2` is Poisson. Inverse-CDF sampling of the truncated Pareto law.
    """
    expected = density_per_km2 * area_m2 / 1e6
    cut = (diameter_max_m / diameter_min_m) ** -cumulative_exponent
    expected *= 1.0 - cut  # only those below Dmax are drawn
    count = rng.poisson(expected)
    u = rng.uniform(0.0, 1.0, size=count)
    return diameter_min_m * (1.0 - u * (1.0 - cut)) ** (-1.0 / cumulative_exponent)


@dataclass
class CraterField:
    """Config of the crater population."""

    density_per_km2: float = 3000.0
    diameter_min_m: float = 1.0
    diameter_max_m: float = 20.0
    cumulative_exponent: float = 2.0
    ejecta_extent_radii: float = 3.0

    def sample(self, extent_m: tuple[float, float], rng: np.random.Generator) -> np.ndarray:
        """Craters as (n, 3): x_m, y_m, diameter_m, centres uniform over the extent."""
        width, height = extent_m
        diameters = sample_crater_diameters_m(
            width * height,
            self.density_per_km2,
            self.diameter_min_m,
            self.diameter_max_m,
            self.cumulative_exponent,
            rng,
        )
        x = rng.uniform(-width / 2, width / 2, size=diameters.size)
        y = rng.uniform(-height / 2, height / 2, size=diameters.size)
        order = np.argsort(-diameters, kind="stable")  # big first: small ones overprint
        return np.column_stack([x, y, diameters])[order]

    def relief_m(self, craters: np.ndarray, x_m: np.ndarray, y_m: np.ndarray) -> np.ndarray:
        """Summed crater profiles on the grid with column centres x_m, row centres y_m."""
        out = np.zeros((y_m.size, x_m.size), dtype=np.float64)
        for cx, cy, diameter in craters:
            reach = diameter / 2.0 * self.ejecta_extent_radii
            c0, c1 = np.searchsorted(x_m, [cx - reach, cx + reach])
            # y decreases with row index
            r0, r1 = np.searchsorted(-y_m, [-(cy + reach), -(cy - reach)])
            if c1 <= c0 or r1 <= r0:
                continue
            dx = x_m[c0:c1][None, :] - cx
            dy = y_m[r0:r1][:, None] - cy
            out[r0:r1, c0:c1] += crater_profile_m(np.hypot(dx, dy), diameter, self.ejecta_extent_radii)
        return out
