"""Fractal base relief and the RMS slope it is scaled to.

HiRISE DTMs of landing sites have RMS slopes of a few degrees at a 1 m baseline and
self-affine roughness with a Hurst exponent near 0.8 (Kirk et al. 2008, JGR 113,
E00A24). We synthesise that by spectral synthesis of fractional Brownian motion.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def fbm_surface(
    shape: tuple[int, int], resolution_m: float, hurst: float, rng: np.random.Generator, min_wavelength_m: float = 0.0
) -> np.ndarray:
    """Zero-mean fBm surface by spectral synthesis, arbitrary amplitude.

    For a self-affine surface with Hurst exponent H the 2-D power spectrum falls as
    |k|^-(2H + 2), so the amplitude spectrum goes as |k|^-(H + 1). Wavelengths below
    `min_wavelength_m` are left out: a HiRISE DTM resolves about 1 m, and below that
    scale the roughness of our terrain comes from the rocks, as on Mars.
    """
    rows, cols = shape
    ky = np.fft.fftfreq(rows, d=resolution_m)[:, None]
    kx = np.fft.rfftfreq(cols, d=resolution_m)[None, :]
    k = np.hypot(kx, ky)
    k[0, 0] = np.inf  # no DC term: zero mean
    amplitude = k ** -(hurst + 1.0)
    if min_wavelength_m > 0:
        amplitude[k > 1.0 / min_wavelength_m] = 0.0
    phase = rng.uniform(0.0, 2.0 * np.pi, size=amplitude.shape)
    noise = rng.standard_normal(amplitude.shape)
    spectrum = amplitude * noise * np.exp(1j * phase)
    surface = np.fft.irfft2(spectrum, s=shape)
    return surface - surface.mean()


def slope_differences(elevation_m: np.ndarray, resolution_m: float, baseline_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Height differences over `baseline_m` along columns (x) and rows (y), divided by it."""
    lag = max(1, int(round(baseline_m / resolution_m)))
    dx = (elevation_m[:, lag:] - elevation_m[:, :-lag]) / (lag * resolution_m)
    dy = (elevation_m[lag:, :] - elevation_m[:-lag, :]) / (lag * resolution_m)
    return dx, dy


def rms_slope_deg(elevation_m: np.ndarray, resolution_m: float, baseline_m: float = 1.0) -> float:
    """RMS slope at a baseline, in degrees: atan of the RMS of bidirectional height
    differences over `baseline_m` (the adirectional definition of Kirk et al. 2008).
    NaN cells are left out."""
    dx, dy = slope_differences(elevation_m.astype(np.float64), resolution_m, baseline_m)
    diffs = np.concatenate([dx.ravel(), dy.ravel()])
    diffs = diffs[np.isfinite(diffs)]
    if diffs.size == 0:
        return float("nan")
    return float(np.degrees(np.arctan(np.sqrt(np.mean(diffs**2)))))


def amplitude_for_rms_slope(
    base: np.ndarray, rest: np.ndarray, resolution_m: float, baseline_m: float, target_deg: float
) -> float:
    """Scale `a` such that `a * base + rest` has the target RMS slope.

    mean((a dB + dR)^2) = tan(target)^2 is a quadratic in `a`; we take its positive
    root. Returns NaN when `rest` alone is already steeper than the target.
    """
    bx, by = slope_differences(base, resolution_m, baseline_m)
    rx, ry = slope_differences(rest, resolution_m, baseline_m)
    db = np.concatenate([bx.ravel(), by.ravel()])
    dr = np.concatenate([rx.ravel(), ry.ravel()])
    a2, a1, a0 = np.mean(db**2), 2.0 * np.mean(db * dr), np.mean(dr**2) - np.tan(np.radians(target_deg)) ** 2
    disc = a1**2 - 4.0 * a2 * a0
    if a0 >= 0 or disc < 0:
        return float("nan")
    return float((-a1 + np.sqrt(disc)) / (2.0 * a2))


@dataclass
class FractalRelief:
    """Config of the base relief: Hurst exponent and target RMS slope at a baseline."""

    hurst: float = 0.8
    rms_slope_deg: float = 2.5
    baseline_m: float = 1.0
    min_wavelength_m: float = 0.5
