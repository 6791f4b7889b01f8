import numpy as np
import pytest

from marstrav.terrain.relief import amplitude_for_rms_slope, fbm_surface, rms_slope_deg


def test_rms_slope_of_a_tilted_plane_by_hand():
    # z = 0.1 x: x-differences are 0.1, y-differences 0, so the RMS over both
    # directions is sqrt((0.1^2 + 0) / 2) = 0.070711 -> atan = 4.0446 deg
    x = np.arange(50) * 0.1
    plane = np.tile(0.1 * x, (50, 1))  # square: as many x- as y-differences
    assert rms_slope_deg(plane, 0.1, baseline_m=1.0) == pytest.approx(4.0446, abs=1e-3)


def test_rms_slope_ignores_nodata():
    plane = np.tile(0.1 * np.arange(50) * 0.1, (50, 1))
    plane[:, 20] = np.nan
    # lag 10 cells: x-pairs (c, c+10), c = 0..39, lose c = 10 and 20 -> 38 per row, 50 rows
    # = 1900 pairs of 0.1; y-pairs 40 per column in 49 valid columns = 1960 pairs of 0
    expected = np.degrees(np.arctan(np.sqrt(0.01 * 1900 / (1900 + 1960))))
    assert rms_slope_deg(plane, 0.1) == pytest.approx(expected, rel=1e-9)


def test_amplitude_for_rms_slope_hits_the_target():
    rng = np.random.default_rng(1)
    base = fbm_surface((256, 256), 0.1, 0.8, rng)
    rest = 0.02 * rng.standard_normal((256, 256))
    a = amplitude_for_rms_slope(base, rest, 0.1, 1.0, target_deg=3.0)
    assert rms_slope_deg(a * base + rest, 0.1, 1.0) == pytest.approx(3.0, rel=1e-6)


def test_amplitude_is_nan_when_the_rest_is_already_too_steep():
    rng = np.random.default_rng(2)
    base = fbm_surface((64, 64), 0.1, 0.8, rng)
    rest = 0.5 * rng.standard_normal((64, 64))
    assert np.isnan(amplitude_for_rms_slope(base, rest, 0.1, 1.0, target_deg=2.0))


def test_fbm_height_differences_scale_with_the_hurst_exponent():
    # structure function: RMS dz(L) ~ L^H, so log2(dz(4L)/dz(L)) / 2 estimates H
    rng = np.random.default_rng(3)
    for hurst in (0.5, 0.8):
        z = fbm_surface((1024, 1024), 0.1, hurst, rng)
        d1 = np.sqrt(np.mean((z[:, 4:] - z[:, :-4]) ** 2))
        d4 = np.sqrt(np.mean((z[:, 16:] - z[:, :-16]) ** 2))
        assert np.log2(d4 / d1) / 2 == pytest.approx(hurst, abs=0.08)


def test_min_wavelength_removes_short_scales():
    rng = np.random.default_rng(4)
    z = fbm_surface((256, 256), 0.05, 0.8, rng, min_wavelength_m=1.0)
    spectrum = np.abs(np.fft.rfft2(z))
    k = np.hypot(np.fft.fftfreq(256, 0.05)[:, None], np.fft.rfftfreq(256, 0.05)[None, :])
    assert spectrum[k > 1.0].max() < 1e-9 * spectrum.max()
