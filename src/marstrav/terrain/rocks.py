"""Rocks after the Golombek-Rapp model of Mars rock size-frequency distributions.

Cumulative fractional area covered by rocks of diameter >= D (Golombek & Rapp 1997,
JGR 102, 4117; Golombek et al. 2003):  F_k(D) = k exp(-q(k) D),  q(k) = 1.79 + 0.152/k,
with k the total rock abundance. Rocks stand about half their diameter high.
Small rocks are baked into the DTM as ellipsoidal caps; large ones stay separate
bodies for the simulator (stable contact, fast rays).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def golombek_q(abundance_k: float) -> float:
    """q(k) = 1.79 + 0.152 / k (Golombek & Rapp 1997)."""
    return 1.79 + 0.152 / abundance_k


def cumulative_fractional_area(diameter_m: np.ndarray | float, abundance_k: float) -> np.ndarray | float:
    """F_k(D) = k exp(-q(k) D): fraction of ground covered by rocks of diameter >= D."""
    return abundance_k * np.exp(-golombek_q(abundance_k) * np.asarray(diameter_m))


def sample_rock_diameters_m(
    area_m2: float, abundance_k: float, diameter_min_m: float, diameter_max_m: float, rng: np.random.Generator
) -> np.ndarray:
    """Diameters whose summed footprint follows F_k between Dmin and Dmax.

    The area density is -dF/dD = k q exp(-qD); dividing by the footprint pi D^2 / 4
    gives the number density n(D). We draw the Poisson count of n over [Dmin, Dmax]
    and the sizes by inverse CDF on a fine tabulation of n(D).
    """
    q = golombek_q(abundance_k)
    grid = np.linspace(diameter_min_m, diameter_max_m, 4097)
    number_density = abundance_k * q * np.exp(-q * grid) / (np.pi * grid**2 / 4.0)  # per m^2 per m
    cdf = np.concatenate([[0.0], np.cumsum(0.5 * (number_density[1:] + number_density[:-1]) * np.diff(grid))])
    count = rng.poisson(cdf[-1] * area_m2)
    return np.interp(rng.uniform(0.0, cdf[-1], size=count), cdf, grid)


def rock_cap_m(r_m: np.ndarray, diameter_m: float, height_m: float) -> np.ndarray:
    """Ellipsoidal cap: height h sqrt(1 - (2r/D)^2) inside the footprint, 0 outside."""
    rho2 = (2.0 * np.asarray(r_m) / diameter_m) ** 2
    return height_m * np.sqrt(np.clip(1.0 - rho2, 0.0, None))


@dataclass
class RockField:
    """Config of the rock population."""

    abundance_k: float = 0.07
    diameter_min_m: float = 0.1
    diameter_max_m: float = 2.5
    height_ratio: float = 0.5
    body_diameter_min_m: float = 0.6  # rocks at least this big are separate bodies

    def sample(self, extent_m: tuple[float, float], rng: np.random.Generator) -> np.ndarray:
        """Rocks as (n, 4): x_m, y_m, diameter_m, height_m; largest first."""
        width, height = extent_m
        diameters = sample_rock_diameters_m(
            width * height, self.abundance_k, self.diameter_min_m, self.diameter_max_m, rng
        )
        diameters = np.sort(diameters)[::-1]
        x = rng.uniform(-width / 2, width / 2, size=diameters.size)
        y = rng.uniform(-height / 2, height / 2, size=diameters.size)
        return np.column_stack([x, y, diameters, self.height_ratio * diameters])

    def bake(
        self, elevation_m: np.ndarray, rocks: np.ndarray, x_m: np.ndarray, y_m: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Raise the surface to each rock's cap (union of rocks, resting on the ground).

        Returns the new elevation and a boolean mask of cells a rock covers.
        """
        out = elevation_m.astype(np.float64, copy=True)
        covered = np.zeros(out.shape, dtype=bool)
        for cx, cy, diameter, height in rocks:
            radius = diameter / 2.0
            c0, c1 = np.searchsorted(x_m, [cx - radius, cx + radius])
            r0, r1 = np.searchsorted(-y_m, [-(cy + radius), -(cy - radius)])
            if c1 <= c0 or r1 <= r0:
                continue
            r = np.hypot(x_m[c0:c1][None, :] - cx, y_m[r0:r1][:, None] - cy)
            cap = rock_cap_m(r, diameter, height)
            inside = r < radius
            ground = elevation_m[r0:r1, c0:c1][inside].min() if inside.any() else 0.0
            window = out[r0:r1, c0:c1]
            np.maximum(window, np.where(inside, ground + cap, -np.inf), out=window)
            covered[r0:r1, c0:c1] |= inside
        return out, covered
