import numpy as np
import pytest

from marstrav.terrain.craters import (
    CraterField,
    crater_depth_m,
    crater_profile_m,
    crater_rim_height_m,
    sample_crater_diameters_m,
)


def test_fresh_crater_relations_by_hand():
    # 10^1.01 = 10.2329: depth 0.196 * 10.2329 = 2.00566, rim 0.036 * 10.2329 = 0.368386
    assert crater_depth_m(10.0) == pytest.approx(2.00566, rel=1e-5)
    assert crater_rim_height_m(10.0) == pytest.approx(0.368386, rel=1e-5)


def test_crater_profile_floor_rim_and_ejecta():
    d, h = crater_depth_m(10.0), crater_rim_height_m(10.0)
    r = np.array([0.0, 2.5, 5.0, 10.0, 15.0, 15.1])
    z = crater_profile_m(r, 10.0, ejecta_extent_radii=3.0)
    assert z[0] == pytest.approx(h - d)  # floor, d below the rim crest
    assert z[1] == pytest.approx(h - d * (1 - 0.25))  # bowl, parabolic in r/R
    assert z[2] == pytest.approx(h)  # rim crest
    assert z[3] == pytest.approx(h / 8)  # ejecta (r/R)^-3 at 2R
    assert z[4] == pytest.approx(h / 27) and z[5] == 0.0  # cut at 3R


def test_crater_sizes_follow_the_power_law():
    rng = np.random.default_rng(0)
    d = sample_crater_diameters_m(1e6, 20000.0, 1.0, 1000.0, 2.0, rng)
    # N(>D) = N0 D^-2: about a quarter of the craters are >= 2 m, 1/100 >= 10 m
    assert d.size == pytest.approx(20000, rel=0.03)
    assert np.mean(d >= 2.0) == pytest.approx(0.25, abs=0.01)
    assert np.mean(d >= 10.0) == pytest.approx(0.01, abs=0.002)
    assert d.min() >= 1.0 and d.max() <= 1000.0


def test_crater_relief_on_a_grid_matches_the_profile():
    field = CraterField()
    x = (np.arange(200) + 0.5 - 100) * 0.1
    y = -x
    relief = field.relief_m(np.array([[0.0, 0.0, 8.0]]), x, y)
    yy, xx = np.meshgrid(y, x, indexing="ij")
    assert np.allclose(relief, crater_profile_m(np.hypot(xx, yy), 8.0))
