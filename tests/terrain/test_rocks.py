import numpy as np
import pytest

from marstrav.terrain.rocks import (
    RockField,
    cumulative_fractional_area,
    golombek_q,
    rock_cap_m,
    sample_rock_diameters_m,
)


def test_golombek_rapp_by_hand():
    # q(0.07) = 1.79 + 0.152 / 0.07 = 3.961429; F(0.1) = 0.07 exp(-0.3961429) = 0.047104
    assert golombek_q(0.07) == pytest.approx(3.961429, rel=1e-6)
    assert cumulative_fractional_area(0.1, 0.07) == pytest.approx(0.047104, rel=1e-4)
    assert cumulative_fractional_area(0.0, 0.2) == pytest.approx(0.2)


def test_sampled_rock_area_follows_the_model():
    rng = np.random.default_rng(0)
    area_m2 = 40000.0
    d = sample_rock_diameters_m(area_m2, 0.07, 0.1, 2.5, rng)
    for lower, tolerance in ((0.1, 0.03), (0.3, 0.05), (0.6, 0.1)):  # fewer big rocks: more noise
        sampled = np.sum(np.pi * d[d >= lower] ** 2 / 4) / area_m2
        model = cumulative_fractional_area(lower, 0.07) - cumulative_fractional_area(2.5, 0.07)
        assert sampled == pytest.approx(model, rel=tolerance)


def test_rock_cap_is_an_ellipsoid():
    assert rock_cap_m(np.array([0.0, 0.25, 0.5, 0.6]), 1.0, 0.5) == pytest.approx([0.5, 0.5 * np.sqrt(0.75), 0.0, 0.0])


def test_baking_raises_the_ground_to_the_rock_and_marks_it():
    field = RockField()
    x = (np.arange(40) + 0.5 - 20) * 0.05
    y = -x
    ground = np.full((40, 40), 1.0)
    baked, covered = field.bake(ground, np.array([[0.0, 0.0, 0.5, 0.25]]), x, y)
    assert baked.max() == pytest.approx(1.0 + 0.25 * np.sqrt(1 - (2 * 0.025 * np.sqrt(2) / 0.5) ** 2))
    assert covered.sum() * 0.05**2 == pytest.approx(np.pi * 0.25**2, rel=0.05)
    assert np.all(baked[~covered] == 1.0)
